//! Column layout ops: `concat` and `slice`, each with its adjoint rule.

use super::{Adjoint, NodeId, Op, Tape, shape_str};
use crate::error::{RnnError, shape_err};

impl Tape {
    /// Column concatenation `[a | b | …]` of nodes with equal row counts.
    pub fn concat(&mut self, parts: &[NodeId]) -> Result<NodeId, RnnError> {
        let Some(&first) = parts.first() else {
            return Err(shape_err("concat", "at least one part", 0));
        };
        let rows = self.node(first)?.rows;
        let mut cols = 0;
        for &p in parts {
            let np = self.node(p)?;
            if np.rows != rows {
                return Err(shape_err(
                    "concat",
                    format!("{rows} rows"),
                    shape_str(np.rows, np.cols),
                ));
            }
            cols += np.cols;
        }
        let off = self.alloc(rows, cols);
        let mut needs_grad = false;
        let mut c0 = 0;
        for &p in parts {
            let np = self.nodes[p.ix()];
            needs_grad |= np.needs_grad;
            let (inp, out) = self.vals.split_at_mut(off);
            let src = &inp[np.range()];
            for r in 0..rows {
                out[r * cols + c0..r * cols + c0 + np.cols]
                    .copy_from_slice(&src[r * np.cols..(r + 1) * np.cols]);
            }
            c0 += np.cols;
        }
        let start = self.extra.len() as u32;
        self.extra.extend_from_slice(parts);
        let op = Op::Concat { start, len: parts.len() as u32 };
        Ok(self.push_node(op, rows, cols, off, needs_grad))
    }

    /// Columns `start..start+len` of `x`.
    pub fn slice(&mut self, x: NodeId, start: usize, len: usize) -> Result<NodeId, RnnError> {
        let nx = *self.node(x)?;
        if len == 0 || start + len > nx.cols {
            return Err(shape_err(
                "slice",
                format!("columns within 0..{}", nx.cols),
                format!("{start}..{}", start + len),
            ));
        }
        let off = self.alloc(nx.rows, len);
        let (inp, out) = self.vals.split_at_mut(off);
        let src = &inp[nx.range()];
        for r in 0..nx.rows {
            out[r * len..(r + 1) * len]
                .copy_from_slice(&src[r * nx.cols + start..r * nx.cols + start + len]);
        }
        Ok(self.push_node(Op::Slice { x, start: start as u32 }, nx.rows, len, off, nx.needs_grad))
    }
}

/// The adjoint rule of [`Tape::concat`]: y = [a | b | …]: each part receives its block of columns
/// of dy.
pub(super) fn backward_concat(adj: Adjoint<'_>, start: u32, len: u32) {
    let Adjoint { node, g, lo, nodes, extra, .. } = adj;
    let nd = |id: NodeId| nodes[id.ix()];
    let cols = node.cols;
    let mut c0 = 0;
    for &p in &extra[start as usize..(start + len) as usize] {
        let np = nd(p);
        if np.needs_grad {
            let dp = &mut lo[np.range()];
            for r in 0..node.rows {
                for (d, gi) in
                    dp[r * np.cols..(r + 1) * np.cols].iter_mut().zip(&g[r * cols + c0..])
                {
                    *d += gi;
                }
            }
        }
        c0 += np.cols;
    }
}

/// The adjoint rule of [`Tape::slice`]: y = x[:, s..s+n]: dx[:, s..s+n] += dy.
pub(super) fn backward_slice(adj: Adjoint<'_>, x: NodeId, start: u32) {
    let Adjoint { node, g, lo, nodes, .. } = adj;
    let nd = |id: NodeId| nodes[id.ix()];
    let nx = nd(x);
    let dx = &mut lo[nx.range()];
    let (s, n) = (start as usize, node.cols);
    for r in 0..node.rows {
        for (d, gi) in
            dx[r * nx.cols + s..r * nx.cols + s + n].iter_mut().zip(&g[r * n..(r + 1) * n])
        {
            *d += gi;
        }
    }
}
