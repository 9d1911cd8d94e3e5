//! The standard model: stacked GRU or LSTM layers and a linear read-out, exactly as
//! `nn.GRU(n_u, H, num_layers=L, batch_first=True)` (or `nn.LSTM`) followed by
//! `nn.Linear(H, n_y)` in PyTorch, with the attribute names `gru`/`lstm` and `head`.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::cells::{Cell, CellKind, Linear};
use crate::error::RnnError;
use crate::model::{ModelDims, SequenceModel, StepJacobians, Tangents, axpy};
use crate::params::ParamStore;
use crate::tape::{NodeId, Tape};
use crate::train::{TrainableModel, WindowInputs};

/// Sizes of a [`StackedRnn`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StackedDims {
    /// Number of inputs n_u.
    pub n_u: usize,
    /// Hidden size H of every layer.
    pub hidden: usize,
    /// Number of stacked layers L.
    pub layers: usize,
    /// Number of outputs n_y.
    pub n_y: usize,
}

/// Stacked GRU/LSTM layers plus a linear read-out (the paper's "standard GRU").
///
/// As a [`SequenceModel`] the state is the concatenation of the layers' states, layer 0
/// first (`n_x = L·H` for the GRU, `2·L·H` for the LSTM with `[h_l | c_l]` per layer),
/// the state before step k is the hidden state after step k-1, and `y(k) = head(h_L(k))`.
/// Signals are in the (normalised) units the model was trained on; wrap it in
/// [`crate::Scaled`] for physical units.
#[derive(Debug, Clone, PartialEq)]
pub struct StackedRnn {
    kind: CellKind,
    dims: StackedDims,
    params: ParamStore,
    cells: Vec<Cell>,
    head: Linear,
}

impl StackedRnn {
    /// A model with PyTorch's default initialisation drawn from `ChaCha8Rng::seed_from_u64(seed)`
    /// (layers in order, then the head).
    pub fn new(kind: CellKind, dims: StackedDims, seed: u64) -> Result<StackedRnn, RnnError> {
        let mut model = StackedRnn::zeros(kind, dims)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for cell in &model.cells {
            cell.init_pytorch(&mut model.params, &mut rng);
        }
        model.head.init_pytorch(&mut model.params, &mut rng);
        Ok(model)
    }

    /// A model with all parameters zero (to be filled by [`StackedRnn::load_safetensors_bytes`]).
    pub fn zeros(kind: CellKind, dims: StackedDims) -> Result<StackedRnn, RnnError> {
        for (field, v) in
            [("n_u", dims.n_u), ("hidden", dims.hidden), ("layers", dims.layers), ("n_y", dims.n_y)]
        {
            if v == 0 {
                return Err(RnnError::InvalidConfig { field, reason: "must be positive".into() });
            }
        }
        let mut params = ParamStore::new();
        let mut cells = Vec::with_capacity(dims.layers);
        for l in 0..dims.layers {
            let input = if l == 0 { dims.n_u } else { dims.hidden };
            cells.push(Cell::new(kind, &mut params, kind.prefix(), l, input, dims.hidden)?);
        }
        let head = Linear::new(&mut params, "head.", dims.hidden, dims.n_y)?;
        Ok(StackedRnn { kind, dims, params, cells, head })
    }

    /// Loads weights saved under the PyTorch names (f32 or f64; see [`ParamStore`]).
    pub fn load_safetensors_bytes(&mut self, bytes: &[u8]) -> Result<(), RnnError> {
        self.params.load_safetensors_bytes(bytes)
    }

    /// Saves the weights as f64 safetensors under the PyTorch names.
    pub fn to_safetensors_bytes(&self) -> Result<Vec<u8>, RnnError> {
        self.params.to_safetensors_bytes()
    }

    /// GRU or LSTM.
    pub fn kind(&self) -> CellKind {
        self.kind
    }

    /// The sizes.
    pub fn stacked_dims(&self) -> StackedDims {
        self.dims
    }

    /// The layers.
    pub fn cells(&self) -> &[Cell] {
        &self.cells
    }

    /// The read-out.
    pub fn head(&self) -> &Linear {
        &self.head
    }

    fn layer_state(&self) -> usize {
        self.kind.state_mult() * self.dims.hidden
    }
}

impl TrainableModel for StackedRnn {
    fn n_inputs(&self) -> usize {
        self.dims.n_u
    }

    fn n_outputs(&self) -> usize {
        self.dims.n_y
    }

    fn params(&self) -> &ParamStore {
        &self.params
    }

    fn params_mut(&mut self) -> &mut ParamStore {
        &mut self.params
    }

    fn forward_window(
        &self,
        tape: &mut Tape,
        window: &WindowInputs<'_>,
        outputs: &mut Vec<NodeId>,
    ) -> Result<(), RnnError> {
        window.check(self.dims.n_u)?;
        let bsz = window.batch();
        let zero = tape.zeros(bsz, self.layer_state());
        let mut hs: Vec<NodeId> = vec![zero; self.cells.len()];
        outputs.clear();
        for k in 0..window.steps() {
            let mut inp = tape.constant(bsz, self.dims.n_u, window.step(k))?;
            for (cell, h) in self.cells.iter().zip(hs.iter_mut()) {
                *h = cell.step_tape(tape, inp, *h)?;
                inp = cell.output_tape(tape, *h)?;
            }
            outputs.push(self.head.forward_tape(tape, inp)?);
        }
        Ok(())
    }
}

impl StackedRnn {
    /// Steps layer `l` (input: `u` for l = 0, else the new h of the layer below, already in
    /// `x_next`) and writes the cell's local Jacobians into `jx` and `js`.
    #[allow(clippy::too_many_arguments)] // slices in, slices out: the allocation-free hot path
    fn layer_jacobians(
        &self,
        l: usize,
        u: &[f64],
        x: &[f64],
        x_next: &mut [f64],
        jx: &mut [f64],
        js: &mut [f64],
        cs: &mut [f64],
    ) {
        let (s, hd) = (self.layer_state(), self.dims.hidden);
        let (done, rest_x) = x_next.split_at_mut(l * s);
        let inp = if l == 0 { u } else { &done[(l - 1) * s..(l - 1) * s + hd] };
        let (x_l, x_next_l) = (&x[l * s..(l + 1) * s], &mut rest_x[..s]);
        self.cells[l].step_jacobians(&self.params, inp, x_l, x_next_l, jx, js, cs);
    }
}

impl SequenceModel for StackedRnn {
    fn dims(&self) -> ModelDims {
        ModelDims {
            n_x: self.dims.layers * self.layer_state(),
            n_u: self.dims.n_u,
            n_y: self.dims.n_y,
        }
    }

    fn scratch_len(&self) -> usize {
        let d = SequenceModel::dims(self);
        let s = self.layer_state();
        let cell = self.cells.iter().map(Cell::scratch_len).max().unwrap_or(0);
        let jx = s * self.dims.n_u.max(self.dims.hidden);
        cell + jx + s * s + d.n_x * (d.n_x + d.n_u)
    }

    fn tangent_scratch_len(&self, _width: usize) -> usize {
        let s = self.layer_state();
        let cell = self.cells.iter().map(Cell::scratch_len).max().unwrap_or(0);
        cell + s * self.dims.n_u.max(self.dims.hidden) + s * s
    }

    fn step_tangents(
        &self,
        x: &[f64],
        u: &[f64],
        x_next: &mut [f64],
        y: &mut [f64],
        tan: Tangents<'_>,
        scratch: &mut [f64],
    ) {
        let d = SequenceModel::dims(self);
        tan.check(d);
        let (s, hd, w) = (self.layer_state(), self.dims.hidden, tan.width);
        let cell_len = self.cells.iter().map(Cell::scratch_len).max().unwrap_or(0);
        let (cs, rest) = scratch.split_at_mut(cell_len);
        let (jxbuf, rest) = rest.split_at_mut(s * d.n_u.max(hd));
        let js = &mut rest[..s * s];
        // Layer by layer: dh_l' = Js_l dh_l + Jx_l (du for l = 0, dh_{l-1}' rows 0..H else).
        for (l, cell) in self.cells.iter().enumerate() {
            let ni = cell.input_size();
            let jx = &mut jxbuf[..s * ni];
            self.layer_jacobians(l, u, x, x_next, jx, js, cs);
            let (prev, cur) = tan.dx_next.split_at_mut(l * s * w);
            let din = if l == 0 { tan.du } else { &prev[(l - 1) * s * w..] };
            let dx_l = &tan.dx[l * s * w..(l + 1) * s * w];
            for (i, row) in cur[..s * w].chunks_exact_mut(w).enumerate() {
                row.fill(0.0);
                for (p, src) in dx_l.chunks_exact(w).enumerate() {
                    axpy(js[i * s + p], src, row);
                }
                for (p, src) in din.chunks_exact(w).take(ni).enumerate() {
                    axpy(jx[i * ni + p], src, row);
                }
            }
        }
        let last = (self.dims.layers - 1) * s;
        self.head.forward(&self.params, &x_next[last..last + hd], y);
        let wh = self.head.weight(&self.params);
        let h_rows = &tan.dx_next[last * w..(last + hd) * w];
        for (o, row) in tan.dy.chunks_exact_mut(w).enumerate() {
            row.fill(0.0);
            for (p, src) in h_rows.chunks_exact(w).enumerate() {
                axpy(wh[o * hd + p], src, row);
            }
        }
    }

    fn step(&self, x: &[f64], u: &[f64], x_next: &mut [f64], y: &mut [f64], scratch: &mut [f64]) {
        let s = self.layer_state();
        let hd = self.dims.hidden;
        for (l, cell) in self.cells.iter().enumerate() {
            let (done, rest) = x_next.split_at_mut(l * s);
            let inp = if l == 0 { u } else { &done[(l - 1) * s..(l - 1) * s + hd] };
            cell.step(&self.params, inp, &x[l * s..(l + 1) * s], &mut rest[..s], scratch);
        }
        let last = (self.dims.layers - 1) * s;
        self.head.forward(&self.params, &x_next[last..last + hd], y);
    }

    fn step_jacobians(
        &self,
        x: &[f64],
        u: &[f64],
        x_next: &mut [f64],
        y: &mut [f64],
        jac: &mut StepJacobians,
        scratch: &mut [f64],
    ) {
        let d = SequenceModel::dims(self);
        let (s, hd, nu) = (self.layer_state(), self.dims.hidden, d.n_u);
        let ncol = d.n_x + nu;
        let cell_len = self.cells.iter().map(Cell::scratch_len).max().unwrap_or(0);
        let (cs, rest) = scratch.split_at_mut(cell_len);
        let (jxbuf, rest) = rest.split_at_mut(s * nu.max(hd));
        let (js, rest) = rest.split_at_mut(s * s);
        // m = d x_next / d [x | u], row-major n_x × (n_x + n_u), built layer by layer:
        // M_l = Js_l E_l + Jx_l · (M_{l-1} rows 0..H)   (l = 0: Jx_0 at the u columns).
        let m = &mut rest[..d.n_x * ncol];
        m.fill(0.0);
        for (l, cell) in self.cells.iter().enumerate() {
            let ni = cell.input_size();
            let jx = &mut jxbuf[..s * ni];
            self.layer_jacobians(l, u, x, x_next, jx, js, cs);
            let (prev, cur) = m.split_at_mut(l * s * ncol);
            let cur = &mut cur[..s * ncol];
            for i in 0..s {
                let row = &mut cur[i * ncol..(i + 1) * ncol];
                row[l * s..(l + 1) * s].copy_from_slice(&js[i * s..(i + 1) * s]);
                if l == 0 {
                    row[d.n_x..].copy_from_slice(&jx[i * ni..(i + 1) * ni]);
                } else {
                    let pm = &prev[(l - 1) * s * ncol..];
                    for p in 0..hd {
                        let a = jx[i * ni + p];
                        if a != 0.0 {
                            for (rj, mj) in row.iter_mut().zip(&pm[p * ncol..(p + 1) * ncol]) {
                                *rj += a * mj;
                            }
                        }
                    }
                }
            }
        }
        let last = (self.dims.layers - 1) * s;
        self.head.forward(&self.params, &x_next[last..last + hd], y);
        for i in 0..d.n_x {
            for j in 0..d.n_x {
                jac.a[(i, j)] = m[i * ncol + j];
            }
            for j in 0..nu {
                jac.b[(i, j)] = m[i * ncol + d.n_x + j];
            }
        }
        // [C | D] = W_head · (M_L rows 0..H).
        let w = self.head.weight(&self.params);
        for o in 0..d.n_y {
            for j in 0..ncol {
                let mut acc = 0.0;
                for p in 0..hd {
                    acc += w[o * hd + p] * m[(last + p) * ncol + j];
                }
                if j < d.n_x {
                    jac.c[(o, j)] = acc;
                } else {
                    jac.d[(o, j - d.n_x)] = acc;
                }
            }
        }
    }
}
