//! State observers for the controller ([`Observer`]): the paper's open-loop observer, an
//! extended Kalman filter on measured outputs, and the offset-free observers that also estimate
//! one disturbance per output (last section), all over any [`SequenceModel`] in physical units,
//! with every buffer allocated at construction.
//!
//! Timing (the model's convention, [`rnn_core::SequenceModel`]): the estimate before sample k
//! is `x̂(k|k−1)`; the plant then runs sample k with `u(k)` and its outputs at the end of the
//! sample are `y(k) = g(x(k), u(k))`. [`Observer::update`] turns `x̂(k|k−1)` into `x̂(k+1|k)`:
//!
//! ```text
//! open loop:  x̂ ← f(x̂, u(k))
//! EKF:        C = ∂g/∂x (x̂, u),  S = C P Cᵀ + R,  K = P Cᵀ S⁻¹
//!             x̂ ← x̂ + K (y_meas − g(x̂, u)),      P ← (I − K C) P (I − K C)ᵀ + K R Kᵀ  (Joseph)
//!             A = ∂f/∂x (x̂, u),  x̂ ← f(x̂, u),    P ← A P Aᵀ + Q
//! ```
//!
//! with `R = diag((r σ_y,i)²)` (σ_y the outputs' scales, e.g. their training std, and r the
//! relative measurement noise), `Q = q² I` and `P(0) = p0² I`. Both start from the zero state
//! of a PyTorch-style RNN. A measurement update whose innovation covariance S is not positive
//! definite is skipped and counted ([`Observer::skipped_updates`]).
//!
//! With more outputs than states (`n_y > n`, `n` the filtered states: the PI-RNN of a large
//! network predicts three signals per load from a few states per cluster), the measurement
//! update is computed in information form instead, which gives the same estimate and
//! covariance in exact arithmetic without the `n_y × n_y` matrix S:
//!
//! ```text
//! P = L Lᵀ,  W = R^(−1/2) C L,  M = I + Wᵀ W = G Gᵀ,
//! x̂ ← x̂ + L M⁻¹ Wᵀ R^(−1/2) (y_meas − g(x̂, u)),   P ← L M⁻¹ Lᵀ = (G⁻¹ Lᵀ)ᵀ (G⁻¹ Lᵀ),
//! ```
//!
//! `O(n³ + n_y n²)` per sample instead of `O(n_y³ + n_y² n)`; M has every eigenvalue at least
//! 1, and the new P is a Gram matrix, positive semidefinite by construction. An update where
//! P is not positive definite or a measurement variance is zero is skipped and counted (with
//! `n_y > n`, S is then singular as well).
//!
//! # Offset-free estimation: output disturbances
//!
//! A model that is biased against the plant keeps its bias under both observers above: the
//! EKF moves the model's state to explain the measurements, which cannot cancel an error that
//! the model's structure does not produce. The standard remedy of offset-free MPC (Muske and
//! Badgwell 2002; Pannocchia and Rawlings 2003) augments the model with one integrating
//! disturbance per measured output,
//!
//! ```text
//! x(k+1) = f(x(k), u(k)),   d(k+1) = d(k) + w_d(k),   y(k) = g(x(k), u(k)) + d(k),
//! ```
//!
//! estimates `d` from the measurements, and predicts over the horizon with `d` held at its
//! estimate ([`crate::OutputOffset`]). At a steady state of the closed loop the estimate
//! equals the plant-model mismatch of every output, so the constraints and the cost are met
//! on the plant's values, not the model's. With `n_d = n_y` output disturbances the augmented
//! system is detectable when the model's state is (and `I − A` has no zero eigenvalue, true for
//! a stable RNN). Two estimators of the augmented state are offered:
//!
//! - [`Observer::offset_free`] keeps the model state open loop (the paper's observer) and
//!   estimates each `d_i` by a scalar Kalman filter of the random walk: with `e = y_meas − g(x̂, u)`,
//!
//!   ```text
//!   S = p + r_i,  L = p / S,  d̂_i ← d̂_i + L (e_i − d̂_i),  p ← (1 − L) p + q_i
//!   ```
//!
//!   `r_i = (r σ_y,i)²`, `q_i = (q_d σ_y,i)²`, `p(0) = (p_d σ_y,i)²` ([`DisturbanceConfig`]).
//!   The gain converges to `L∞ = P/(P + r)`, `P = (q + √(q² + 4 q r))/2`: a first-order
//!   filter of the prediction error with time constant about `τs / L∞`. This is exactly the
//!   EKF below with zero state noise (then `P` has no state block and the filter decouples per
//!   output; a unit test checks the two against each other).
//! - [`Observer::offset_free_ekf`] runs the EKF of the first section on `[x; d]`, with
//!   `A_a = diag(A, I)`, `C_a = [C  I]`, `Q_a = diag(q² I, q_i)`, `P_a(0) = diag(p0² I, p(0))`.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};
use rnn_core::{ModelDims, SequenceModel, StepJacobians};
use serde::{Deserialize, Serialize};

use crate::cholesky::Cholesky;
use crate::config::positive;
use crate::error::NmpcError;

#[cfg(test)]
mod tests;

/// Noise levels of the [`Observer::ekf`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EkfConfig {
    /// Measurement noise std as a fraction of each output's scale. Default 0.05.
    pub measurement_std: f64,
    /// Process noise std per state and step, in state units. Default 0.01.
    pub process_std: f64,
    /// Initial state std, in state units. Default 0.1.
    pub initial_std: f64,
}

impl Default for EkfConfig {
    fn default() -> EkfConfig {
        EkfConfig { measurement_std: 0.05, process_std: 0.01, initial_std: 0.1 }
    }
}

impl EkfConfig {
    /// Every level must be finite and positive; the error names the field.
    pub fn validate(&self) -> Result<(), NmpcError> {
        positive("measurement_std", self.measurement_std)?;
        positive("process_std", self.process_std)?;
        positive("initial_std", self.initial_std)
    }
}

/// The output disturbances of the offset-free observers ([`Observer::offset_free`],
/// [`Observer::offset_free_ekf`]), as fractions of each output's scale. The measurement
/// noise is the filters' own (an argument of [`Observer::offset_free`], the
/// [`EkfConfig::measurement_std`] of the EKF).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DisturbanceConfig {
    /// Random-walk std of every disturbance per sample. Default 0.02 (with the EKF's default
    /// measurement noise of 0.05, a steady-state gain of 0.33 per sample: a time constant of
    /// about three samples).
    pub disturbance_std: f64,
    /// Initial std of every disturbance. Default 1.0.
    pub initial_std: f64,
}

impl Default for DisturbanceConfig {
    fn default() -> DisturbanceConfig {
        DisturbanceConfig { disturbance_std: 0.02, initial_std: 1.0 }
    }
}

impl DisturbanceConfig {
    /// Every level must be finite and positive; the error names the field.
    pub fn validate(&self) -> Result<(), NmpcError> {
        positive("disturbance_std", self.disturbance_std)?;
        positive("initial_std", self.initial_std)
    }

    /// The steady-state gain `L∞` of the scalar filter with relative measurement noise
    /// `measurement_std` (the same for every output).
    pub fn steady_state_gain(&self, measurement_std: f64) -> f64 {
        let (q, r) = (self.disturbance_std.powi(2), measurement_std.powi(2));
        let p = 0.5 * (q + (q * q + 4.0 * q * r).sqrt());
        p / (p + r)
    }
}

/// What an [`Observer`] carries from one sample to the next: the estimate (model state, then
/// the disturbances), its variances and the count of skipped updates. Taken with
/// [`Observer::snapshot`] and put back with [`Observer::restore`] into an observer of the same
/// kind and model, the estimate continues exactly. It serialises with serde.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObserverState {
    /// `open_loop`, `ekf` or `disturbance` (the scalar filters of the offset-free observer).
    pub kind: String,
    /// The estimate x̂(k|k−1): n_x model states, then n_d disturbances.
    pub estimate: Vec<f64>,
    /// The EKF's covariance (n_a × n_a, row-major), the scalar filters' prior variances (one
    /// per output), or empty for the open-loop observer.
    pub variance: Vec<f64>,
    /// Skipped EKF measurement updates.
    pub skipped_updates: usize,
}

/// A state estimator for the controller's `x0` and, for the offset-free observers, of the
/// output disturbances the prediction adds ([`Observer::disturbance`]).
#[derive(Debug, Clone)]
pub struct Observer {
    dims: ModelDims,
    /// The estimate: the model state (n_x), then the disturbances (n_d = 0 or n_y).
    x: Vec<f64>,
    x_next: Vec<f64>,
    y: Vec<f64>,
    scratch: Vec<f64>,
    mode: Mode,
}

/// The estimator behind an [`Observer`].
#[derive(Debug, Clone)]
enum Mode {
    OpenLoop,
    Ekf(Box<Ekf>),
    /// Open-loop state, scalar Kalman filters of the output disturbances.
    Disturbance(ScalarFilters),
}

/// The scalar Kalman filters of [`Observer::offset_free`], one per output.
#[derive(Debug, Clone)]
struct ScalarFilters {
    /// Prior variance of each disturbance.
    p: Vec<f64>,
    /// Measurement noise variances.
    r: Vec<f64>,
    /// Random-walk variances per sample.
    q: Vec<f64>,
}

/// The EKF's covariance and buffers (every matrix preallocated), on the model state or on
/// the state augmented with the output disturbances (`n_a = n_x + n_d`).
#[derive(Debug, Clone)]
struct Ekf {
    /// Model states n_x and disturbances n_d (0 or n_y).
    n_x: usize,
    n_d: usize,
    jac: StepJacobians,
    /// C_a = [C  I] (m × n_a; only with disturbances).
    c_a: Mat<f64>,
    /// A_a = diag(A, I) (n_a × n_a; only with disturbances).
    a_a: Mat<f64>,
    /// Covariance, n_a × n_a.
    p: Mat<f64>,
    /// Measurement noise variances, m.
    r: Vec<f64>,
    /// Process noise variance per augmented state, n_a.
    q: Vec<f64>,
    /// P Cᵀ, n_a × m.
    pct: Mat<f64>,
    /// Innovation covariance S (its Cholesky factor after factoring), m × m.
    s: Mat<f64>,
    /// S⁻¹ (P Cᵀ)ᵀ = Kᵀ, m × n_a.
    kt: Mat<f64>,
    /// I − K C, n_a × n_a.
    ikc: Mat<f64>,
    /// Products, n_a × n_a.
    tmp: Mat<f64>,
    /// K R, n_a × m.
    kr: Mat<f64>,
    chol: Cholesky,
    /// The buffers of the information form, when it is used (`m > n_a`; then `s`, `kt`,
    /// `ikc`, `kr` and `chol` are empty).
    info: Option<Box<InfoUpdate>>,
    skipped: usize,
}

/// The measurement update in information form (module doc) and its buffers, for n filtered
/// states and m > n outputs.
#[derive(Debug, Clone)]
struct InfoUpdate {
    /// L, the lower Cholesky factor of P (n × n, upper triangle zero).
    l: Mat<f64>,
    /// Wᵀ = Lᵀ Cᵀ R^(−1/2), n × m.
    wt: Mat<f64>,
    /// M = I + Wᵀ W, then its Cholesky factor G (lower triangle), n × n.
    g: Mat<f64>,
    /// Lᵀ, then G⁻¹ Lᵀ, n × n.
    x: Mat<f64>,
    /// Wᵀ R^(−1/2) e, then M⁻¹ of it, n × 1.
    t: Mat<f64>,
    /// R^(−1/2), m.
    inv_sqrt_r: Vec<f64>,
    chol: Cholesky,
}

impl InfoUpdate {
    fn new(n: usize, m: usize) -> InfoUpdate {
        InfoUpdate {
            l: Mat::zeros(n, n),
            wt: Mat::zeros(n, m),
            g: Mat::zeros(n, n),
            x: Mat::zeros(n, n),
            t: Mat::zeros(n, 1),
            inv_sqrt_r: vec![0.0; m],
            chol: Cholesky::new(n, 1),
        }
    }

    /// Updates `x` and `p` from the innovation `y_meas − y` with output Jacobian `c` and
    /// measurement variances `r`; false (nothing changed) when P is not positive definite or
    /// a variance is not positive.
    fn update(
        &mut self,
        c: faer::MatRef<'_, f64>,
        p: &mut Mat<f64>,
        r: &[f64],
        x: &mut [f64],
        y_meas: &[f64],
        y: &[f64],
    ) -> bool {
        let n = p.nrows();
        for (s, &ri) in self.inv_sqrt_r.iter_mut().zip(r) {
            if ri.is_nan() || ri <= 0.0 {
                return false;
            }
            *s = 1.0 / ri.sqrt();
        }
        self.l.copy_from(p.as_ref());
        if !self.chol.factor(self.l.as_mut()) {
            return false;
        }
        for j in 1..n {
            for i in 0..j {
                self.l[(i, j)] = 0.0;
            }
        }
        // Wᵀ = Lᵀ Cᵀ R^(−1/2).
        matmul(self.wt.as_mut(), Accum::Replace, self.l.transpose(), c.transpose(), 1.0, Par::Seq);
        for (j, &s) in self.inv_sqrt_r.iter().enumerate() {
            for i in 0..n {
                self.wt[(i, j)] *= s;
            }
        }
        // M = I + Wᵀ W = G Gᵀ (positive definite whenever the entries are finite).
        matmul(
            self.g.as_mut(),
            Accum::Replace,
            self.wt.as_ref(),
            self.wt.transpose(),
            1.0,
            Par::Seq,
        );
        for i in 0..n {
            self.g[(i, i)] += 1.0;
        }
        if !self.chol.factor(self.g.as_mut()) {
            return false;
        }
        // x̂ += L M⁻¹ Wᵀ R^(−1/2) e.
        for i in 0..n {
            self.t[(i, 0)] = (0..y.len())
                .map(|j| self.wt[(i, j)] * self.inv_sqrt_r[j] * (y_meas[j] - y[j]))
                .sum::<f64>();
        }
        self.chol.solve(self.g.as_ref(), self.t.as_mut());
        for (i, xi) in x.iter_mut().enumerate() {
            *xi += (0..=i).map(|j| self.l[(i, j)] * self.t[(j, 0)]).sum::<f64>();
        }
        // P = L M⁻¹ Lᵀ = Xᵀ X, X = G⁻¹ Lᵀ.
        self.x.copy_from(self.l.transpose());
        faer::linalg::triangular_solve::solve_lower_triangular_in_place(
            self.g.as_ref(),
            self.x.as_mut(),
            Par::Seq,
        );
        matmul(p.as_mut(), Accum::Replace, self.x.transpose(), self.x.as_ref(), 1.0, Par::Seq);
        true
    }
}

/// Checks the output scales of a filter: length n_y, finite and positive.
fn check_scales(output_scale: &[f64], n_y: usize, what: &'static str) -> Result<(), NmpcError> {
    if output_scale.len() != n_y {
        return Err(NmpcError::DimensionMismatch {
            what: "observer output scales (one per model output)",
            expected: n_y,
            got: output_scale.len(),
        });
    }
    if let Some(index) = output_scale.iter().position(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(NmpcError::NonFinite { what, index });
    }
    Ok(())
}

impl Observer {
    /// The open-loop observer (the paper's): the model driven by the applied inputs, from the
    /// zero state.
    pub fn open_loop<M: SequenceModel + ?Sized>(model: &M) -> Observer {
        Observer::with_mode(model, 0, Mode::OpenLoop)
    }

    fn with_mode<M: SequenceModel + ?Sized>(model: &M, n_d: usize, mode: Mode) -> Observer {
        let d = model.dims();
        Observer {
            dims: d,
            x: vec![0.0; d.n_x + n_d],
            x_next: vec![0.0; d.n_x + n_d],
            y: vec![0.0; d.n_y],
            scratch: vec![0.0; model.scratch_len()],
            mode,
        }
    }

    /// An extended Kalman filter from the zero state; `output_scale` gives each output's scale
    /// (length n_y, finite and positive; for instance its training std), to which the
    /// relative measurement noise applies. With n_y > n_x its measurement update is in
    /// information form (module doc).
    pub fn ekf<M: SequenceModel + ?Sized>(
        model: &M,
        output_scale: &[f64],
        config: &EkfConfig,
    ) -> Result<Observer, NmpcError> {
        config.validate()?;
        let d = model.dims();
        check_scales(output_scale, d.n_y, "EKF output scale (finite, > 0)")?;
        let ekf = Ekf::new(d, output_scale, config, None);
        Ok(Observer::with_mode(model, 0, Mode::Ekf(Box::new(ekf))))
    }

    /// The offset-free observer on the paper's open-loop state: the model runs open loop and
    /// one disturbance per output is estimated by a scalar Kalman filter (module doc) with
    /// measurement noise `measurement_std` (a fraction of each output's scale, finite and
    /// positive); the disturbances start at zero.
    pub fn offset_free<M: SequenceModel + ?Sized>(
        model: &M,
        output_scale: &[f64],
        measurement_std: f64,
        config: &DisturbanceConfig,
    ) -> Result<Observer, NmpcError> {
        positive("measurement_std", measurement_std)?;
        config.validate()?;
        let d = model.dims();
        check_scales(output_scale, d.n_y, "disturbance output scale (finite, > 0)")?;
        let var = |rel: f64| output_scale.iter().map(|s| (rel * s).powi(2)).collect::<Vec<_>>();
        let filters = ScalarFilters {
            p: var(config.initial_std),
            r: var(measurement_std),
            q: var(config.disturbance_std),
        };
        Ok(Observer::with_mode(model, d.n_y, Mode::Disturbance(filters)))
    }

    /// The offset-free EKF: the EKF on the model state augmented with one disturbance per
    /// output (module doc); `state` gives the measurement noise and the state's process and
    /// initial noise. It filters n_x + n_y states, more than its outputs, so its update stays
    /// in covariance form, O((n_x + n_y)³) per sample: on networks of hundreds of loads
    /// [`Observer::offset_free`] is the practical choice.
    pub fn offset_free_ekf<M: SequenceModel + ?Sized>(
        model: &M,
        output_scale: &[f64],
        state: &EkfConfig,
        disturbance: &DisturbanceConfig,
    ) -> Result<Observer, NmpcError> {
        state.validate()?;
        disturbance.validate()?;
        let d = model.dims();
        check_scales(output_scale, d.n_y, "EKF output scale (finite, > 0)")?;
        let ekf = Ekf::new(d, output_scale, state, Some(disturbance));
        Ok(Observer::with_mode(model, d.n_y, Mode::Ekf(Box::new(ekf))))
    }

    /// Whether this is an EKF (on the state, or on the state and the disturbances).
    pub fn is_ekf(&self) -> bool {
        matches!(self.mode, Mode::Ekf(_))
    }

    /// The estimate x̂(k|k−1) of the model state for the next sample, length n_x.
    pub fn state(&self) -> &[f64] {
        &self.x[..self.dims.n_x]
    }

    /// The estimate d̂ of the output disturbances (length n_y, model order and units) for the
    /// offset-free observers, to be added to the model's outputs over the horizon
    /// ([`crate::OutputOffset`]); `None` for the others.
    pub fn disturbance(&self) -> Option<&[f64]> {
        (self.x.len() > self.dims.n_x).then(|| &self.x[self.dims.n_x..])
    }

    /// The EKF's covariance P (n_a × n_a, the state then the disturbances); `None` for the
    /// others.
    pub fn covariance(&self) -> Option<faer::MatRef<'_, f64>> {
        match &self.mode {
            Mode::Ekf(e) => Some(e.p.as_ref()),
            _ => None,
        }
    }

    /// The estimate and its variances ([`ObserverState`]).
    pub fn snapshot(&self) -> ObserverState {
        let (kind, variance, skipped_updates) = match &self.mode {
            Mode::OpenLoop => ("open_loop", Vec::new(), 0),
            Mode::Disturbance(f) => ("disturbance", f.p.clone(), 0),
            Mode::Ekf(e) => {
                let n = e.p.nrows();
                let p = (0..n * n).map(|i| e.p[(i / n, i % n)]).collect();
                ("ekf", p, e.skipped)
            }
        };
        ObserverState { kind: kind.into(), estimate: self.x.clone(), variance, skipped_updates }
    }

    /// Continues from an [`ObserverState`] of an observer of the same kind and sizes; another
    /// kind or size, or a non-finite value, is an error and changes nothing.
    pub fn restore(&mut self, state: &ObserverState) -> Result<(), NmpcError> {
        let (kind, n_var) = match &self.mode {
            Mode::OpenLoop => ("open_loop", 0),
            Mode::Disturbance(f) => ("disturbance", f.p.len()),
            Mode::Ekf(e) => ("ekf", e.p.nrows() * e.p.nrows()),
        };
        if state.kind != kind {
            return Err(NmpcError::InvalidConfig {
                field: "observer state kind",
                reason: format!("`{}`, the observer is `{kind}`", state.kind),
            });
        }
        for (what, expected, got) in [
            ("observer state estimate", self.x.len(), state.estimate.len()),
            ("observer state variances", n_var, state.variance.len()),
        ] {
            if expected != got {
                return Err(NmpcError::DimensionMismatch { what, expected, got });
            }
        }
        for (what, vals) in [
            ("observer state estimate", &state.estimate),
            ("observer state variances", &state.variance),
        ] {
            if let Some(index) = vals.iter().position(|v| !v.is_finite()) {
                return Err(NmpcError::NonFinite { what, index });
            }
        }
        self.x.copy_from_slice(&state.estimate);
        match &mut self.mode {
            Mode::OpenLoop => {}
            Mode::Disturbance(f) => f.p.copy_from_slice(&state.variance),
            Mode::Ekf(e) => {
                let n = e.p.nrows();
                for (i, &v) in state.variance.iter().enumerate() {
                    e.p[(i / n, i % n)] = v;
                }
                e.skipped = state.skipped_updates;
            }
        }
        Ok(())
    }

    /// Number of skipped EKF measurement updates (0 for the other observers).
    pub fn skipped_updates(&self) -> usize {
        match &self.mode {
            Mode::Ekf(e) => e.skipped,
            _ => 0,
        }
    }

    /// Advances the estimate over one sample with the applied input `u` (model order and
    /// units, length n_u) and the outputs `y_meas` measured at its end (length n_y; unused by
    /// the open-loop observer). The model must have the dimensions the observer was built for.
    pub fn update<M: SequenceModel + ?Sized>(
        &mut self,
        model: &M,
        u: &[f64],
        y_meas: &[f64],
    ) -> Result<(), NmpcError> {
        let d = model.dims();
        for (what, e, g) in [
            ("observer model n_x", self.dims.n_x, d.n_x),
            ("observer model n_u", self.dims.n_u, d.n_u),
            ("observer model n_y", self.dims.n_y, d.n_y),
            ("observer input u", self.dims.n_u, u.len()),
            ("observer measurement y", self.dims.n_y, y_meas.len()),
        ] {
            if e != g {
                return Err(NmpcError::DimensionMismatch { what, expected: e, got: g });
            }
        }
        if model.scratch_len() > self.scratch.len() {
            return Err(NmpcError::DimensionMismatch {
                what: "observer model scratch_len (at most the one at construction)",
                expected: self.scratch.len(),
                got: model.scratch_len(),
            });
        }
        if let Some(index) = u.iter().position(|v| !v.is_finite()) {
            return Err(NmpcError::NonFinite { what: "observer input u", index });
        }
        if !matches!(self.mode, Mode::OpenLoop)
            && let Some(index) = y_meas.iter().position(|v| !v.is_finite())
        {
            return Err(NmpcError::NonFinite { what: "observer measurement y", index });
        }
        let n_x = self.dims.n_x;
        match &mut self.mode {
            Mode::OpenLoop => {
                model.step(&self.x, u, &mut self.x_next, &mut self.y, &mut self.scratch);
            }
            Mode::Disturbance(f) => {
                let (x, d) = self.x.split_at_mut(n_x);
                let (x_next, d_next) = self.x_next.split_at_mut(n_x);
                model.step(x, u, x_next, &mut self.y, &mut self.scratch);
                for i in 0..d.len() {
                    let gain = f.p[i] / (f.p[i] + f.r[i]);
                    d[i] += gain * (y_meas[i] - self.y[i] - d[i]);
                    f.p[i] = (1.0 - gain) * f.p[i] + f.q[i];
                }
                d_next.copy_from_slice(d);
            }
            Mode::Ekf(e) => {
                e.measurement_update(
                    model,
                    &mut self.x,
                    u,
                    y_meas,
                    &mut self.y,
                    &mut self.x_next,
                    &mut self.scratch,
                );
                e.time_update(model, &self.x, u, &mut self.x_next, &mut self.y, &mut self.scratch);
            }
        }
        std::mem::swap(&mut self.x, &mut self.x_next);
        Ok(())
    }
}

impl Ekf {
    /// The EKF of `dims`'s model, augmented with one disturbance per output when
    /// `disturbance` is given (both configs validated by the caller).
    fn new(
        dims: ModelDims,
        output_scale: &[f64],
        state: &EkfConfig,
        disturbance: Option<&DisturbanceConfig>,
    ) -> Ekf {
        let (n_x, m) = (dims.n_x, dims.n_y);
        let n_d = if disturbance.is_some() { m } else { 0 };
        let n = n_x + n_d;
        let mut p = Mat::zeros(n, n);
        let mut q = vec![state.process_std.powi(2); n];
        for i in 0..n_x {
            p[(i, i)] = state.initial_std.powi(2);
        }
        let (mut c_a, mut a_a) = (Mat::zeros(0, 0), Mat::zeros(0, 0));
        if let Some(c) = disturbance {
            c_a = Mat::zeros(m, n);
            a_a = Mat::zeros(n, n);
            for (i, s) in output_scale.iter().enumerate() {
                p[(n_x + i, n_x + i)] = (c.initial_std * s).powi(2);
                q[n_x + i] = (c.disturbance_std * s).powi(2);
                c_a[(i, n_x + i)] = 1.0;
                a_a[(n_x + i, n_x + i)] = 1.0;
            }
        }
        let information = m > n;
        // The covariance form's m × m buffers, unless the information form replaces it.
        let (mc, nc) = if information { (0, 0) } else { (m, n) };
        Ekf {
            n_x,
            n_d,
            jac: StepJacobians::zeros(dims),
            c_a,
            a_a,
            p,
            r: output_scale.iter().map(|s| (state.measurement_std * s).powi(2)).collect(),
            q,
            pct: Mat::zeros(nc, mc),
            s: Mat::zeros(mc, mc),
            kt: Mat::zeros(mc, nc),
            ikc: Mat::zeros(nc, nc),
            tmp: Mat::zeros(n, n),
            kr: Mat::zeros(nc, mc),
            chol: Cholesky::new(mc, nc),
            info: information.then(|| Box::new(InfoUpdate::new(n, m))),
            skipped: 0,
        }
    }

    /// Switches to the covariance form whatever the sizes (for the tests that compare the
    /// two forms).
    #[cfg(test)]
    fn use_covariance_form(&mut self) {
        let (n, m) = (self.p.nrows(), self.r.len());
        self.info = None;
        self.pct = Mat::zeros(n, m);
        self.s = Mat::zeros(m, m);
        self.kt = Mat::zeros(m, n);
        self.ikc = Mat::zeros(n, n);
        self.kr = Mat::zeros(n, m);
        self.chol = Cholesky::new(m, n);
    }

    /// x̂(k|k) from x̂(k|k−1) and y_meas (x updated in place).
    #[allow(clippy::too_many_arguments)]
    fn measurement_update<M: SequenceModel + ?Sized>(
        &mut self,
        model: &M,
        x: &mut [f64],
        u: &[f64],
        y_meas: &[f64],
        y: &mut [f64],
        x_next: &mut [f64],
        scratch: &mut [f64],
    ) {
        let (n, m, n_x) = (x.len(), y.len(), self.n_x);
        model.step_jacobians(&x[..n_x], u, &mut x_next[..n_x], y, &mut self.jac, scratch);
        let c = if self.n_d > 0 {
            for (yi, di) in y.iter_mut().zip(&x[n_x..]) {
                *yi += di;
            }
            self.c_a.as_mut().submatrix_mut(0, 0, m, n_x).copy_from(self.jac.c.as_ref());
            self.c_a.as_ref()
        } else {
            self.jac.c.as_ref()
        };
        if let Some(info) = &mut self.info {
            if !info.update(c, &mut self.p, &self.r, x, y_meas, y) {
                self.skipped += 1;
            }
            return;
        }
        // P Cᵀ (n × m), S = C P Cᵀ + R (m × m).
        matmul(self.pct.as_mut(), Accum::Replace, self.p.as_ref(), c.transpose(), 1.0, Par::Seq);
        matmul(self.s.as_mut(), Accum::Replace, c, self.pct.as_ref(), 1.0, Par::Seq);
        for (i, r) in self.r.iter().enumerate() {
            self.s[(i, i)] += r;
        }
        if !self.chol.factor(self.s.as_mut()) {
            self.skipped += 1;
            return;
        }
        // Kᵀ = S⁻¹ (P Cᵀ)ᵀ (S symmetric).
        for i in 0..m {
            for j in 0..n {
                self.kt[(i, j)] = self.pct[(j, i)];
            }
        }
        self.chol.solve(self.s.as_ref(), self.kt.as_mut());
        for (i, xi) in x.iter_mut().enumerate() {
            *xi += (0..m).map(|j| self.kt[(j, i)] * (y_meas[j] - y[j])).sum::<f64>();
        }
        // Joseph form: P = (I − K C) P (I − K C)ᵀ + K R Kᵀ.
        let k = self.kt.as_ref().transpose();
        matmul(self.ikc.as_mut(), Accum::Replace, k, c, -1.0, Par::Seq);
        for i in 0..n {
            self.ikc[(i, i)] += 1.0;
        }
        matmul(
            self.tmp.as_mut(),
            Accum::Replace,
            self.ikc.as_ref(),
            self.p.as_ref(),
            1.0,
            Par::Seq,
        );
        matmul(
            self.p.as_mut(),
            Accum::Replace,
            self.tmp.as_ref(),
            self.ikc.as_ref().transpose(),
            1.0,
            Par::Seq,
        );
        for i in 0..n {
            for j in 0..m {
                self.kr[(i, j)] = self.kt[(j, i)] * self.r[j];
            }
        }
        matmul(self.p.as_mut(), Accum::Add, self.kr.as_ref(), self.kt.as_ref(), 1.0, Par::Seq);
    }

    /// x̂(k+1|k) = f(x̂(k|k), u) (and d̂ unchanged) into `x_next`, P = A P Aᵀ (symmetrised) + Q.
    fn time_update<M: SequenceModel + ?Sized>(
        &mut self,
        model: &M,
        x: &[f64],
        u: &[f64],
        x_next: &mut [f64],
        y: &mut [f64],
        scratch: &mut [f64],
    ) {
        let (n, n_x) = (x.len(), self.n_x);
        model.step_jacobians(&x[..n_x], u, &mut x_next[..n_x], y, &mut self.jac, scratch);
        let a = if self.n_d > 0 {
            x_next[n_x..].copy_from_slice(&x[n_x..]);
            self.a_a.as_mut().submatrix_mut(0, 0, n_x, n_x).copy_from(self.jac.a.as_ref());
            self.a_a.as_ref()
        } else {
            self.jac.a.as_ref()
        };
        matmul(self.tmp.as_mut(), Accum::Replace, a, self.p.as_ref(), 1.0, Par::Seq);
        matmul(self.p.as_mut(), Accum::Replace, self.tmp.as_ref(), a.transpose(), 1.0, Par::Seq);
        for i in 0..n {
            for j in 0..i {
                let v = 0.5 * (self.p[(i, j)] + self.p[(j, i)]);
                self.p[(i, j)] = v;
                self.p[(j, i)] = v;
            }
            self.p[(i, i)] += self.q[i];
        }
    }
}
