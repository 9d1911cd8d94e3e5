//! Elementwise ops (`add`, `sub`, `mul` with row broadcasting; `one_minus`, `sigmoid`, `tanh`,
//! `relu`), each with its adjoint rule.

use super::{Adjoint, Node, NodeId, Op, Tape, shape_str};
use crate::error::{RnnError, shape_err};
use crate::kernels::{sigmoid, tanh};

impl Tape {
    fn broadcast_check(
        &self,
        op: &'static str,
        a: NodeId,
        b: NodeId,
    ) -> Result<(Node, Node), RnnError> {
        let (na, nb) = (*self.node(a)?, *self.node(b)?);
        if nb.cols != na.cols || (nb.rows != na.rows && nb.rows != 1) {
            return Err(shape_err(
                op,
                format!("{} or [1, {}]", shape_str(na.rows, na.cols), na.cols),
                shape_str(nb.rows, nb.cols),
            ));
        }
        Ok((na, nb))
    }

    fn binary(
        &mut self,
        op: Op,
        a: NodeId,
        b: NodeId,
        name: &'static str,
        f: fn(f64, f64) -> f64,
    ) -> Result<NodeId, RnnError> {
        let (na, nb) = self.broadcast_check(name, a, b)?;
        let off = self.alloc(na.rows, na.cols);
        let (inp, out) = self.vals.split_at_mut(off);
        let (va, vb) = (&inp[na.range()], &inp[nb.range()]);
        let n = na.cols;
        for (i, (o, x)) in out[..na.rows * n].iter_mut().zip(va).enumerate() {
            let y = if nb.rows == 1 { vb[i % n] } else { vb[i] };
            *o = f(*x, y);
        }
        Ok(self.push_node(op, na.rows, na.cols, off, na.needs_grad || nb.needs_grad))
    }

    /// `a + b`; `b` is `a`'s shape or one row `[1, cols]` broadcast over the rows.
    pub fn add(&mut self, a: NodeId, b: NodeId) -> Result<NodeId, RnnError> {
        self.binary(Op::Add(a, b), a, b, "add", |x, y| x + y)
    }

    /// `a - b`; broadcasting as [`Tape::add`].
    pub fn sub(&mut self, a: NodeId, b: NodeId) -> Result<NodeId, RnnError> {
        self.binary(Op::Sub(a, b), a, b, "sub", |x, y| x - y)
    }

    /// Elementwise `a * b`; `b` is `a`'s shape or one row `[1, cols]` broadcast over the rows
    /// (for example a per-signal scale).
    pub fn mul(&mut self, a: NodeId, b: NodeId) -> Result<NodeId, RnnError> {
        self.binary(Op::Mul(a, b), a, b, "mul", |x, y| x * y)
    }

    fn unary(&mut self, op: Op, a: NodeId, f: fn(f64) -> f64) -> Result<NodeId, RnnError> {
        let na = *self.node(a)?;
        let off = self.alloc(na.rows, na.cols);
        let (inp, out) = self.vals.split_at_mut(off);
        for (o, x) in out.iter_mut().zip(&inp[na.range()]) {
            *o = f(*x);
        }
        Ok(self.push_node(op, na.rows, na.cols, off, na.needs_grad))
    }

    /// `1 - a`.
    pub fn one_minus(&mut self, a: NodeId) -> Result<NodeId, RnnError> {
        self.unary(Op::OneMinus(a), a, |x| 1.0 - x)
    }

    /// Logistic sigmoid, elementwise.
    pub fn sigmoid(&mut self, a: NodeId) -> Result<NodeId, RnnError> {
        self.unary(Op::Sigmoid(a), a, sigmoid)
    }

    /// `tanh`, elementwise.
    pub fn tanh(&mut self, a: NodeId) -> Result<NodeId, RnnError> {
        self.unary(Op::Tanh(a), a, tanh)
    }

    /// Rectified linear unit `max(a, 0)`, elementwise (the hinge of an inequality penalty).
    /// Its derivative is taken as 0 at `a = 0`.
    pub fn relu(&mut self, a: NodeId) -> Result<NodeId, RnnError> {
        self.unary(Op::Relu(a), a, |x| x.max(0.0))
    }
}

/// The adjoint rule of [`Tape::add`] and [`Tape::sub`]: y = a ± b: da += dy, db += ±dy (summed over
/// rows when b is broadcast).
pub(super) fn backward_add_sub(adj: Adjoint<'_>, a: NodeId, b: NodeId) {
    let Adjoint { node, g, lo, nodes, .. } = adj;
    let nd = |id: NodeId| nodes[id.ix()];
    let sign = if matches!(node.op, Op::Sub(..)) { -1.0 } else { 1.0 };
    let (na, nb) = (nd(a), nd(b));
    if na.needs_grad {
        for (d, gi) in lo[na.range()].iter_mut().zip(g) {
            *d += gi;
        }
    }
    if nb.needs_grad {
        let db = &mut lo[nb.range()];
        if nb.rows == 1 && na.rows != 1 {
            for (i, gi) in g.iter().enumerate() {
                db[i % node.cols] += sign * gi;
            }
        } else {
            for (d, gi) in db.iter_mut().zip(g) {
                *d += sign * gi;
            }
        }
    }
}

/// The adjoint rule of [`Tape::mul`]: y = a ⊙ b: da += dy ⊙ b, db += dy ⊙ a (summed over rows when
/// b is broadcast).
pub(super) fn backward_mul(adj: Adjoint<'_>, a: NodeId, b: NodeId) {
    let Adjoint { node, g, lo, nodes, vals, .. } = adj;
    let nd = |id: NodeId| nodes[id.ix()];
    let (na, nb) = (nd(a), nd(b));
    let bcast = nb.rows == 1 && na.rows != 1;
    let cols = node.cols;
    if na.needs_grad {
        let vb = &vals[nb.range()];
        for (i, (d, gi)) in lo[na.range()].iter_mut().zip(g).enumerate() {
            *d += gi * if bcast { vb[i % cols] } else { vb[i] };
        }
    }
    if nb.needs_grad {
        let va = &vals[na.range()];
        let db = &mut lo[nb.range()];
        for (i, (gi, ai)) in g.iter().zip(va).enumerate() {
            db[if bcast { i % cols } else { i }] += gi * ai;
        }
    }
}

/// The adjoint rule of [`Tape::one_minus`]: y = 1 - a: da -= dy.
pub(super) fn backward_one_minus(adj: Adjoint<'_>, a: NodeId) {
    let Adjoint { g, lo, nodes, .. } = adj;
    let nd = |id: NodeId| nodes[id.ix()];
    for (d, gi) in lo[nd(a).range()].iter_mut().zip(g) {
        *d -= gi;
    }
}

/// The adjoint rule of [`Tape::sigmoid`]: y = σ(a): da += dy y (1 - y).
pub(super) fn backward_sigmoid(adj: Adjoint<'_>, a: NodeId) {
    let Adjoint { node, g, lo, nodes, vals, .. } = adj;
    let nd = |id: NodeId| nodes[id.ix()];
    let y = &vals[node.range()];
    for ((d, gi), yi) in lo[nd(a).range()].iter_mut().zip(g).zip(y) {
        *d += gi * yi * (1.0 - yi);
    }
}

/// The adjoint rule of [`Tape::tanh`]: y = tanh(a): da += dy (1 - y²).
pub(super) fn backward_tanh(adj: Adjoint<'_>, a: NodeId) {
    let Adjoint { node, g, lo, nodes, vals, .. } = adj;
    let nd = |id: NodeId| nodes[id.ix()];
    let y = &vals[node.range()];
    for ((d, gi), yi) in lo[nd(a).range()].iter_mut().zip(g).zip(y) {
        *d += gi * (1.0 - yi * yi);
    }
}

/// The adjoint rule of [`Tape::relu`]: y = max(a, 0): da += dy [a > 0] (0 at the kink a = 0).
pub(super) fn backward_relu(adj: Adjoint<'_>, a: NodeId) {
    let Adjoint { g, lo, nodes, vals, .. } = adj;
    let nd = |id: NodeId| nodes[id.ix()];
    let na = nd(a);
    for (d, (gi, ai)) in lo[na.range()].iter_mut().zip(g.iter().zip(&vals[na.range()])) {
        if *ai > 0.0 {
            *d += gi;
        }
    }
}
