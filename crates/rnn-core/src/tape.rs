//! The reverse-mode autodiff tape.
//!
//! An arena of nodes indexed by [`NodeId`]; node values live in one flat `Vec<f64>`,
//! gradients in a second one of the same length, and what fused ops save for their backward
//! pass (gates, targets) in a third, so that zeroing the gradients touches only values.
//! Every tensor is a dense row-major matrix `rows × cols`; by convention rows are batch
//! items and columns are features (a PyTorch `[B, F]`), parameters use PyTorch's layout
//! (`weight: [out, in]`, `bias: [1, out]`).
//!
//! [`Tape::reset`] truncates the arenas without freeing them, so a tape reused across
//! windows and epochs does not allocate once it has seen its largest window.
//! Leaves are parameters ([`Tape::begin`] registers every parameter of a [`ParamStore`] as
//! leaf `0..n`), differentiable variables and constants (inputs, targets: no gradient).
//! There are no second-order gradients. Each op lives in the submodule of its family with its
//! adjoint rule beside its forward ([`linalg`], [`elementwise`], [`layout`], [`reduce`],
//! [`fused`]), the derivative in the rule's doc; [`Tape::backward`] dispatches on the [`Op`].

mod elementwise;
mod fused;
mod layout;
mod linalg;
mod reduce;

use std::ops::Range;

use crate::error::{RnnError, shape_err};
use crate::params::{ParamId, ParamStore};

/// Index of a node on a [`Tape`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct NodeId(u32);

impl NodeId {
    fn ix(self) -> usize {
        self.0 as usize
    }
}

/// The closed set of operations. Shapes: `a: [m, k]` etc., row-major.
#[derive(Debug, Clone, Copy)]
enum Op {
    /// A parameter leaf (value copied from the store by [`Tape::begin`]).
    Param,
    /// A differentiable non-parameter leaf.
    Variable,
    /// A constant leaf (no gradient).
    Constant,
    /// `a[m,k] · b[k,n]`.
    MatMul(NodeId, NodeId),
    /// `a[m,k] · b[n,k]ᵀ`.
    MatMulT(NodeId, NodeId),
    /// `x[m,k] · w[n,k]ᵀ + b[1,n]` (PyTorch `Linear`).
    Linear { x: NodeId, w: NodeId, b: NodeId },
    /// `a + b`, `b` either the same shape or one row broadcast over the rows of `a`.
    Add(NodeId, NodeId),
    /// `a - b`, broadcasting like [`Op::Add`].
    Sub(NodeId, NodeId),
    /// Elementwise `a * b`, broadcasting like [`Op::Add`].
    Mul(NodeId, NodeId),
    /// `1 - a`.
    OneMinus(NodeId),
    /// Logistic sigmoid.
    Sigmoid(NodeId),
    /// Hyperbolic tangent.
    Tanh(NodeId),
    /// Rectified linear unit `max(a, 0)`.
    Relu(NodeId),
    /// Column concatenation of `extra[start..start+len]` (all with the same rows).
    Concat { start: u32, len: u32 },
    /// Columns `start..start+cols` of `x`.
    Slice { x: NodeId, start: u32 },
    /// Sum of all elements, `[1,1]`.
    Sum(NodeId),
    /// `Σ m (p - t)² / Σ m` over the nodes `extra[start..start+len]`; targets (and mask) in the
    /// saved arena.
    Mse { start: u32, len: u32, total: u32, masked: bool, count: f64 },
    /// Fused `torch.nn.GRUCell` step; saves `r, z, n, W_hn h + b_hn` in the saved arena.
    GruStep { x: NodeId, h: NodeId, w_ih: NodeId, w_hh: NodeId, b_ih: NodeId, b_hh: NodeId },
    /// Fused `torch.nn.LSTMCell` step on the packed state `[h | c]`; saves `i, f, g, o,
    /// tanh(c')` in the saved arena.
    LstmStep { x: NodeId, s: NodeId, w_ih: NodeId, w_hh: NodeId, b_ih: NodeId, b_hh: NodeId },
}

/// One entry of the tape.
#[derive(Debug, Clone, Copy)]
struct Node {
    op: Op,
    rows: usize,
    cols: usize,
    /// Offset of the value in `vals`.
    off: usize,
    /// Offset of data saved for the backward pass in `saved` (fused ops, MSE targets).
    aux: usize,
    needs_grad: bool,
}

impl Node {
    fn range(&self) -> Range<usize> {
        self.off..self.off + self.rows * self.cols
    }
}

/// A reverse-mode tape over dense f64 matrices. See the module doc.
#[derive(Debug, Default)]
pub struct Tape {
    nodes: Vec<Node>,
    vals: Vec<f64>,
    grads: Vec<f64>,
    extra: Vec<NodeId>,
    tmp: Vec<f64>,
    tmp2: Vec<f64>,
    saved: Vec<f64>,
    n_params: usize,
    n_param_values: usize,
}

fn shape_str(r: usize, c: usize) -> String {
    format!("[{r}, {c}]")
}

impl Tape {
    /// An empty tape.
    pub fn new() -> Tape {
        Tape::default()
    }

    /// Forgets all nodes; keeps the buffers' capacity.
    pub fn reset(&mut self) {
        self.nodes.clear();
        self.vals.clear();
        self.grads.clear();
        self.extra.clear();
        self.saved.clear();
        self.n_params = 0;
        self.n_param_values = 0;
    }

    /// Resets the tape and registers every parameter of `params` as a leaf: parameter
    /// `ParamId(i)` becomes node `i` (see [`Tape::param`]).
    pub fn begin(&mut self, params: &ParamStore) {
        self.reset();
        for id in params.ids() {
            let (r, c) = params.shape(id);
            self.push_leaf(Op::Param, r, c, params.get(id), true);
        }
        self.n_params = params.len();
        self.n_param_values = params.n_values();
    }

    /// The leaf node of parameter `id` (registered by [`Tape::begin`]).
    ///
    /// Panics if `id` was not registered (a programming error of the model).
    pub fn param(&self, id: ParamId) -> NodeId {
        assert!(
            id.index() < self.n_params,
            "Tape::param: parameter not registered; call Tape::begin"
        );
        NodeId(id.0)
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// True if the tape is empty.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// Shape `(rows, cols)` of a node.
    pub fn shape(&self, id: NodeId) -> (usize, usize) {
        let n = &self.nodes[id.ix()];
        (n.rows, n.cols)
    }

    /// Row-major value of a node.
    pub fn value(&self, id: NodeId) -> &[f64] {
        &self.vals[self.nodes[id.ix()].range()]
    }

    /// Gradient of the last [`Tape::backward`] loss with respect to a node (zeros for nodes
    /// that do not influence it or need no gradient).
    pub fn grad(&self, id: NodeId) -> &[f64] {
        let r = self.nodes[id.ix()].range();
        if self.grads.len() < r.end {
            return &[];
        }
        &self.grads[r]
    }

    /// Gradients of all parameters, flat in the layout of the [`ParamStore`] given to
    /// [`Tape::begin`] (valid after [`Tape::backward`]).
    pub fn param_grads(&self) -> &[f64] {
        &self.grads[..self.n_param_values.min(self.grads.len())]
    }

    fn push_leaf(
        &mut self,
        op: Op,
        rows: usize,
        cols: usize,
        data: &[f64],
        needs_grad: bool,
    ) -> NodeId {
        let off = self.vals.len();
        self.vals.extend_from_slice(&data[..rows * cols]);
        self.push_node(op, rows, cols, off, needs_grad)
    }

    fn push_node(
        &mut self,
        op: Op,
        rows: usize,
        cols: usize,
        off: usize,
        needs_grad: bool,
    ) -> NodeId {
        let id = NodeId(u32::try_from(self.nodes.len()).expect("tape has fewer than 2^32 nodes"));
        self.nodes.push(Node { op, rows, cols, off, aux: self.saved.len(), needs_grad });
        id
    }

    /// Allocates `rows*cols` values for a new node; returns its offset.
    fn alloc(&mut self, rows: usize, cols: usize) -> usize {
        let off = self.vals.len();
        self.vals.resize(off + rows * cols, 0.0);
        off
    }

    /// Reserves `n` saved values for the node about to be pushed (see `push_saved_node`);
    /// returns their offset.
    fn alloc_saved(&mut self, n: usize) -> usize {
        let aux = self.saved.len();
        self.saved.resize(aux + n, 0.0);
        aux
    }

    fn push_saved_node(
        &mut self,
        op: Op,
        rows: usize,
        cols: usize,
        off: usize,
        aux: usize,
        needs_grad: bool,
    ) -> NodeId {
        let id = self.push_node(op, rows, cols, off, needs_grad);
        self.nodes[id.ix()].aux = aux;
        id
    }

    fn node(&self, id: NodeId) -> Result<&Node, RnnError> {
        self.nodes
            .get(id.ix())
            .ok_or_else(|| shape_err("tape", format!("node < {}", self.nodes.len()), id.0))
    }

    fn check_data(
        op: &'static str,
        rows: usize,
        cols: usize,
        data: &[f64],
    ) -> Result<(), RnnError> {
        if data.len() != rows * cols {
            return Err(shape_err(op, rows * cols, data.len()));
        }
        Ok(())
    }

    /// A constant `rows × cols` leaf (inputs, no gradient). `data.len()` must be `rows*cols`.
    pub fn constant(&mut self, rows: usize, cols: usize, data: &[f64]) -> Result<NodeId, RnnError> {
        Self::check_data("constant", rows, cols, data)?;
        Ok(self.push_leaf(Op::Constant, rows, cols, data, false))
    }

    /// A constant zero `rows × cols` leaf (for example an initial state).
    pub fn zeros(&mut self, rows: usize, cols: usize) -> NodeId {
        let off = self.alloc(rows, cols);
        self.push_node(Op::Constant, rows, cols, off, false)
    }

    /// A differentiable `rows × cols` leaf that is not a parameter (its gradient is read
    /// with [`Tape::grad`]).
    pub fn variable(&mut self, rows: usize, cols: usize, data: &[f64]) -> Result<NodeId, RnnError> {
        Self::check_data("variable", rows, cols, data)?;
        Ok(self.push_leaf(Op::Variable, rows, cols, data, true))
    }

    /// Reverse sweep from the scalar `loss` (`[1, 1]`): afterwards [`Tape::grad`] and
    /// [`Tape::param_grads`] hold d loss / d node.
    pub fn backward(&mut self, loss: NodeId) -> Result<(), RnnError> {
        let nl = *self.node(loss)?;
        if (nl.rows, nl.cols) != (1, 1) {
            return Err(shape_err("backward", "a [1, 1] loss", shape_str(nl.rows, nl.cols)));
        }
        let Tape { nodes, vals, grads, extra, tmp, tmp2, saved, .. } = self;
        grads.clear();
        grads.resize(vals.len(), 0.0);
        grads[nl.off] = 1.0;
        for idx in (0..=loss.ix()).rev() {
            let node = nodes[idx];
            if !node.needs_grad {
                continue;
            }
            let (lo, hi) = grads.split_at_mut(node.off);
            let adj = Adjoint {
                node,
                g: &hi[..node.rows * node.cols],
                lo,
                nodes,
                vals,
                extra,
                saved,
                tmp,
                tmp2,
            };
            match node.op {
                Op::Param | Op::Variable | Op::Constant => {}
                Op::MatMul(a, b) => linalg::backward_matmul(adj, a, b),
                Op::MatMulT(a, b) => linalg::backward_matmul_t(adj, a, b),
                Op::Linear { x, w, b } => linalg::backward_linear(adj, x, w, b),
                Op::Add(a, b) | Op::Sub(a, b) => elementwise::backward_add_sub(adj, a, b),
                Op::Mul(a, b) => elementwise::backward_mul(adj, a, b),
                Op::OneMinus(a) => elementwise::backward_one_minus(adj, a),
                Op::Sigmoid(a) => elementwise::backward_sigmoid(adj, a),
                Op::Tanh(a) => elementwise::backward_tanh(adj, a),
                Op::Relu(a) => elementwise::backward_relu(adj, a),
                Op::Concat { start, len } => layout::backward_concat(adj, start, len),
                Op::Slice { x, start } => layout::backward_slice(adj, x, start),
                Op::Sum(x) => reduce::backward_sum(adj, x),
                Op::Mse { start, len, total, masked, count } => {
                    reduce::backward_mse(adj, start, len, total, masked, count)
                }
                Op::GruStep { x, h, w_ih, w_hh, b_ih, b_hh } => {
                    fused::backward_gru_step(adj, x, h, w_ih, w_hh, b_ih, b_hh)
                }
                Op::LstmStep { x, s, w_ih, w_hh, b_ih, b_hh } => {
                    fused::backward_lstm_step(adj, x, s, w_ih, w_hh, b_ih, b_hh)
                }
            }
        }
        Ok(())
    }
}

/// What the adjoint rule of one node reads and writes: the node and its gradient (complete
/// when the reverse sweep reaches it), the gradients of all earlier nodes (its inputs among
/// them), the tape's arenas and its scratch.
struct Adjoint<'a> {
    node: Node,
    g: &'a [f64],
    lo: &'a mut [f64],
    nodes: &'a [Node],
    vals: &'a [f64],
    extra: &'a [NodeId],
    saved: &'a [f64],
    tmp: &'a mut Vec<f64>,
    tmp2: &'a mut Vec<f64>,
}

#[cfg(test)]
mod tests;
