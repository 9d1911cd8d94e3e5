//! State observers for the controller ([`Observer`]): the paper's open-loop observer and an
//! extended Kalman filter on measured outputs, both over any [`SequenceModel`] in physical
//! units, with every buffer allocated at construction.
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

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt;
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};
use rnn_core::{ModelDims, SequenceModel, StepJacobians};
use serde::{Deserialize, Serialize};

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
        for (field, v) in [
            ("measurement_std", self.measurement_std),
            ("process_std", self.process_std),
            ("initial_std", self.initial_std),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(NmpcError::InvalidConfig {
                    field,
                    reason: format!("must be finite and > 0, got {v}"),
                });
            }
        }
        Ok(())
    }
}

/// A state estimator for the controller's `x0`.
#[derive(Debug, Clone)]
pub struct Observer {
    dims: ModelDims,
    x: Vec<f64>,
    x_next: Vec<f64>,
    y: Vec<f64>,
    scratch: Vec<f64>,
    ekf: Option<Box<Ekf>>,
}

/// The EKF's covariance and buffers (every matrix preallocated).
#[derive(Debug, Clone)]
struct Ekf {
    jac: StepJacobians,
    /// Covariance, n × n.
    p: Mat<f64>,
    /// Measurement noise variances, m.
    r: Vec<f64>,
    /// Process noise variance per state.
    q: f64,
    /// P Cᵀ, n × m.
    pct: Mat<f64>,
    /// Innovation covariance S (its Cholesky factor after factoring), m × m.
    s: Mat<f64>,
    /// S⁻¹ (P Cᵀ)ᵀ = Kᵀ, m × n.
    kt: Mat<f64>,
    /// I − K C, n × n.
    ikc: Mat<f64>,
    /// Products, n × n.
    tmp: Mat<f64>,
    /// K R, n × m.
    kr: Mat<f64>,
    chol: CholScratch,
    skipped: usize,
}

impl Observer {
    /// The open-loop observer (the paper's): the model driven by the applied inputs, from the
    /// zero state.
    pub fn open_loop<M: SequenceModel + ?Sized>(model: &M) -> Observer {
        let d = model.dims();
        Observer {
            dims: d,
            x: vec![0.0; d.n_x],
            x_next: vec![0.0; d.n_x],
            y: vec![0.0; d.n_y],
            scratch: vec![0.0; model.scratch_len()],
            ekf: None,
        }
    }

    /// An extended Kalman filter from the zero state; `output_scale` gives each output's scale
    /// (length n_y, finite and positive; for instance its training std), to which the
    /// relative measurement noise applies.
    pub fn ekf<M: SequenceModel + ?Sized>(
        model: &M,
        output_scale: &[f64],
        config: &EkfConfig,
    ) -> Result<Observer, NmpcError> {
        config.validate()?;
        let d = model.dims();
        if output_scale.len() != d.n_y {
            return Err(NmpcError::DimensionMismatch {
                what: "EKF output scales (one per model output)",
                expected: d.n_y,
                got: output_scale.len(),
            });
        }
        if let Some(index) = output_scale.iter().position(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(NmpcError::NonFinite { what: "EKF output scale (finite, > 0)", index });
        }
        let (n, m) = (d.n_x, d.n_y);
        let p0 = config.initial_std * config.initial_std;
        let ekf = Ekf {
            jac: StepJacobians::zeros(d),
            p: Mat::from_fn(n, n, |i, j| if i == j { p0 } else { 0.0 }),
            r: output_scale.iter().map(|s| (config.measurement_std * s).powi(2)).collect(),
            q: config.process_std * config.process_std,
            pct: Mat::zeros(n, m),
            s: Mat::zeros(m, m),
            kt: Mat::zeros(m, n),
            ikc: Mat::zeros(n, n),
            tmp: Mat::zeros(n, n),
            kr: Mat::zeros(n, m),
            chol: CholScratch::new(m, n),
            skipped: 0,
        };
        let mut obs = Observer::open_loop(model);
        obs.ekf = Some(Box::new(ekf));
        Ok(obs)
    }

    /// Whether this is the EKF.
    pub fn is_ekf(&self) -> bool {
        self.ekf.is_some()
    }

    /// The estimate x̂(k|k−1) for the next sample, length n_x.
    pub fn state(&self) -> &[f64] {
        &self.x
    }

    /// The EKF's covariance P (n_x × n_x); `None` for the open-loop observer.
    pub fn covariance(&self) -> Option<faer::MatRef<'_, f64>> {
        self.ekf.as_ref().map(|e| e.p.as_ref())
    }

    /// Number of skipped EKF measurement updates (0 for the open-loop observer).
    pub fn skipped_updates(&self) -> usize {
        self.ekf.as_ref().map_or(0, |e| e.skipped)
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
        match self.ekf.as_deref_mut() {
            None => {
                model.step(&self.x, u, &mut self.x_next, &mut self.y, &mut self.scratch);
            }
            Some(e) => {
                if let Some(index) = y_meas.iter().position(|v| !v.is_finite()) {
                    return Err(NmpcError::NonFinite { what: "observer measurement y", index });
                }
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
        let (n, m) = (x.len(), y.len());
        model.step_jacobians(x, u, x_next, y, &mut self.jac, scratch);
        let c = self.jac.c.as_ref();
        // P Cᵀ (n × m), S = C P Cᵀ + R (m × m).
        matmul(self.pct.as_mut(), Accum::Replace, self.p.as_ref(), c.transpose(), 1.0, Par::Seq);
        matmul(self.s.as_mut(), Accum::Replace, c, self.pct.as_ref(), 1.0, Par::Seq);
        for (i, r) in self.r.iter().enumerate() {
            self.s[(i, i)] += r;
        }
        let stack = MemStack::new(&mut self.chol.mem);
        let factored = llt::factor::cholesky_in_place(
            self.s.as_mut(),
            Default::default(),
            Par::Seq,
            stack,
            Default::default(),
        );
        if factored.is_err() {
            self.skipped += 1;
            return;
        }
        // Kᵀ = S⁻¹ (P Cᵀ)ᵀ (S symmetric).
        for i in 0..m {
            for j in 0..n {
                self.kt[(i, j)] = self.pct[(j, i)];
            }
        }
        llt::solve::solve_in_place(self.s.as_ref(), self.kt.as_mut(), Par::Seq, stack);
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

    /// x̂(k+1|k) = f(x̂(k|k), u) into `x_next`, P = A P Aᵀ (symmetrised) + q I.
    fn time_update<M: SequenceModel + ?Sized>(
        &mut self,
        model: &M,
        x: &[f64],
        u: &[f64],
        x_next: &mut [f64],
        y: &mut [f64],
        scratch: &mut [f64],
    ) {
        let n = x.len();
        model.step_jacobians(x, u, x_next, y, &mut self.jac, scratch);
        let a = self.jac.a.as_ref();
        matmul(self.tmp.as_mut(), Accum::Replace, a, self.p.as_ref(), 1.0, Par::Seq);
        matmul(self.p.as_mut(), Accum::Replace, self.tmp.as_ref(), a.transpose(), 1.0, Par::Seq);
        for i in 0..n {
            for j in 0..i {
                let v = 0.5 * (self.p[(i, j)] + self.p[(j, i)]);
                self.p[(i, j)] = v;
                self.p[(j, i)] = v;
            }
            self.p[(i, i)] += self.q;
        }
    }
}

/// faer's scratch for the Cholesky factorisation of the m × m innovation covariance and the
/// solve with n right-hand sides (a `MemBuffer`, which is neither `Clone` nor `Debug`; a clone
/// gets a fresh buffer of the same size).
struct CholScratch {
    req: StackReq,
    mem: MemBuffer,
}

impl CholScratch {
    fn new(m: usize, n: usize) -> CholScratch {
        let req = StackReq::any_of(&[
            llt::factor::cholesky_in_place_scratch::<f64>(m, Par::Seq, Default::default()),
            llt::solve::solve_in_place_scratch::<f64>(m, n, Par::Seq),
        ]);
        CholScratch { req, mem: MemBuffer::new(req) }
    }
}

impl Clone for CholScratch {
    fn clone(&self) -> CholScratch {
        CholScratch { req: self.req, mem: MemBuffer::new(self.req) }
    }
}

impl std::fmt::Debug for CholScratch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CholScratch").field("req", &self.req).finish()
    }
}
