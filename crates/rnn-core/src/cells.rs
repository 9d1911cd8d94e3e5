//! GRU and LSTM cells and the linear read-out, each usable on the [`Tape`] (training, any
//! batch size) and in plain f64 form with analytic Jacobians (control, one sample).
//!
//! A cell owns only [`ParamId`]s; the values live in a [`ParamStore`], under PyTorch's names
//! `{prefix}weight_ih_l{k}`, `{prefix}weight_hh_l{k}`, `{prefix}bias_ih_l{k}`,
//! `{prefix}bias_hh_l{k}` (gate rows r, z, n for the GRU and i, f, g, o for the LSTM), so a
//! prefix `"gru."` gives exactly the `state_dict` of a `torch.nn.GRU` attribute named `gru`.
//!
//! The *state* of a cell is `h` (length H) for the GRU and the packed `[h | c]` (length 2H)
//! for the LSTM; its *output* (what the next layer or the head sees) is always the first H
//! entries of the state.

use rand::Rng;

use crate::error::RnnError;
use crate::kernels::{sigmoid, tanh};
use crate::params::{ParamId, ParamStore};
use crate::tape::{NodeId, Tape};

/// Which recurrent cell a model uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CellKind {
    /// `torch.nn.GRU` (gates r, z, n).
    Gru,
    /// `torch.nn.LSTM` (gates i, f, g, o).
    Lstm,
}

impl CellKind {
    /// Number of gate blocks (3 or 4).
    pub fn gates(self) -> usize {
        match self {
            CellKind::Gru => 3,
            CellKind::Lstm => 4,
        }
    }

    /// State length per unit of hidden size (1 for the GRU, 2 for the LSTM's `[h | c]`).
    pub fn state_mult(self) -> usize {
        match self {
            CellKind::Gru => 1,
            CellKind::Lstm => 2,
        }
    }

    /// PyTorch attribute prefix of the standard model (`"gru."` or `"lstm."`).
    pub fn prefix(self) -> &'static str {
        match self {
            CellKind::Gru => "gru.",
            CellKind::Lstm => "lstm.",
        }
    }
}

/// One recurrent layer (GRU or LSTM) with PyTorch parameter names.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    kind: CellKind,
    input: usize,
    hidden: usize,
    w_ih: ParamId,
    w_hh: ParamId,
    b_ih: ParamId,
    b_hh: ParamId,
}

impl Cell {
    /// Registers the four parameters `{prefix}weight_ih_l{layer}` `[G·H, input]`,
    /// `{prefix}weight_hh_l{layer}` `[G·H, H]`, `{prefix}bias_ih_l{layer}`,
    /// `{prefix}bias_hh_l{layer}` `[G·H]` (G = 3 or 4 gates) in `params`, zero-valued.
    pub fn new(
        kind: CellKind,
        params: &mut ParamStore,
        prefix: &str,
        layer: usize,
        input: usize,
        hidden: usize,
    ) -> Result<Cell, RnnError> {
        if input == 0 || hidden == 0 {
            return Err(RnnError::InvalidConfig {
                field: "hidden",
                reason: format!("cell sizes must be positive (input {input}, hidden {hidden})"),
            });
        }
        let g = kind.gates() * hidden;
        Ok(Cell {
            kind,
            input,
            hidden,
            w_ih: params.add_matrix(&format!("{prefix}weight_ih_l{layer}"), g, input)?,
            w_hh: params.add_matrix(&format!("{prefix}weight_hh_l{layer}"), g, hidden)?,
            b_ih: params.add_vector(&format!("{prefix}bias_ih_l{layer}"), g)?,
            b_hh: params.add_vector(&format!("{prefix}bias_hh_l{layer}"), g)?,
        })
    }

    /// PyTorch's default initialisation: every parameter from U(-1/√H, 1/√H).
    pub fn init_pytorch(&self, params: &mut ParamStore, rng: &mut impl Rng) {
        let bound = 1.0 / (self.hidden as f64).sqrt();
        for id in [self.w_ih, self.w_hh, self.b_ih, self.b_hh] {
            params.init_uniform(id, bound, rng);
        }
    }

    /// GRU or LSTM.
    pub fn kind(&self) -> CellKind {
        self.kind
    }

    /// Input size I.
    pub fn input_size(&self) -> usize {
        self.input
    }

    /// Hidden size H (the output length).
    pub fn hidden_size(&self) -> usize {
        self.hidden
    }

    /// State length S: H (GRU) or 2H (LSTM, packed `[h | c]`).
    pub fn state_size(&self) -> usize {
        self.kind.state_mult() * self.hidden
    }

    /// The parameter ids `[w_ih, w_hh, b_ih, b_hh]`.
    pub fn param_ids(&self) -> [ParamId; 4] {
        [self.w_ih, self.w_hh, self.b_ih, self.b_hh]
    }

    /// One fused step on the tape: `x: [B, I]`, `state: [B, S]` -> new state `[B, S]`
    /// (parameters must be registered by [`Tape::begin`]).
    pub fn step_tape(&self, tape: &mut Tape, x: NodeId, state: NodeId) -> Result<NodeId, RnnError> {
        let [a, b, c, d] = self.param_ids().map(|p| tape.param(p));
        match self.kind {
            CellKind::Gru => tape.gru_step(x, state, a, b, c, d),
            CellKind::Lstm => tape.lstm_step(x, state, a, b, c, d),
        }
    }

    /// The output `[B, H]` of a state node (the state itself for the GRU, a slice for the LSTM).
    pub fn output_tape(&self, tape: &mut Tape, state: NodeId) -> Result<NodeId, RnnError> {
        match self.kind {
            CellKind::Gru => Ok(state),
            CellKind::Lstm => tape.slice(state, 0, self.hidden),
        }
    }

    /// The same step as [`Cell::step_tape`] built from elementary ops (linear, slice, add,
    /// mul, sigmoid, tanh, one-minus, concat): the reference the fused op is tested against.
    pub fn step_tape_composed(
        &self,
        tape: &mut Tape,
        x: NodeId,
        state: NodeId,
    ) -> Result<NodeId, RnnError> {
        let [w_ih, w_hh, b_ih, b_hh] = self.param_ids().map(|p| tape.param(p));
        let hd = self.hidden;
        match self.kind {
            CellKind::Gru => {
                let gi = tape.linear(x, w_ih, b_ih)?;
                let gh = tape.linear(state, w_hh, b_hh)?;
                let (gir, ghr) = (tape.slice(gi, 0, hd)?, tape.slice(gh, 0, hd)?);
                let (giz, ghz) = (tape.slice(gi, hd, hd)?, tape.slice(gh, hd, hd)?);
                let (gin, ghn) = (tape.slice(gi, 2 * hd, hd)?, tape.slice(gh, 2 * hd, hd)?);
                let ar = tape.add(gir, ghr)?;
                let r = tape.sigmoid(ar)?;
                let az = tape.add(giz, ghz)?;
                let z = tape.sigmoid(az)?;
                let rg = tape.mul(r, ghn)?;
                let an = tape.add(gin, rg)?;
                let n = tape.tanh(an)?;
                let omz = tape.one_minus(z)?;
                let a = tape.mul(omz, n)?;
                let b = tape.mul(z, state)?;
                tape.add(a, b)
            }
            CellKind::Lstm => {
                let h = tape.slice(state, 0, hd)?;
                let c = tape.slice(state, hd, hd)?;
                let gi = tape.linear(x, w_ih, b_ih)?;
                let gh = tape.linear(h, w_hh, b_hh)?;
                let a = tape.add(gi, gh)?;
                let ai = tape.slice(a, 0, hd)?;
                let i = tape.sigmoid(ai)?;
                let af = tape.slice(a, hd, hd)?;
                let f = tape.sigmoid(af)?;
                let ag = tape.slice(a, 2 * hd, hd)?;
                let g = tape.tanh(ag)?;
                let ao = tape.slice(a, 3 * hd, hd)?;
                let o = tape.sigmoid(ao)?;
                let fc = tape.mul(f, c)?;
                let ig = tape.mul(i, g)?;
                let c_new = tape.add(fc, ig)?;
                let tc = tape.tanh(c_new)?;
                let h_new = tape.mul(o, tc)?;
                tape.concat(&[h_new, c_new])
            }
        }
    }

    /// Scratch length of [`Cell::step`] and [`Cell::step_jacobians`].
    pub fn scratch_len(&self) -> usize {
        2 * self.kind.gates() * self.hidden
    }

    /// Gate pre-activations: `scratch[..G·H] = W_ih x + b_ih`, `scratch[G·H..] = W_hh h + b_hh`.
    fn preact(&self, params: &ParamStore, x: &[f64], h: &[f64], scratch: &mut [f64]) {
        let g = self.kind.gates() * self.hidden;
        let (gi, gh) = scratch[..2 * g].split_at_mut(g);
        gi.copy_from_slice(params.get(self.b_ih));
        gh.copy_from_slice(params.get(self.b_hh));
        crate::kernels::gemm_nt_hand(gi, params.get(self.w_ih), x, g, 1, self.input);
        crate::kernels::gemm_nt_hand(gh, params.get(self.w_hh), h, g, 1, self.hidden);
    }

    /// One step in f64 on one sample: `x` (length I), `state` (length S) -> `state_next`.
    ///
    /// Panics if the slice lengths do not match (programming error).
    pub fn step(
        &self,
        params: &ParamStore,
        x: &[f64],
        state: &[f64],
        state_next: &mut [f64],
        scratch: &mut [f64],
    ) {
        assert_eq!(x.len(), self.input, "Cell::step: x length");
        assert_eq!(state.len(), self.state_size(), "Cell::step: state length");
        assert_eq!(state_next.len(), self.state_size(), "Cell::step: state_next length");
        let hd = self.hidden;
        self.preact(params, x, &state[..hd], scratch);
        let g = self.kind.gates() * hd;
        let (gi, gh) = scratch[..2 * g].split_at(g);
        match self.kind {
            CellKind::Gru => {
                for j in 0..hd {
                    let r = sigmoid(gi[j] + gh[j]);
                    let z = sigmoid(gi[hd + j] + gh[hd + j]);
                    let n = tanh(gi[2 * hd + j] + r * gh[2 * hd + j]);
                    state_next[j] = (1.0 - z) * n + z * state[j];
                }
            }
            CellKind::Lstm => {
                for j in 0..hd {
                    let a = |q: usize| gi[q * hd + j] + gh[q * hd + j];
                    let (i, f, gg, o) = (sigmoid(a(0)), sigmoid(a(1)), tanh(a(2)), sigmoid(a(3)));
                    let c = f * state[hd + j] + i * gg;
                    state_next[j] = o * tanh(c);
                    state_next[hd + j] = c;
                }
            }
        }
    }

    /// One step with its Jacobians: writes `state_next`, `jx = d state_next / d x`
    /// (row-major `S × I`) and `js = d state_next / d state` (row-major `S × S`).
    ///
    /// GRU, row j (`σ' = s(1-s)`):
    /// ```text
    /// d h'_j/d h = z_j e_j + (h_j - n_j) z_j' W_hz,j + (1 - z_j)(1 - n_j²)(ghn_j r_j' W_hr,j + r_j W_hn,j)
    /// d h'_j/d x = (h_j - n_j) z_j' W_iz,j + (1 - z_j)(1 - n_j²)(W_in,j + ghn_j r_j' W_ir,j)
    /// ```
    /// LSTM, with `κ_j = o_j (1 - tanh²c'_j)`:
    /// ```text
    /// d c'_j/d(h|x) = g_j i_j' W_*i,j + c_j f_j' W_*f,j + i_j (1 - g_j²) W_*g,j,   d c'_j/d c = f_j e_j
    /// d h'_j/d(h|x) = tanh(c'_j) o_j' W_*o,j + κ_j d c'_j/d(h|x),               d h'_j/d c = κ_j f_j e_j
    /// ```
    #[allow(clippy::too_many_arguments)] // slices in, slices out: the allocation-free hot path
    pub fn step_jacobians(
        &self,
        params: &ParamStore,
        x: &[f64],
        state: &[f64],
        state_next: &mut [f64],
        jx: &mut [f64],
        js: &mut [f64],
        scratch: &mut [f64],
    ) {
        let (hd, ni, ns) = (self.hidden, self.input, self.state_size());
        assert_eq!(jx.len(), ns * ni, "Cell::step_jacobians: jx length");
        assert_eq!(js.len(), ns * ns, "Cell::step_jacobians: js length");
        self.step(params, x, state, state_next, scratch);
        let g = self.kind.gates() * hd;
        let (gi, gh) = scratch[..2 * g].split_at(g);
        let (wi, wh) = (params.get(self.w_ih), params.get(self.w_hh));
        let wi_row = |q: usize, j: usize| &wi[(q * hd + j) * ni..(q * hd + j + 1) * ni];
        let wh_row = |q: usize, j: usize| &wh[(q * hd + j) * hd..(q * hd + j + 1) * hd];
        jx.fill(0.0);
        js.fill(0.0);
        let axpy = |y: &mut [f64], a: f64, x: &[f64]| {
            for (yi, xi) in y.iter_mut().zip(x) {
                *yi += a * xi;
            }
        };
        match self.kind {
            CellKind::Gru => {
                for j in 0..hd {
                    let r = sigmoid(gi[j] + gh[j]);
                    let z = sigmoid(gi[hd + j] + gh[hd + j]);
                    let ghn = gh[2 * hd + j];
                    let n = tanh(gi[2 * hd + j] + r * ghn);
                    let cz = (state[j] - n) * z * (1.0 - z);
                    let cn = (1.0 - z) * (1.0 - n * n);
                    let cr = cn * ghn * r * (1.0 - r);
                    let jsr = &mut js[j * hd..(j + 1) * hd];
                    jsr[j] += z;
                    axpy(jsr, cz, wh_row(1, j));
                    axpy(jsr, cr, wh_row(0, j));
                    axpy(jsr, cn * r, wh_row(2, j));
                    let jxr = &mut jx[j * ni..(j + 1) * ni];
                    axpy(jxr, cz, wi_row(1, j));
                    axpy(jxr, cr, wi_row(0, j));
                    axpy(jxr, cn, wi_row(2, j));
                }
            }
            CellKind::Lstm => {
                for j in 0..hd {
                    let a = |q: usize| gi[q * hd + j] + gh[q * hd + j];
                    let (i, f, gg, o) = (sigmoid(a(0)), sigmoid(a(1)), tanh(a(2)), sigmoid(a(3)));
                    let c_prev = state[hd + j];
                    let tc = tanh(state_next[hd + j]);
                    let kappa = o * (1.0 - tc * tc);
                    let (ci, cf, cg) =
                        (gg * i * (1.0 - i), c_prev * f * (1.0 - f), i * (1.0 - gg * gg));
                    let co = tc * o * (1.0 - o);
                    // Row of c' (index hd + j), then row of h' (index j).
                    for (row, (k_gate, k_o)) in [(hd + j, (1.0, 0.0)), (j, (kappa, co))] {
                        let jsr = &mut js[row * ns..row * ns + hd];
                        axpy(jsr, k_gate * ci, wh_row(0, j));
                        axpy(jsr, k_gate * cf, wh_row(1, j));
                        axpy(jsr, k_gate * cg, wh_row(2, j));
                        axpy(jsr, k_o, wh_row(3, j));
                        js[row * ns + hd + j] += k_gate * f;
                        let jxr = &mut jx[row * ni..(row + 1) * ni];
                        axpy(jxr, k_gate * ci, wi_row(0, j));
                        axpy(jxr, k_gate * cf, wi_row(1, j));
                        axpy(jxr, k_gate * cg, wi_row(2, j));
                        axpy(jxr, k_o, wi_row(3, j));
                    }
                }
            }
        }
    }
}

/// A linear read-out `y = W x + b` with PyTorch names `{prefix}weight` `[out, in]` and
/// `{prefix}bias` `[out]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Linear {
    input: usize,
    output: usize,
    weight: ParamId,
    bias: ParamId,
}

impl Linear {
    /// Registers `{prefix}weight` and `{prefix}bias` (zero-valued) in `params`.
    pub fn new(
        params: &mut ParamStore,
        prefix: &str,
        input: usize,
        output: usize,
    ) -> Result<Linear, RnnError> {
        Ok(Linear {
            input,
            output,
            weight: params.add_matrix(&format!("{prefix}weight"), output, input)?,
            bias: params.add_vector(&format!("{prefix}bias"), output)?,
        })
    }

    /// PyTorch's default `nn.Linear` initialisation: weight and bias from U(-1/√in, 1/√in).
    pub fn init_pytorch(&self, params: &mut ParamStore, rng: &mut impl Rng) {
        let bound = 1.0 / (self.input as f64).sqrt();
        params.init_uniform(self.weight, bound, rng);
        params.init_uniform(self.bias, bound, rng);
    }

    /// Input size.
    pub fn input_size(&self) -> usize {
        self.input
    }

    /// Output size.
    pub fn output_size(&self) -> usize {
        self.output
    }

    /// The parameter ids `[weight, bias]`.
    pub fn param_ids(&self) -> [ParamId; 2] {
        [self.weight, self.bias]
    }

    /// On the tape: `x: [B, in]` -> `[B, out]`.
    pub fn forward_tape(&self, tape: &mut Tape, x: NodeId) -> Result<NodeId, RnnError> {
        let (w, b) = (tape.param(self.weight), tape.param(self.bias));
        tape.linear(x, w, b)
    }

    /// In f64 on one sample: `y = W x + b` (its Jacobian is `W`, see [`Linear::weight`]).
    pub fn forward(&self, params: &ParamStore, x: &[f64], y: &mut [f64]) {
        assert_eq!(x.len(), self.input, "Linear::forward: x length");
        y.copy_from_slice(params.get(self.bias));
        crate::kernels::gemm_nt_hand(y, params.get(self.weight), x, self.output, 1, self.input);
    }

    /// The weight, row-major `[out, in]`.
    pub fn weight<'a>(&self, params: &'a ParamStore) -> &'a [f64] {
        params.get(self.weight)
    }
}
