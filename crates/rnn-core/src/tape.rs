//! The reverse-mode autodiff tape.
//!
//! An arena of nodes indexed by [`NodeId`]; node values live in one flat `Vec<f64>`,
//! gradients in a second one of the same length, and what fused ops save for their backward
//! pass (gates, targets) in a third, so that zeroing the gradients touches only values. Every tensor is a dense row-major matrix `rows × cols`; by convention rows are batch
//! items and columns are features (a PyTorch `[B, F]`), parameters use PyTorch's layout
//! (`weight: [out, in]`, `bias: [1, out]`).
//!
//! [`Tape::reset`] truncates the arenas without freeing them, so a tape reused across
//! windows and epochs does not allocate once it has seen its largest window.
//! Leaves are parameters ([`Tape::begin`] registers every parameter of a [`ParamStore`] as
//! leaf `0..n`), differentiable variables and constants (inputs, targets: no gradient).
//! There are no second-order gradients. All adjoint rules are in [`Tape::backward`], one
//! `match` arm per [`Op`] with the derivative in a comment.

use std::ops::Range;

use crate::error::{RnnError, shape_err};
use crate::kernels::{add_colsum, gemm_nn, gemm_nt, gemm_tn, sigmoid, tanh};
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

    fn check_cell(
        &self,
        op: &'static str,
        gates: usize,
        x: NodeId,
        state: NodeId,
        state_mult: usize,
        w: [NodeId; 4],
    ) -> Result<[Node; 6], RnnError> {
        let (nx, ns) = (*self.node(x)?, *self.node(state)?);
        let [w_ih, w_hh, b_ih, b_hh] =
            [*self.node(w[0])?, *self.node(w[1])?, *self.node(w[2])?, *self.node(w[3])?];
        let h = w_hh.cols;
        let want = [
            (w_ih, (gates * h, nx.cols)),
            (w_hh, (gates * h, h)),
            (b_ih, (1, gates * h)),
            (b_hh, (1, gates * h)),
            (ns, (nx.rows, state_mult * h)),
        ];
        for (n, (r, c)) in want {
            if (n.rows, n.cols) != (r, c) {
                return Err(shape_err(op, shape_str(r, c), shape_str(n.rows, n.cols)));
            }
        }
        Ok([nx, ns, w_ih, w_hh, b_ih, b_hh])
    }

    /// Fused `torch.nn.GRUCell` step on a batch: `x: [B, I]`, `h: [B, H]`,
    /// `w_ih: [3H, I]`, `w_hh: [3H, H]`, `b_ih, b_hh: [1, 3H]` (gate rows r, z, n);
    /// returns `h': [B, H]`:
    ///
    /// ```text
    /// r = σ(W_ir x + b_ir + W_hr h + b_hr)
    /// z = σ(W_iz x + b_iz + W_hz h + b_hz)
    /// n = tanh(W_in x + b_in + r ⊙ (W_hn h + b_hn))
    /// h' = (1 - z) ⊙ n + z ⊙ h
    /// ```
    pub fn gru_step(
        &mut self,
        x: NodeId,
        h: NodeId,
        w_ih: NodeId,
        w_hh: NodeId,
        b_ih: NodeId,
        b_hh: NodeId,
    ) -> Result<NodeId, RnnError> {
        let [nx, nh, nwi, nwh, nbi, nbh] =
            self.check_cell("gru_step", 3, x, h, 1, [w_ih, w_hh, b_ih, b_hh])?;
        let (bsz, ni, hd) = (nx.rows, nx.cols, nh.cols);
        let g3 = 3 * hd;
        let bh = bsz * hd;
        let off = self.alloc(bsz, hd);
        let aux = self.alloc_saved(4 * bh);
        let Tape { vals, tmp, saved, .. } = self;
        tmp.clear();
        tmp.resize(2 * bsz * g3, 0.0);
        let (gi, gh) = tmp.split_at_mut(bsz * g3);
        let (inp, out) = vals.split_at_mut(off);
        for b in 0..bsz {
            gi[b * g3..(b + 1) * g3].copy_from_slice(&inp[nbi.range()]);
            gh[b * g3..(b + 1) * g3].copy_from_slice(&inp[nbh.range()]);
        }
        gemm_nt(gi, &inp[nx.range()], &inp[nwi.range()], bsz, g3, ni);
        gemm_nt(gh, &inp[nh.range()], &inp[nwh.range()], bsz, g3, hd);
        let hv = &inp[nh.range()];
        let hn = &mut out[..bh];
        let (r_s, rest) = saved[aux..aux + 4 * bh].split_at_mut(bh);
        let (z_s, rest) = rest.split_at_mut(bh);
        let (n_s, ghn_s) = rest.split_at_mut(bh);
        for b in 0..bsz {
            let (gib, ghb) = (&gi[b * g3..(b + 1) * g3], &gh[b * g3..(b + 1) * g3]);
            for j in 0..hd {
                let q = b * hd + j;
                let r = sigmoid(gib[j] + ghb[j]);
                let z = sigmoid(gib[hd + j] + ghb[hd + j]);
                let ghn = ghb[2 * hd + j];
                let n = tanh(gib[2 * hd + j] + r * ghn);
                hn[q] = (1.0 - z) * n + z * hv[q];
                r_s[q] = r;
                z_s[q] = z;
                n_s[q] = n;
                ghn_s[q] = ghn;
            }
        }
        let ng = [nx, nh, nwi, nwh, nbi, nbh].iter().any(|n| n.needs_grad);
        Ok(self.push_saved_node(
            Op::GruStep { x, h, w_ih, w_hh, b_ih, b_hh },
            bsz,
            hd,
            off,
            aux,
            ng,
        ))
    }

    /// Fused `torch.nn.LSTMCell` step on a batch with the packed state `s = [h | c]: [B, 2H]`,
    /// `x: [B, I]`, `w_ih: [4H, I]`, `w_hh: [4H, H]`, `b_ih, b_hh: [1, 4H]` (gate rows
    /// i, f, g, o); returns `s' = [h' | c']: [B, 2H]`:
    ///
    /// ```text
    /// (i, f, g, o) = (σ, σ, tanh, σ)(W_ih x + b_ih + W_hh h + b_hh)
    /// c' = f ⊙ c + i ⊙ g
    /// h' = o ⊙ tanh(c')
    /// ```
    pub fn lstm_step(
        &mut self,
        x: NodeId,
        s: NodeId,
        w_ih: NodeId,
        w_hh: NodeId,
        b_ih: NodeId,
        b_hh: NodeId,
    ) -> Result<NodeId, RnnError> {
        let [nx, ns, nwi, nwh, nbi, nbh] =
            self.check_cell("lstm_step", 4, x, s, 2, [w_ih, w_hh, b_ih, b_hh])?;
        let (bsz, ni, hd) = (nx.rows, nx.cols, nwh.cols);
        let g4 = 4 * hd;
        let bh = bsz * hd;
        let off = self.alloc(bsz, 2 * hd);
        let aux = self.alloc_saved(5 * bh);
        let Tape { vals, tmp, tmp2, saved: saved_arena, .. } = self;
        tmp.clear();
        tmp.resize(bsz * g4, 0.0);
        tmp2.clear();
        tmp2.resize(bh, 0.0);
        let (inp, out) = vals.split_at_mut(off);
        let sv = &inp[ns.range()];
        for b in 0..bsz {
            tmp2[b * hd..(b + 1) * hd].copy_from_slice(&sv[b * 2 * hd..b * 2 * hd + hd]);
            let row = &mut tmp[b * g4..(b + 1) * g4];
            for ((t, bi), bh_) in row.iter_mut().zip(&inp[nbi.range()]).zip(&inp[nbh.range()]) {
                *t = bi + bh_;
            }
        }
        gemm_nt(tmp, &inp[nx.range()], &inp[nwi.range()], bsz, g4, ni);
        gemm_nt(tmp, tmp2, &inp[nwh.range()], bsz, g4, hd);
        let sn = &mut out[..2 * bh];
        let saved = &mut saved_arena[aux..aux + 5 * bh];
        for b in 0..bsz {
            let a = &tmp[b * g4..(b + 1) * g4];
            for j in 0..hd {
                let q = b * hd + j;
                let i = sigmoid(a[j]);
                let f = sigmoid(a[hd + j]);
                let g = tanh(a[2 * hd + j]);
                let o = sigmoid(a[3 * hd + j]);
                let c = f * sv[b * 2 * hd + hd + j] + i * g;
                let tc = tanh(c);
                sn[b * 2 * hd + j] = o * tc;
                sn[b * 2 * hd + hd + j] = c;
                saved[q] = i;
                saved[bh + q] = f;
                saved[2 * bh + q] = g;
                saved[3 * bh + q] = o;
                saved[4 * bh + q] = tc;
            }
        }
        let ng = [nx, ns, nwi, nwh, nbi, nbh].iter().any(|n| n.needs_grad);
        Ok(self.push_saved_node(
            Op::LstmStep { x, s, w_ih, w_hh, b_ih, b_hh },
            bsz,
            2 * hd,
            off,
            aux,
            ng,
        ))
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
            let g = &hi[..node.rows * node.cols];
            let nd = |id: NodeId| nodes[id.ix()];
            match node.op {
                Op::Param | Op::Variable | Op::Constant => {}
                // y = a b: da += dy bᵀ, db += aᵀ dy.
                Op::MatMul(a, b) => {
                    let (na, nb) = (nd(a), nd(b));
                    let (m, k, n) = (na.rows, na.cols, nb.cols);
                    if na.needs_grad {
                        gemm_nt(&mut lo[na.range()], g, &vals[nb.range()], m, k, n);
                    }
                    if nb.needs_grad {
                        gemm_tn(&mut lo[nb.range()], &vals[na.range()], g, k, n, m);
                    }
                }
                // y = a bᵀ: da += dy b, db += dyᵀ a.
                Op::MatMulT(a, b) => {
                    let (na, nb) = (nd(a), nd(b));
                    let (m, k, n) = (na.rows, na.cols, nb.rows);
                    if na.needs_grad {
                        gemm_nn(&mut lo[na.range()], g, &vals[nb.range()], m, k, n);
                    }
                    if nb.needs_grad {
                        gemm_tn(&mut lo[nb.range()], g, &vals[na.range()], n, k, m);
                    }
                }
                // y = x wᵀ + 1 b: dx += dy w, dw += dyᵀ x, db += 1ᵀ dy.
                Op::Linear { x, w, b } => {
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
                // y = a ± b: da += dy, db += ±dy (summed over rows when b is broadcast).
                Op::Add(a, b) | Op::Sub(a, b) => {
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
                // y = a ⊙ b: da += dy ⊙ b, db += dy ⊙ a (summed over rows when b is broadcast).
                Op::Mul(a, b) => {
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
                // y = 1 - a: da -= dy.
                Op::OneMinus(a) => {
                    for (d, gi) in lo[nd(a).range()].iter_mut().zip(g) {
                        *d -= gi;
                    }
                }
                // y = σ(a): da += dy y (1 - y).
                Op::Sigmoid(a) => {
                    let y = &vals[node.range()];
                    for ((d, gi), yi) in lo[nd(a).range()].iter_mut().zip(g).zip(y) {
                        *d += gi * yi * (1.0 - yi);
                    }
                }
                // y = tanh(a): da += dy (1 - y²).
                Op::Tanh(a) => {
                    let y = &vals[node.range()];
                    for ((d, gi), yi) in lo[nd(a).range()].iter_mut().zip(g).zip(y) {
                        *d += gi * (1.0 - yi * yi);
                    }
                }
                // y = max(a, 0): da += dy [a > 0] (0 at the kink a = 0).
                Op::Relu(a) => {
                    let na = nd(a);
                    for (d, (gi, ai)) in
                        lo[na.range()].iter_mut().zip(g.iter().zip(&vals[na.range()]))
                    {
                        if *ai > 0.0 {
                            *d += gi;
                        }
                    }
                }
                // y = [a | b | …]: each part receives its block of columns of dy.
                Op::Concat { start, len } => {
                    let cols = node.cols;
                    let mut c0 = 0;
                    for &p in &extra[start as usize..(start + len) as usize] {
                        let np = nd(p);
                        if np.needs_grad {
                            let dp = &mut lo[np.range()];
                            for r in 0..node.rows {
                                for (d, gi) in dp[r * np.cols..(r + 1) * np.cols]
                                    .iter_mut()
                                    .zip(&g[r * cols + c0..])
                                {
                                    *d += gi;
                                }
                            }
                        }
                        c0 += np.cols;
                    }
                }
                // y = x[:, s..s+n]: dx[:, s..s+n] += dy.
                Op::Slice { x, start } => {
                    let nx = nd(x);
                    let dx = &mut lo[nx.range()];
                    let (s, n) = (start as usize, node.cols);
                    for r in 0..node.rows {
                        for (d, gi) in dx[r * nx.cols + s..r * nx.cols + s + n]
                            .iter_mut()
                            .zip(&g[r * n..(r + 1) * n])
                        {
                            *d += gi;
                        }
                    }
                }
                // y = Σ x: dx += dy.
                Op::Sum(x) => {
                    let g0 = g[0];
                    for d in &mut lo[nd(x).range()] {
                        *d += g0;
                    }
                }
                // y = Σ m (p - t)² / Σ m: dp += dy 2 m (p - t) / Σ m.
                Op::Mse { start, len, total, masked, count } => {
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
                // h' = (1-z) n + z h, n = tanh(a_n), a_n = gi_n + r ghn, r = σ(a_r), z = σ(a_z):
                //   dn = dh' (1-z), dz = dh' (h - n), dh|direct = dh' z,
                //   da_n = dn (1 - n²), dr = da_n ghn, dghn = da_n r,
                //   da_r = dr r (1-r), da_z = dz z (1-z);
                //   Gi = [da_r, da_z, da_n], Gh = [da_r, da_z, da_n r] (rows of a batch):
                //   dx += Gi W_ih, dh += Gh W_hh, dW_ih += Giᵀ x, dW_hh += Ghᵀ h,
                //   db_ih += 1ᵀ Gi, db_hh += 1ᵀ Gh.
                Op::GruStep { x, h, w_ih, w_hh, b_ih, b_hh } => {
                    let (nx, nh) = (nd(x), nd(h));
                    let (bsz, ni, hd) = (nx.rows, nx.cols, nh.cols);
                    let (g3, bh) = (3 * hd, bsz * hd);
                    let sv = &saved[node.aux..node.aux + 4 * bh];
                    let (r_s, z_s, n_s, ghn_s) =
                        (&sv[..bh], &sv[bh..2 * bh], &sv[2 * bh..3 * bh], &sv[3 * bh..]);
                    let hv = &vals[nh.range()];
                    tmp.clear();
                    tmp.resize(2 * bsz * g3, 0.0);
                    let (gi, gh) = tmp.split_at_mut(bsz * g3);
                    for b in 0..bsz {
                        for j in 0..hd {
                            let q = b * hd + j;
                            let (r, z, n) = (r_s[q], z_s[q], n_s[q]);
                            let dhn = g[q];
                            let dn = dhn * (1.0 - z);
                            let dz = dhn * (hv[q] - n);
                            let dan = dn * (1.0 - n * n);
                            let dar = dan * ghn_s[q] * r * (1.0 - r);
                            let daz = dz * z * (1.0 - z);
                            gi[b * g3 + j] = dar;
                            gi[b * g3 + hd + j] = daz;
                            gi[b * g3 + 2 * hd + j] = dan;
                            gh[b * g3 + j] = dar;
                            gh[b * g3 + hd + j] = daz;
                            gh[b * g3 + 2 * hd + j] = dan * r;
                        }
                    }
                    if nh.needs_grad {
                        let dh = &mut lo[nh.range()];
                        for (q, d) in dh.iter_mut().enumerate() {
                            *d += g[q] * z_s[q];
                        }
                        gemm_nn(dh, gh, &vals[nd(w_hh).range()], bsz, hd, g3);
                    }
                    if nx.needs_grad {
                        gemm_nn(&mut lo[nx.range()], gi, &vals[nd(w_ih).range()], bsz, ni, g3);
                    }
                    if nd(w_ih).needs_grad {
                        gemm_tn(&mut lo[nd(w_ih).range()], gi, &vals[nx.range()], g3, ni, bsz);
                    }
                    if nd(w_hh).needs_grad {
                        gemm_tn(&mut lo[nd(w_hh).range()], gh, hv, g3, hd, bsz);
                    }
                    if nd(b_ih).needs_grad {
                        add_colsum(&mut lo[nd(b_ih).range()], gi, bsz, g3);
                    }
                    if nd(b_hh).needs_grad {
                        add_colsum(&mut lo[nd(b_hh).range()], gh, bsz, g3);
                    }
                }
                // c' = f c + i g, h' = o tanh(c'), gates from a = W_ih x + b_ih + W_hh h + b_hh:
                //   do = dh' tanh(c'), dc~ = dc' + dh' o (1 - tanh²(c')),
                //   di = dc~ g, dg = dc~ i, df = dc~ c, dc += dc~ f;
                //   G = [di i(1-i), df f(1-f), dg (1-g²), do o(1-o)]:
                //   dx += G W_ih, dh += G W_hh, dW_ih += Gᵀ x, dW_hh += Gᵀ h, db_* += 1ᵀ G.
                Op::LstmStep { x, s, w_ih, w_hh, b_ih, b_hh } => {
                    let (nx, ns) = (nd(x), nd(s));
                    let (bsz, ni, hd) = (nx.rows, nx.cols, node.cols / 2);
                    let (g4, bh) = (4 * hd, bsz * hd);
                    let sv = &saved[node.aux..node.aux + 5 * bh];
                    let sp = &vals[ns.range()];
                    tmp.clear();
                    tmp.resize(bsz * g4, 0.0);
                    tmp2.clear();
                    tmp2.resize(2 * bh, 0.0);
                    let (hprev, dhprev) = tmp2.split_at_mut(bh);
                    let ds_prev_needed = ns.needs_grad;
                    for b in 0..bsz {
                        hprev[b * hd..(b + 1) * hd]
                            .copy_from_slice(&sp[b * 2 * hd..b * 2 * hd + hd]);
                        for j in 0..hd {
                            let q = b * hd + j;
                            let (i, f, gg, o, tc) =
                                (sv[q], sv[bh + q], sv[2 * bh + q], sv[3 * bh + q], sv[4 * bh + q]);
                            let dh = g[b * 2 * hd + j];
                            let dc = g[b * 2 * hd + hd + j];
                            let dout = dh * tc;
                            let dct = dc + dh * o * (1.0 - tc * tc);
                            let c_prev = sp[b * 2 * hd + hd + j];
                            let a = &mut tmp[b * g4..(b + 1) * g4];
                            a[j] = dct * gg * i * (1.0 - i);
                            a[hd + j] = dct * c_prev * f * (1.0 - f);
                            a[2 * hd + j] = dct * i * (1.0 - gg * gg);
                            a[3 * hd + j] = dout * o * (1.0 - o);
                            if ds_prev_needed {
                                lo[ns.off + b * 2 * hd + hd + j] += dct * f;
                            }
                        }
                    }
                    let gm = &tmp[..bsz * g4];
                    if ds_prev_needed {
                        gemm_nn(dhprev, gm, &vals[nd(w_hh).range()], bsz, hd, g4);
                        for b in 0..bsz {
                            for j in 0..hd {
                                lo[ns.off + b * 2 * hd + j] += dhprev[b * hd + j];
                            }
                        }
                    }
                    if nx.needs_grad {
                        gemm_nn(&mut lo[nx.range()], gm, &vals[nd(w_ih).range()], bsz, ni, g4);
                    }
                    if nd(w_ih).needs_grad {
                        gemm_tn(&mut lo[nd(w_ih).range()], gm, &vals[nx.range()], g4, ni, bsz);
                    }
                    if nd(w_hh).needs_grad {
                        gemm_tn(&mut lo[nd(w_hh).range()], gm, hprev, g4, hd, bsz);
                    }
                    if nd(b_ih).needs_grad {
                        add_colsum(&mut lo[nd(b_ih).range()], gm, bsz, g4);
                    }
                    if nd(b_hh).needs_grad {
                        add_colsum(&mut lo[nd(b_hh).range()], gm, bsz, g4);
                    }
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests;
