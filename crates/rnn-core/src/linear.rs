//! Linear baselines: ARX and output-error (OE) models ([`LagModel`]) and the linear
//! state-space model ([`LinearSs`]), on normalised signals, as the paper's SS, ARX and OE
//! comparison (`sec:results`).
//!
//! # ARX
//!
//! MIMO, orders `(na, nb, nk)`, `na ≥ 1`, `nb ≥ 1`, `nk ≥ 0`:
//!
//! ```text
//! y(k) = Σ_{i=1..na} A_i y(k−i) + Σ_{j=nk..nk+nb−1} B_j u(k−j) + c
//! ```
//!
//! estimated by linear least squares ([`fit_arx`]): the regressor
//! `φ(k) = [y(k−1) … y(k−na), u(k−nk) … u(k−nk−nb+1), 1]` of every sample k of the block with
//! all its lags inside the block, one right-hand side per output, solved by faer's
//! Householder QR of `[Φ; √λ I] θ = [Y; 0]` with the tiny ridge
//! `λ = 1e-10 · ‖Φ‖²_F / p` (p regressors): it only fixes the solution where `Φ` is rank
//! deficient (a constant input), and biases a well-posed fit by a relative 1e-10.
//! [`identify_arx`] fits every order of an [`ArxGrid`] on the training block and keeps the
//! best free-run (simulation) FIT on the validation block.
//!
//! # OE
//!
//! One MISO rational transfer function per output j, orders `(nb, nf, nk)`:
//!
//! ```text
//! y_j(k) = Σ_i B_ji(q)/F_j(q) u_i(k) + c_j,
//! F_j(q) = 1 + f_j1 q⁻¹ + … + f_jnf q⁻ⁿᶠ,   B_ji(q) = Σ_{m=nk..nk+nb−1} b_jim q⁻ᵐ
//! w_j(k) = −Σ_{l=1..nf} f_jl w_j(k−l) + Σ_i Σ_m b_jim u_i(k−m),   y_j(k) = w_j(k) + c_j
//! ```
//!
//! trained by minimising the simulation error (the [`crate::Trainer`]) from an initial
//! estimate by least squares of the same structure with equation error ([`LagModel::oe_init`]).
//!
//! # State of ARX and OE
//!
//! The companion form of the lags, `v = y` (ARX) or `v = w` (OE), `m = nk + nb − 1`:
//!
//! ```text
//! x(k) = [v(k−1); …; v(k−na); u(k−1); …; u(k−m)]     n_x = na·n_y + m·n_u
//! ```
//!
//! so `x(k+1)` shifts in `v(k)` and `u(k)` and the step Jacobians are the coefficient
//! matrices themselves (exact and constant).
//!
//! # SS
//!
//! ```text
//! x(k+1) = A x(k) + B u(k) + b_x,    y(k) = C x(k) + D u(k) + b_y     (order n)
//! ```
//!
//! trained by minimising the simulation error. Initialisation ([`LinearSs::init`]): A
//! diagonal with poles `exp(−1/τ_i)`, `τ_i` geometric from 1 to 50 samples (stable, a spread of
//! time constants), B from U(−1/√n_u, 1/√n_u) (seeded), `b_x = 0`, and C, D, b_y by least
//! squares of the outputs on the state simulated on the training block (after the washout).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::RnnError;
use crate::metrics::fit;
use crate::model::{ModelDims, SequenceModel, StepJacobians};
use crate::params::{ParamId, ParamStore};
use crate::tape::{NodeId, Tape};
use crate::train::{EpochRecord, SeqData, TrainConfig, TrainReport, TrainableModel, WindowInputs};

/// Orders of an ARX model (`model.json` field `arx`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArxOrders {
    /// Output lags na ≥ 1.
    pub na: usize,
    /// Input taps nb ≥ 1 per input.
    pub nb: usize,
    /// Input delay nk ≥ 0 (0: the output depends on the input of the same step).
    pub nk: usize,
}

/// Orders of an OE model (`model.json` field `oe`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OeOrders {
    /// Numerator taps nb ≥ 1 per input.
    pub nb: usize,
    /// Denominator order nf ≥ 1 (one denominator per output).
    pub nf: usize,
    /// Input delay nk ≥ 0.
    pub nk: usize,
}

/// Order of a linear state-space model (`model.json` field `ss`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SsOrder {
    /// State dimension n ≥ 1.
    pub order: usize,
}

/// A grid of ARX orders: every combination of the three lists is fitted.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ArxGrid {
    /// Candidate na.
    pub na: Vec<usize>,
    /// Candidate nb.
    pub nb: Vec<usize>,
    /// Candidate nk.
    pub nk: Vec<usize>,
}

impl ArxGrid {
    /// Every combination, na outermost, then nb, then nk (each list in its given order).
    pub fn orders(&self) -> Vec<ArxOrders> {
        let mut out = Vec::new();
        for &na in &self.na {
            for &nb in &self.nb {
                for &nk in &self.nk {
                    out.push(ArxOrders { na, nb, nk });
                }
            }
        }
        out
    }
}

/// One fitted candidate of [`identify_arx`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ArxTrial {
    /// Output lags.
    pub na: usize,
    /// Input taps.
    pub nb: usize,
    /// Input delay.
    pub nk: usize,
    /// Free-run FIT on the validation block after the washout, %; `null` (NaN) when the
    /// simulation diverged.
    #[serde(deserialize_with = "nan_as_null")]
    pub val_fit: f64,
}

fn nan_as_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Which lag structure a [`LagModel`] has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LagKind {
    /// Full MIMO output-lag matrices A_i, bias inside the recursion.
    Arx,
    /// One denominator per output (diagonal lag matrices −diag(f_i)), bias on the output.
    Oe,
}

fn positive(field: &'static str, v: usize) -> Result<(), RnnError> {
    if v == 0 {
        return Err(RnnError::InvalidConfig { field, reason: "must be positive".into() });
    }
    Ok(())
}

/// An ARX or OE model in companion form (module doc), with parameters
/// `arx.a` `[n_y, na·n_y]` = `[A_1 | … | A_na]`, `arx.b` `[n_y, nb·n_u]` = `[B_nk | … ]`,
/// `arx.bias` `[n_y]` (ARX), or `oe.f` `[nf, n_y]` (row l − 1: f_·l of every output),
/// `oe.b` `[n_y, nb·n_u]`, `oe.bias` `[n_y]` (OE).
#[derive(Debug, Clone, PartialEq)]
pub struct LagModel {
    kind: LagKind,
    n_u: usize,
    n_y: usize,
    na: usize,
    nb: usize,
    nk: usize,
    params: ParamStore,
    lag: ParamId,
    taps: ParamId,
    bias: ParamId,
}

impl LagModel {
    /// An ARX model of `orders` with zero parameters.
    pub fn arx_zeros(n_u: usize, n_y: usize, orders: ArxOrders) -> Result<LagModel, RnnError> {
        LagModel::zeros(LagKind::Arx, n_u, n_y, orders.na, orders.nb, orders.nk)
    }

    /// An OE model of `orders` with zero parameters.
    pub fn oe_zeros(n_u: usize, n_y: usize, orders: OeOrders) -> Result<LagModel, RnnError> {
        LagModel::zeros(LagKind::Oe, n_u, n_y, orders.nf, orders.nb, orders.nk)
    }

    fn zeros(
        kind: LagKind,
        n_u: usize,
        n_y: usize,
        na: usize,
        nb: usize,
        nk: usize,
    ) -> Result<LagModel, RnnError> {
        positive("n_u", n_u)?;
        positive("n_y", n_y)?;
        positive(if kind == LagKind::Arx { "na" } else { "nf" }, na)?;
        positive("nb", nb)?;
        let mut params = ParamStore::new();
        let (lag, taps, bias) = match kind {
            LagKind::Arx => (
                params.add_matrix("arx.a", n_y, na * n_y)?,
                params.add_matrix("arx.b", n_y, nb * n_u)?,
                params.add_vector("arx.bias", n_y)?,
            ),
            LagKind::Oe => (
                params.add_matrix("oe.f", na, n_y)?,
                params.add_matrix("oe.b", n_y, nb * n_u)?,
                params.add_vector("oe.bias", n_y)?,
            ),
        };
        Ok(LagModel { kind, n_u, n_y, na, nb, nk, params, lag, taps, bias })
    }

    /// ARX or OE.
    pub fn kind(&self) -> LagKind {
        self.kind
    }

    /// The ARX orders (for OE: `na` = nf).
    pub fn arx_orders(&self) -> ArxOrders {
        ArxOrders { na: self.na, nb: self.nb, nk: self.nk }
    }

    /// The OE orders (for ARX: `nf` = na).
    pub fn oe_orders(&self) -> OeOrders {
        OeOrders { nb: self.nb, nf: self.na, nk: self.nk }
    }

    /// The parameters.
    pub fn params(&self) -> &ParamStore {
        &self.params
    }

    /// Loads the parameters from safetensors bytes (names and shapes of the struct doc).
    pub fn load_safetensors_bytes(&mut self, bytes: &[u8]) -> Result<(), RnnError> {
        self.params.load_safetensors_bytes(bytes)
    }

    /// The largest input lag m = nk + nb − 1 kept in the state.
    fn m(&self) -> usize {
        self.nk + self.nb - 1
    }

    /// Values of the lagged-output part of the state.
    fn nv(&self) -> usize {
        self.na * self.n_y
    }

    /// The OE initial estimate: per output j the equation-error least squares of
    /// `y_j(k) = −Σ_l f_jl y_j(k−l) + Σ_i Σ_m b_jim u_i(k−m) + d_j` on `data` (normalised), then
    /// `c_j = d_j / F_j(1)` (0 when |F_j(1)| < 1e-3). If the free run of that estimate on
    /// `data` is not finite or leaves ±1e6 (normalised units: diverged), the denominators are
    /// reset to 1 (f = 0), which is stable.
    pub fn oe_init(data: &SeqData<'_>, orders: OeOrders) -> Result<LagModel, RnnError> {
        let (n_u, n_y) = (data.n_u(), data.n_y());
        let mut model = LagModel::oe_zeros(n_u, n_y, orders)?;
        let (nf, nb, nk) = (orders.nf, orders.nb, orders.nk);
        let start = nf.max(nk + nb - 1);
        let rows = data.len().saturating_sub(start);
        let p = nf + nb * n_u + 1;
        if rows <= p {
            return Err(RnnError::TooShort {
                what: "OE training data",
                len: data.len(),
                needed: start + p + 1,
            });
        }
        let (u, y) = (data.u(), data.y());
        let mut f = vec![0.0; nf * n_y];
        let mut b = vec![0.0; n_y * nb * n_u];
        let mut c = vec![0.0; n_y];
        for j in 0..n_y {
            let mut phi = faer::Mat::<f64>::zeros(rows, p);
            let mut rhs = faer::Mat::<f64>::zeros(rows, 1);
            for (r, k) in (start..data.len()).enumerate() {
                for l in 0..nf {
                    phi[(r, l)] = -y[(k - 1 - l) * n_y + j];
                }
                for t in 0..nb {
                    let lag = nk + t;
                    for i in 0..n_u {
                        phi[(r, nf + t * n_u + i)] = u[(k - lag) * n_u + i];
                    }
                }
                phi[(r, p - 1)] = 1.0;
                rhs[(r, 0)] = y[k * n_y + j];
            }
            let theta = lstsq_ridge(&phi, &rhs);
            for l in 0..nf {
                f[l * n_y + j] = theta[(l, 0)];
            }
            for q in 0..nb * n_u {
                b[j * nb * n_u + q] = theta[(nf + q, 0)];
            }
            let f1: f64 = 1.0 + (0..nf).map(|l| theta[(l, 0)]).sum::<f64>();
            c[j] = if f1.abs() >= 1e-3 { theta[(p - 1, 0)] / f1 } else { 0.0 };
        }
        model.params.get_mut(model.lag).copy_from_slice(&f);
        model.params.get_mut(model.taps).copy_from_slice(&b);
        model.params.get_mut(model.bias).copy_from_slice(&c);
        let mut pred = vec![0.0; y.len()];
        let n_x = SequenceModel::dims(&model).n_x;
        model.simulate(&vec![0.0; n_x], u, &mut pred, &mut vec![0.0; n_x]);
        if pred.iter().any(|v| !v.is_finite() || v.abs() > 1e6) {
            model.params.get_mut(model.lag).fill(0.0);
        }
        Ok(model)
    }

    /// `v(k)` from the state and the input (module doc), into `v` (length n_y).
    fn eval_v(&self, x: &[f64], u: &[f64], v: &mut [f64]) {
        let (n_y, n_u, nv) = (self.n_y, self.n_u, self.nv());
        let lag = self.params.get(self.lag);
        let taps = self.params.get(self.taps);
        match self.kind {
            LagKind::Arx => {
                v.copy_from_slice(self.params.get(self.bias));
                for (r, vr) in v.iter_mut().enumerate() {
                    let row = &lag[r * nv..(r + 1) * nv];
                    *vr += row.iter().zip(&x[..nv]).map(|(a, b)| a * b).sum::<f64>();
                }
            }
            LagKind::Oe => {
                v.fill(0.0);
                for l in 0..self.na {
                    for (r, vr) in v.iter_mut().enumerate() {
                        *vr -= lag[l * n_y + r] * x[l * n_y + r];
                    }
                }
            }
        }
        let w = self.nb * n_u;
        for t in 0..self.nb {
            let lag_k = self.nk + t;
            let ul = if lag_k == 0 { u } else { &x[nv + (lag_k - 1) * n_u..nv + lag_k * n_u] };
            for (r, vr) in v.iter_mut().enumerate() {
                let row = &taps[r * w + t * n_u..r * w + (t + 1) * n_u];
                *vr += row.iter().zip(ul).map(|(a, b)| a * b).sum::<f64>();
            }
        }
    }

    fn shift(&self, x: &[f64], u: &[f64], v: &[f64], x_next: &mut [f64]) {
        let (n_y, n_u, nv, m) = (self.n_y, self.n_u, self.nv(), self.m());
        x_next[..n_y].copy_from_slice(v);
        x_next[n_y..nv].copy_from_slice(&x[..nv - n_y]);
        if m > 0 {
            x_next[nv..nv + n_u].copy_from_slice(u);
            x_next[nv + n_u..].copy_from_slice(&x[nv..nv + (m - 1) * n_u]);
        }
    }
}

impl SequenceModel for LagModel {
    fn dims(&self) -> ModelDims {
        ModelDims { n_x: self.nv() + self.m() * self.n_u, n_u: self.n_u, n_y: self.n_y }
    }

    fn scratch_len(&self) -> usize {
        self.n_y
    }

    fn step(&self, x: &[f64], u: &[f64], x_next: &mut [f64], y: &mut [f64], scratch: &mut [f64]) {
        let v = &mut scratch[..self.n_y];
        self.eval_v(x, u, v);
        self.shift(x, u, v, x_next);
        y.copy_from_slice(v);
        if self.kind == LagKind::Oe {
            for (yi, c) in y.iter_mut().zip(self.params.get(self.bias)) {
                *yi += c;
            }
        }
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
        self.step(x, u, x_next, y, scratch);
        let (n_y, n_u, nv, m) = (self.n_y, self.n_u, self.nv(), self.m());
        let n_x = nv + m * n_u;
        let lag = self.params.get(self.lag);
        let taps = self.params.get(self.taps);
        let w = self.nb * n_u;
        // C, D: dv/dx and dv/du (y = v, plus a constant for OE).
        jac.c.fill(0.0);
        jac.d.fill(0.0);
        for r in 0..n_y {
            match self.kind {
                LagKind::Arx => {
                    for q in 0..nv {
                        jac.c[(r, q)] = lag[r * nv + q];
                    }
                }
                LagKind::Oe => {
                    for l in 0..self.na {
                        jac.c[(r, l * n_y + r)] = -lag[l * n_y + r];
                    }
                }
            }
            for t in 0..self.nb {
                let lag_k = self.nk + t;
                for i in 0..n_u {
                    let coef = taps[r * w + t * n_u + i];
                    if lag_k == 0 {
                        jac.d[(r, i)] = coef;
                    } else {
                        jac.c[(r, nv + (lag_k - 1) * n_u + i)] = coef;
                    }
                }
            }
        }
        // A, B: the first block row is v(k), then the shifts.
        jac.a.fill(0.0);
        jac.b.fill(0.0);
        for r in 0..n_y {
            for q in 0..n_x {
                jac.a[(r, q)] = jac.c[(r, q)];
            }
            for i in 0..n_u {
                jac.b[(r, i)] = jac.d[(r, i)];
            }
        }
        for q in n_y..nv {
            jac.a[(q, q - n_y)] = 1.0;
        }
        if m > 0 {
            for i in 0..n_u {
                jac.b[(nv + i, i)] = 1.0;
            }
            for q in nv + n_u..n_x {
                jac.a[(q, q - n_u)] = 1.0;
            }
        }
    }
}

impl TrainableModel for LagModel {
    fn n_inputs(&self) -> usize {
        self.n_u
    }

    fn n_outputs(&self) -> usize {
        self.n_y
    }

    fn params(&self) -> &ParamStore {
        &self.params
    }

    fn params_mut(&mut self) -> &mut ParamStore {
        &mut self.params
    }

    /// The free run on the tape: per step `v_k` from the lagged `v` and `u` nodes (zero before
    /// the window), `y_k = v_k` (ARX) or `v_k + c` (OE).
    fn forward_window(
        &self,
        tape: &mut Tape,
        window: &WindowInputs<'_>,
        outputs: &mut Vec<NodeId>,
    ) -> Result<(), RnnError> {
        window.check(self.n_u)?;
        let bsz = window.batch();
        let (lag, taps, bias) =
            (tape.param(self.lag), tape.param(self.taps), tape.param(self.bias));
        let zero_u = tape.zeros(bsz, self.n_u);
        let zero_v = tape.zeros(bsz, self.n_y);
        // OE: the rows f_·l of `oe.f` as [1, n_y] nodes (one-hot row times the matrix).
        let mut f_rows = Vec::new();
        if self.kind == LagKind::Oe {
            for l in 0..self.na {
                let mut e = vec![0.0; self.na];
                e[l] = 1.0;
                let e = tape.constant(1, self.na, &e)?;
                f_rows.push(tape.matmul(e, lag)?);
            }
        }
        let mut us: Vec<NodeId> = Vec::with_capacity(window.steps());
        let mut vs: Vec<NodeId> = Vec::with_capacity(window.steps());
        let mut parts = Vec::with_capacity(self.na.max(self.nb));
        outputs.clear();
        for k in 0..window.steps() {
            us.push(tape.constant(bsz, self.n_u, window.step(k))?);
            parts.clear();
            for t in 0..self.nb {
                let lag_k = self.nk + t;
                parts.push(if lag_k <= k { us[k - lag_k] } else { zero_u });
            }
            let ureg = tape.concat(&parts)?;
            let bu = tape.matmul_t(ureg, taps)?;
            let v = match self.kind {
                LagKind::Arx => {
                    parts.clear();
                    for i in 1..=self.na {
                        parts.push(if i <= k { vs[k - i] } else { zero_v });
                    }
                    let vreg = tape.concat(&parts)?;
                    let av = tape.linear(vreg, lag, bias)?;
                    tape.add(av, bu)?
                }
                LagKind::Oe => {
                    let mut acc = bu;
                    for (l, &fr) in f_rows.iter().enumerate() {
                        if l < k {
                            let fv = tape.mul(vs[k - 1 - l], fr)?;
                            acc = tape.sub(acc, fv)?;
                        }
                    }
                    acc
                }
            };
            vs.push(v);
            outputs.push(match self.kind {
                LagKind::Arx => v,
                LagKind::Oe => tape.add(v, bias)?,
            });
        }
        Ok(())
    }
}

/// Least squares `min ‖Φ θ − Y‖² + λ ‖θ‖²` with `λ = 1e-10 ‖Φ‖²_F / p` by faer's QR of the
/// stacked `[Φ; √λ I]` (module doc). `phi: [rows, p]`, `rhs: [rows, q]` → `[p, q]`.
fn lstsq_ridge(phi: &faer::Mat<f64>, rhs: &faer::Mat<f64>) -> faer::Mat<f64> {
    use faer::linalg::solvers::SolveLstsq;
    let (rows, p, q) = (phi.nrows(), phi.ncols(), rhs.ncols());
    let fro2: f64 = (0..p).map(|j| (0..rows).map(|i| phi[(i, j)] * phi[(i, j)]).sum::<f64>()).sum();
    let lambda = 1e-10 * fro2 / p as f64;
    let mut a = faer::Mat::<f64>::zeros(rows + p, p);
    let mut b = faer::Mat::<f64>::zeros(rows + p, q);
    a.as_mut().submatrix_mut(0, 0, rows, p).copy_from(phi.as_ref());
    b.as_mut().submatrix_mut(0, 0, rows, q).copy_from(rhs.as_ref());
    let s = lambda.sqrt();
    for j in 0..p {
        a[(rows + j, j)] = s;
    }
    a.qr().solve_lstsq(&b)
}

/// Fits an ARX model of `orders` on `data` (normalised) by least squares (module doc).
pub fn fit_arx(data: &SeqData<'_>, orders: ArxOrders) -> Result<LagModel, RnnError> {
    let (t, n_u, n_y) = (data.len(), data.n_u(), data.n_y());
    let mut model = LagModel::arx_zeros(n_u, n_y, orders)?;
    let ArxOrders { na, nb, nk } = orders;
    let start = na.max(nk + nb - 1);
    let p = na * n_y + nb * n_u + 1;
    let rows = t.saturating_sub(start);
    if rows <= p {
        return Err(RnnError::TooShort {
            what: "ARX training data",
            len: t,
            needed: start + p + 1,
        });
    }
    let (u, y) = (data.u(), data.y());
    let mut phi = faer::Mat::<f64>::zeros(rows, p);
    let mut rhs = faer::Mat::<f64>::zeros(rows, n_y);
    for (r, k) in (start..t).enumerate() {
        for i in 0..na {
            for c in 0..n_y {
                phi[(r, i * n_y + c)] = y[(k - 1 - i) * n_y + c];
            }
        }
        for j in 0..nb {
            for c in 0..n_u {
                phi[(r, na * n_y + j * n_u + c)] = u[(k - nk - j) * n_u + c];
            }
        }
        phi[(r, p - 1)] = 1.0;
        for c in 0..n_y {
            rhs[(r, c)] = y[k * n_y + c];
        }
    }
    let theta = lstsq_ridge(&phi, &rhs);
    let (nv, w) = (na * n_y, nb * n_u);
    let a = model.params.get_mut(model.lag);
    for r in 0..n_y {
        for q in 0..nv {
            a[r * nv + q] = theta[(q, r)];
        }
    }
    let b = model.params.get_mut(model.taps);
    for r in 0..n_y {
        for q in 0..w {
            b[r * w + q] = theta[(nv + q, r)];
        }
    }
    let c = model.params.get_mut(model.bias);
    for (r, cr) in c.iter_mut().enumerate() {
        *cr = theta[(p - 1, r)];
    }
    Ok(model)
}

/// Free-run FIT (`eq:fit`, %) of `model` from a zero state on `data` after `washout`; NaN
/// when the simulation leaves the finite range.
pub fn free_run_fit<M: SequenceModel>(
    model: &M,
    data: &SeqData<'_>,
    washout: usize,
) -> Result<f64, RnnError> {
    let d = model.dims();
    if data.len() <= washout + 1 {
        return Err(RnnError::TooShort {
            what: "validation data",
            len: data.len(),
            needed: washout + 2,
        });
    }
    let mut pred = vec![0.0; data.y().len()];
    model.simulate(&vec![0.0; d.n_x], data.u(), &mut pred, &mut vec![0.0; d.n_x]);
    if pred.iter().any(|v| !v.is_finite()) {
        return Ok(f64::NAN);
    }
    let fit = fit(&data.y()[washout * d.n_y..], &pred[washout * d.n_y..], d.n_y)?;
    Ok(if fit.is_finite() { fit } else { f64::NAN })
}

/// Fits every order of `grid` on `train` ([`fit_arx`]) and returns the one with the best
/// free-run FIT on `val` after `washout`, with every candidate's FIT (in grid order).
/// Errors when the grid is empty or no candidate gives a finite FIT.
pub fn identify_arx(
    train: &SeqData<'_>,
    val: &SeqData<'_>,
    grid: &ArxGrid,
    washout: usize,
) -> Result<(LagModel, Vec<ArxTrial>), RnnError> {
    let orders = grid.orders();
    if orders.is_empty() {
        return Err(RnnError::InvalidConfig {
            field: "arx",
            reason: "the order grid is empty".into(),
        });
    }
    let mut best: Option<(f64, LagModel)> = None;
    let mut trials = Vec::with_capacity(orders.len());
    for o in orders {
        let model = fit_arx(train, o)?;
        let val_fit = free_run_fit(&model, val, washout)?;
        trials.push(ArxTrial { na: o.na, nb: o.nb, nk: o.nk, val_fit });
        if val_fit.is_finite() && best.as_ref().is_none_or(|(f, _)| val_fit > *f) {
            best = Some((val_fit, model));
        }
    }
    match best {
        Some((_, m)) => Ok((m, trials)),
        None => Err(RnnError::InvalidConfig {
            field: "arx",
            reason: "no order of the grid gives a finite free-run FIT on the validation block"
                .into(),
        }),
    }
}

/// [`crate::train`] from an initial estimate (the linear fits of this module): the initial
/// parameters compete with every epoch's on the free-run validation FIT ([`free_run_fit`]
/// after `cfg.washout`) and are kept, with `best_epoch` 0 and their FIT as `best_val_fit`,
/// when no epoch beats them. (Adam moves every parameter by about the learning rate per step
/// whatever the gradient, so an exact estimate would otherwise be lost.)
pub fn refine<M: TrainableModel + SequenceModel>(
    model: &mut M,
    train: &SeqData<'_>,
    val: &SeqData<'_>,
    cfg: &TrainConfig,
    progress: &mut dyn FnMut(&EpochRecord),
) -> Result<TrainReport, RnnError> {
    let init = model.params().values().to_vec();
    let init_fit = free_run_fit(&*model, val, cfg.washout)?;
    let mut report = crate::train::train(model, train, val, cfg, progress)?;
    let beaten = report.best_val_fit.partial_cmp(&init_fit) == Some(std::cmp::Ordering::Greater);
    if init_fit.is_finite() && !beaten {
        model.params_mut().values_mut().copy_from_slice(&init);
        report.best_epoch = 0;
        report.best_val_fit = init_fit;
    }
    Ok(report)
}

/// The linear state-space model of the module doc, parameters `ss.a` `[n, n]`, `ss.b`
/// `[n, n_u]`, `ss.c` `[n_y, n]`, `ss.d` `[n_y, n_u]`, `ss.bias_x` `[n]`, `ss.bias_y` `[n_y]`.
/// The state before step k is x(k).
#[derive(Debug, Clone, PartialEq)]
pub struct LinearSs {
    n: usize,
    n_u: usize,
    n_y: usize,
    params: ParamStore,
    ids: [ParamId; 6],
}

impl LinearSs {
    /// All parameters zero.
    pub fn zeros(n_u: usize, n_y: usize, order: SsOrder) -> Result<LinearSs, RnnError> {
        positive("n_u", n_u)?;
        positive("n_y", n_y)?;
        positive("order", order.order)?;
        let n = order.order;
        let mut params = ParamStore::new();
        let ids = [
            params.add_matrix("ss.a", n, n)?,
            params.add_matrix("ss.b", n, n_u)?,
            params.add_matrix("ss.c", n_y, n)?,
            params.add_matrix("ss.d", n_y, n_u)?,
            params.add_vector("ss.bias_x", n)?,
            params.add_vector("ss.bias_y", n_y)?,
        ];
        Ok(LinearSs { n, n_u, n_y, params, ids })
    }

    /// The initialisation of the module doc, from `ChaCha8Rng::seed_from_u64(seed)`, with
    /// the read-out fitted on `data` (normalised) after `washout`.
    pub fn init(
        data: &SeqData<'_>,
        order: SsOrder,
        washout: usize,
        seed: u64,
    ) -> Result<LinearSs, RnnError> {
        let (t, n_u, n_y) = (data.len(), data.n_u(), data.n_y());
        let mut model = LinearSs::zeros(n_u, n_y, order)?;
        let n = order.order;
        let p = n + n_u + 1;
        if t <= washout + p {
            return Err(RnnError::TooShort {
                what: "SS training data",
                len: t,
                needed: washout + p + 1,
            });
        }
        let [ia, ib, ic, id, _, iby] = model.ids;
        let a = model.params.get_mut(ia);
        for i in 0..n {
            let tau = if n == 1 { 10.0 } else { 50f64.powf(i as f64 / (n - 1) as f64) };
            a[i * n + i] = (-1.0 / tau).exp();
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        model.params.init_uniform(ib, 1.0 / (n_u as f64).sqrt(), &mut rng);
        // The state on the data with C = D = 0, then the read-out by least squares.
        let rows = t - washout;
        let mut phi = faer::Mat::<f64>::zeros(rows, p);
        let mut rhs = faer::Mat::<f64>::zeros(rows, n_y);
        let (mut x, mut xn, mut y, mut s) =
            (vec![0.0; n], vec![0.0; n], vec![0.0; n_y], vec![0.0; model.scratch_len()]);
        for k in 0..t {
            let uk = &data.u()[k * n_u..(k + 1) * n_u];
            if k >= washout {
                let r = k - washout;
                for (j, v) in x.iter().chain(uk).enumerate() {
                    phi[(r, j)] = *v;
                }
                phi[(r, p - 1)] = 1.0;
                for c in 0..n_y {
                    rhs[(r, c)] = data.y()[k * n_y + c];
                }
            }
            model.step(&x, uk, &mut xn, &mut y, &mut s);
            std::mem::swap(&mut x, &mut xn);
        }
        let theta = lstsq_ridge(&phi, &rhs);
        for r in 0..n_y {
            for j in 0..n {
                model.params.get_mut(ic)[r * n + j] = theta[(j, r)];
            }
            for j in 0..n_u {
                model.params.get_mut(id)[r * n_u + j] = theta[(n + j, r)];
            }
            model.params.get_mut(iby)[r] = theta[(p - 1, r)];
        }
        Ok(model)
    }

    /// The order n.
    pub fn order(&self) -> SsOrder {
        SsOrder { order: self.n }
    }

    /// Loads the parameters from safetensors bytes (names and shapes of the struct doc).
    pub fn load_safetensors_bytes(&mut self, bytes: &[u8]) -> Result<(), RnnError> {
        self.params.load_safetensors_bytes(bytes)
    }

    fn affine(w: &[f64], x: &[f64], out: &mut [f64]) {
        let k = x.len();
        for (i, o) in out.iter_mut().enumerate() {
            *o += w[i * k..(i + 1) * k].iter().zip(x).map(|(a, b)| a * b).sum::<f64>();
        }
    }
}

impl SequenceModel for LinearSs {
    fn dims(&self) -> ModelDims {
        ModelDims { n_x: self.n, n_u: self.n_u, n_y: self.n_y }
    }

    fn scratch_len(&self) -> usize {
        0
    }

    fn step(&self, x: &[f64], u: &[f64], x_next: &mut [f64], y: &mut [f64], _scratch: &mut [f64]) {
        let [a, b, c, d, bx, by] = self.ids.map(|id| self.params.get(id));
        x_next.copy_from_slice(bx);
        Self::affine(a, x, x_next);
        Self::affine(b, u, x_next);
        y.copy_from_slice(by);
        Self::affine(c, x, y);
        Self::affine(d, u, y);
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
        self.step(x, u, x_next, y, scratch);
        let [a, b, c, d, _, _] = self.ids.map(|id| self.params.get(id));
        for (m, w, cols) in [
            (&mut jac.a, a, self.n),
            (&mut jac.b, b, self.n_u),
            (&mut jac.c, c, self.n),
            (&mut jac.d, d, self.n_u),
        ] {
            for i in 0..m.nrows() {
                for j in 0..cols {
                    m[(i, j)] = w[i * cols + j];
                }
            }
        }
    }
}

impl TrainableModel for LinearSs {
    fn n_inputs(&self) -> usize {
        self.n_u
    }

    fn n_outputs(&self) -> usize {
        self.n_y
    }

    fn params(&self) -> &ParamStore {
        &self.params
    }

    fn params_mut(&mut self) -> &mut ParamStore {
        &mut self.params
    }

    /// Per step `y_k = x_k Cᵀ + b_y + u_k Dᵀ`, `x_{k+1} = x_k Aᵀ + b_x + u_k Bᵀ` (rows are
    /// batch items), from `x_0 = 0`.
    fn forward_window(
        &self,
        tape: &mut Tape,
        window: &WindowInputs<'_>,
        outputs: &mut Vec<NodeId>,
    ) -> Result<(), RnnError> {
        window.check(self.n_u)?;
        let bsz = window.batch();
        let [a, b, c, d, bx, by] = self.ids.map(|id| tape.param(id));
        let mut x = tape.zeros(bsz, self.n);
        outputs.clear();
        for k in 0..window.steps() {
            let u = tape.constant(bsz, self.n_u, window.step(k))?;
            let cx = tape.linear(x, c, by)?;
            let du = tape.matmul_t(u, d)?;
            outputs.push(tape.add(cx, du)?);
            let ax = tape.linear(x, a, bx)?;
            let bu = tape.matmul_t(u, b)?;
            x = tape.add(ax, bu)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests;
