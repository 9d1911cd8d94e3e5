//! Reductions to a `[1, 1]` scalar: `sum` and the (masked) mean squared error `mse`, each with
//! its adjoint rule.

use super::{Adjoint, NodeId, Op, Tape};
use crate::error::{RnnError, shape_err};

impl Tape {
    /// Sum of all elements, `[1, 1]`.
    pub fn sum(&mut self, x: NodeId) -> Result<NodeId, RnnError> {
        let nx = *self.node(x)?;
        let off = self.alloc(1, 1);
        let s: f64 = self.vals[nx.range()].iter().sum();
        self.vals[off] = s;
        Ok(self.push_node(Op::Sum(x), 1, 1, off, nx.needs_grad))
    }

    /// (Masked) mean squared error `Σ m (p - t)² / Σ m` over the elements of all `preds`,
    /// `[1, 1]`. `targets` (and `mask`, weights ≥ 0, usually 0/1) hold the nodes' values
    /// concatenated in the order of `preds`, each row-major. Without a mask, `m = 1`.
    pub fn mse(
        &mut self,
        preds: &[NodeId],
        targets: &[f64],
        mask: Option<&[f64]>,
    ) -> Result<NodeId, RnnError> {
        let mut total = 0;
        let mut needs_grad = false;
        for &p in preds {
            let np = self.node(p)?;
            total += np.rows * np.cols;
            needs_grad |= np.needs_grad;
        }
        if targets.len() != total {
            return Err(shape_err("mse targets", total, targets.len()));
        }
        let count = match mask {
            Some(m) if m.len() != total => return Err(shape_err("mse mask", total, m.len())),
            Some(m) => m.iter().sum::<f64>(),
            None => total as f64,
        };
        if count <= 0.0 || !count.is_finite() {
            return Err(shape_err("mse", "a positive number of weighted elements", count));
        }
        let off = self.alloc(1, 1);
        let aux = self.alloc_saved(if mask.is_some() { 2 * total } else { total });
        self.saved[aux..aux + total].copy_from_slice(targets);
        if let Some(m) = mask {
            self.saved[aux + total..aux + 2 * total].copy_from_slice(m);
        }
        let mut acc = 0.0;
        let mut pos = 0;
        for &p in preds {
            let r = self.nodes[p.ix()].range();
            let len = r.len();
            let (pv, t) = (&self.vals[r], &self.saved[aux + pos..aux + pos + len]);
            if mask.is_some() {
                let m = &self.saved[aux + total + pos..aux + total + pos + len];
                for ((a, b), w) in pv.iter().zip(t).zip(m) {
                    acc += w * (a - b) * (a - b);
                }
            } else {
                for (a, b) in pv.iter().zip(t) {
                    acc += (a - b) * (a - b);
                }
            }
            pos += len;
        }
        self.vals[off] = acc / count;
        let start = self.extra.len() as u32;
        self.extra.extend_from_slice(preds);
        let op = Op::Mse {
            start,
            len: preds.len() as u32,
            total: total as u32,
            masked: mask.is_some(),
            count,
        };
        Ok(self.push_saved_node(op, 1, 1, off, aux, needs_grad))
    }
}

/// The adjoint rule of [`Tape::sum`]: y = Σ x: dx += dy.
pub(super) fn backward_sum(adj: Adjoint<'_>, x: NodeId) {
    let Adjoint { g, lo, nodes, .. } = adj;
    let nd = |id: NodeId| nodes[id.ix()];
    let g0 = g[0];
    for d in &mut lo[nd(x).range()] {
        *d += g0;
    }
}

/// The adjoint rule of [`Tape::mse`]: y = Σ m (p - t)² / Σ m: dp += dy 2 m (p - t) / Σ m.
pub(super) fn backward_mse(
    adj: Adjoint<'_>,
    start: u32,
    len: u32,
    total: u32,
    masked: bool,
    count: f64,
) {
    let Adjoint { node, g, lo, nodes, vals, extra, saved, .. } = adj;
    let nd = |id: NodeId| nodes[id.ix()];
    let scale = 2.0 * g[0] / count;
    let total = total as usize;
    let t_off = node.aux;
    let mut pos = 0;
    for &p in &extra[start as usize..(start + len) as usize] {
        let np = nd(p);
        let r = np.range();
        let n = r.len();
        if np.needs_grad {
            let pv = &vals[r.clone()];
            let t = &saved[t_off + pos..t_off + pos + n];
            let dp = &mut lo[r];
            if masked {
                let m = &saved[t_off + total + pos..t_off + total + pos + n];
                for (((d, a), b), w) in dp.iter_mut().zip(pv).zip(t).zip(m) {
                    *d += scale * w * (a - b);
                }
            } else {
                for ((d, a), b) in dp.iter_mut().zip(pv).zip(t) {
                    *d += scale * (a - b);
                }
            }
        }
        pos += n;
    }
}
