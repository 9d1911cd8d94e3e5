//! Matrix products: `matmul`, `matmul_t` and PyTorch's `linear`, each with its adjoint rule.

use super::{Adjoint, NodeId, Op, Tape, shape_str};
use crate::error::{RnnError, shape_err};
use crate::kernels::{add_colsum, gemm_nn, gemm_nt, gemm_tn};

impl Tape {
    /// `a[m,k] · b[k,n] -> [m,n]`.
    pub fn matmul(&mut self, a: NodeId, b: NodeId) -> Result<NodeId, RnnError> {
        let (na, nb) = (*self.node(a)?, *self.node(b)?);
        if na.cols != nb.rows {
            return Err(shape_err(
                "matmul",
                format!("b with {} rows", na.cols),
                shape_str(nb.rows, nb.cols),
            ));
        }
        let (m, k, n) = (na.rows, na.cols, nb.cols);
        let off = self.alloc(m, n);
        let (inp, out) = self.vals.split_at_mut(off);
        gemm_nn(&mut out[..m * n], &inp[na.range()], &inp[nb.range()], m, n, k);
        Ok(self.push_node(Op::MatMul(a, b), m, n, off, na.needs_grad || nb.needs_grad))
    }

    /// `a[m,k] · b[n,k]ᵀ -> [m,n]`.
    pub fn matmul_t(&mut self, a: NodeId, b: NodeId) -> Result<NodeId, RnnError> {
        let (na, nb) = (*self.node(a)?, *self.node(b)?);
        if na.cols != nb.cols {
            return Err(shape_err(
                "matmul_t",
                format!("b with {} cols", na.cols),
                shape_str(nb.rows, nb.cols),
            ));
        }
        let (m, k, n) = (na.rows, na.cols, nb.rows);
        let off = self.alloc(m, n);
        let (inp, out) = self.vals.split_at_mut(off);
        gemm_nt(&mut out[..m * n], &inp[na.range()], &inp[nb.range()], m, n, k);
        Ok(self.push_node(Op::MatMulT(a, b), m, n, off, na.needs_grad || nb.needs_grad))
    }

    /// PyTorch `Linear`: `x[m,k] · w[n,k]ᵀ + b[1,n] -> [m,n]`.
    pub fn linear(&mut self, x: NodeId, w: NodeId, b: NodeId) -> Result<NodeId, RnnError> {
        let (nx, nw, nbias) = (*self.node(x)?, *self.node(w)?, *self.node(b)?);
        if nx.cols != nw.cols {
            return Err(shape_err(
                "linear",
                format!("weight with {} cols", nx.cols),
                shape_str(nw.rows, nw.cols),
            ));
        }
        if nbias.rows != 1 || nbias.cols != nw.rows {
            return Err(shape_err(
                "linear",
                shape_str(1, nw.rows),
                shape_str(nbias.rows, nbias.cols),
            ));
        }
        let (m, k, n) = (nx.rows, nx.cols, nw.rows);
        let off = self.alloc(m, n);
        let (inp, out) = self.vals.split_at_mut(off);
        let out = &mut out[..m * n];
        let bias = &inp[nbias.range()];
        for row in out.chunks_exact_mut(n) {
            row.copy_from_slice(bias);
        }
        gemm_nt(out, &inp[nx.range()], &inp[nw.range()], m, n, k);
        let ng = nx.needs_grad || nw.needs_grad || nbias.needs_grad;
        Ok(self.push_node(Op::Linear { x, w, b }, m, n, off, ng))
    }
}

/// The adjoint rule of [`Tape::matmul`]: y = a b: da += dy bᵀ, db += aᵀ dy.
pub(super) fn backward_matmul(adj: Adjoint<'_>, a: NodeId, b: NodeId) {
    let Adjoint { g, lo, nodes, vals, .. } = adj;
    let nd = |id: NodeId| nodes[id.ix()];
    let (na, nb) = (nd(a), nd(b));
    let (m, k, n) = (na.rows, na.cols, nb.cols);
    if na.needs_grad {
        gemm_nt(&mut lo[na.range()], g, &vals[nb.range()], m, k, n);
    }
    if nb.needs_grad {
        gemm_tn(&mut lo[nb.range()], &vals[na.range()], g, k, n, m);
    }
}

/// The adjoint rule of [`Tape::matmul_t`]: y = a bᵀ: da += dy b, db += dyᵀ a.
pub(super) fn backward_matmul_t(adj: Adjoint<'_>, a: NodeId, b: NodeId) {
    let Adjoint { g, lo, nodes, vals, .. } = adj;
    let nd = |id: NodeId| nodes[id.ix()];
    let (na, nb) = (nd(a), nd(b));
    let (m, k, n) = (na.rows, na.cols, nb.rows);
    if na.needs_grad {
        gemm_nn(&mut lo[na.range()], g, &vals[nb.range()], m, k, n);
    }
    if nb.needs_grad {
        gemm_tn(&mut lo[nb.range()], g, &vals[na.range()], n, k, m);
    }
}

/// The adjoint rule of [`Tape::linear`]: y = x wᵀ + 1 b: dx += dy w, dw += dyᵀ x, db += 1ᵀ dy.
pub(super) fn backward_linear(adj: Adjoint<'_>, x: NodeId, w: NodeId, b: NodeId) {
    let Adjoint { g, lo, nodes, vals, .. } = adj;
    let nd = |id: NodeId| nodes[id.ix()];
    let (nx, nw, nb) = (nd(x), nd(w), nd(b));
    let (m, k, n) = (nx.rows, nx.cols, nw.rows);
    if nx.needs_grad {
        gemm_nn(&mut lo[nx.range()], g, &vals[nw.range()], m, k, n);
    }
    if nw.needs_grad {
        gemm_tn(&mut lo[nw.range()], g, &vals[nx.range()], n, k, m);
    }
    if nb.needs_grad {
        add_colsum(&mut lo[nb.range()], g, m, n);
    }
}
