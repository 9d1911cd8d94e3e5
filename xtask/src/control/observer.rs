//! State observers of the NMPC: the paper's open-loop observer and an extended Kalman filter on
//! the outputs measured on the plant, both on any [`SequenceModel`] in physical units.
//!
//! Timing (the model's convention, `rnn_core::SequenceModel`): the estimate before sample k is
//! `x̂(k|k−1)`; the plant then runs sample k with `u(k) = [T0s(k), P(k)]` and its outputs at the
//! end of the sample are `y(k) = g(x(k), u(k))`. [`Observer::update`] turns `x̂(k|k−1)` into
//! `x̂(k+1|k)`:
//!
//! ```text
//! open loop:  x̂ ← f(x̂, u(k))
//! EKF:        C = ∂g/∂x (x̂, u),  S = C P Cᵀ + R,  K = P Cᵀ S⁻¹
//!             x̂ ← x̂ + K (y_meas − g(x̂, u)),      P ← (I − K C) P (I − K C)ᵀ + K R Kᵀ  (Joseph)
//!             A = ∂f/∂x (x̂, u),  x̂ ← f(x̂, u),    P ← A P Aᵀ + Q
//! ```
//!
//! with `R = diag((r σ_y,i)²)` (σ_y the outputs' training std, r the relative measurement
//! noise), `Q = q² I` and `P(0) = p0² I`; both start from the zero state of a PyTorch-style RNN.

use faer::linalg::solvers::Solve as _;
use faer::{Mat, Side};
use rnn_core::{SequenceModel, StepJacobians};

/// The state estimator.
#[derive(Debug, Clone)]
pub(crate) enum Observer {
    /// The model driven by the applied inputs.
    OpenLoop(OpenLoop),
    /// Extended Kalman filter.
    Ekf(Box<Ekf>),
}

/// Buffers of the open-loop observer.
#[derive(Debug, Clone)]
pub(crate) struct OpenLoop {
    x: Vec<f64>,
    x_next: Vec<f64>,
    y: Vec<f64>,
    scratch: Vec<f64>,
}

/// State and buffers of the EKF (dense row-major matrices).
#[derive(Debug, Clone)]
pub(crate) struct Ekf {
    x: Vec<f64>,
    x_next: Vec<f64>,
    y: Vec<f64>,
    scratch: Vec<f64>,
    jac: StepJacobians,
    /// Covariance, n × n.
    p: Mat<f64>,
    /// Measurement noise variances, m.
    r: Vec<f64>,
    /// Process noise variance per state.
    q: f64,
    /// Number of measurement updates whose innovation covariance was not positive definite
    /// (skipped).
    pub(crate) skipped_updates: usize,
}

impl Observer {
    /// The open-loop observer from the zero state.
    pub(crate) fn open_loop<M: SequenceModel + ?Sized>(model: &M) -> Observer {
        let d = model.dims();
        Observer::OpenLoop(OpenLoop {
            x: vec![0.0; d.n_x],
            x_next: vec![0.0; d.n_x],
            y: vec![0.0; d.n_y],
            scratch: vec![0.0; model.scratch_len()],
        })
    }

    /// An EKF from the zero state; `output_std` are the outputs' scales (length n_y).
    pub(crate) fn ekf<M: SequenceModel + ?Sized>(
        model: &M,
        output_std: &[f64],
        measurement_std: f64,
        process_std: f64,
        initial_std: f64,
    ) -> Observer {
        let d = model.dims();
        assert_eq!(output_std.len(), d.n_y, "Observer::ekf: one std per output");
        let p =
            Mat::from_fn(d.n_x, d.n_x, |i, j| if i == j { initial_std * initial_std } else { 0.0 });
        Observer::Ekf(Box::new(Ekf {
            x: vec![0.0; d.n_x],
            x_next: vec![0.0; d.n_x],
            y: vec![0.0; d.n_y],
            scratch: vec![0.0; model.scratch_len()],
            jac: StepJacobians::zeros(d),
            p,
            r: output_std.iter().map(|s| (measurement_std * s).powi(2)).collect(),
            q: process_std * process_std,
            skipped_updates: 0,
        }))
    }

    /// The estimate x̂(k|k−1) for the next sample.
    pub(crate) fn state(&self) -> &[f64] {
        match self {
            Observer::OpenLoop(o) => &o.x,
            Observer::Ekf(e) => &e.x,
        }
    }

    /// Number of skipped EKF measurement updates (0 for the open-loop observer).
    pub(crate) fn skipped_updates(&self) -> usize {
        match self {
            Observer::OpenLoop(_) => 0,
            Observer::Ekf(e) => e.skipped_updates,
        }
    }

    /// Advances the estimate over one sample with the applied input `u` (model order and
    /// units) and the outputs `y_meas` measured at its end (model order; unused open loop).
    pub(crate) fn update<M: SequenceModel + ?Sized>(
        &mut self,
        model: &M,
        u: &[f64],
        y_meas: &[f64],
    ) {
        match self {
            Observer::OpenLoop(o) => {
                model.step(&o.x, u, &mut o.x_next, &mut o.y, &mut o.scratch);
                std::mem::swap(&mut o.x, &mut o.x_next);
            }
            Observer::Ekf(e) => e.update(model, u, y_meas),
        }
    }
}

impl Ekf {
    fn update<M: SequenceModel + ?Sized>(&mut self, model: &M, u: &[f64], y_meas: &[f64]) {
        let n = self.x.len();
        // Measurement update at x̂(k|k−1).
        model.step_jacobians(
            &self.x,
            u,
            &mut self.x_next,
            &mut self.y,
            &mut self.jac,
            &mut self.scratch,
        );
        let c = &self.jac.c;
        // PCt = P Cᵀ (n × m), S = C PCt + R (m × m).
        let pct = &self.p * c.transpose();
        let mut s_mat = c * &pct;
        for (i, r) in self.r.iter().enumerate() {
            s_mat[(i, i)] += r;
        }
        match s_mat.llt(Side::Lower) {
            Ok(llt) => {
                // K = PCt S⁻¹ = (S⁻¹ PCtᵀ)ᵀ, S symmetric.
                let k_gain = llt.solve(pct.transpose()).transpose().to_owned();
                for i in 0..n {
                    self.x[i] += (0..self.y.len())
                        .map(|j| k_gain[(i, j)] * (y_meas[j] - self.y[j]))
                        .sum::<f64>();
                }
                // Joseph form: P = (I − KC) P (I − KC)ᵀ + K R Kᵀ.
                let ikc = Mat::<f64>::identity(n, n) - &k_gain * c;
                let kr = Mat::from_fn(n, self.r.len(), |i, j| k_gain[(i, j)] * self.r[j]);
                self.p = &ikc * &self.p * ikc.transpose() + &kr * k_gain.transpose();
            }
            Err(_) => self.skipped_updates += 1,
        }
        // Time update at x̂(k|k): P = A P Aᵀ (symmetrised) + q I.
        model.step_jacobians(
            &self.x,
            u,
            &mut self.x_next,
            &mut self.y,
            &mut self.jac,
            &mut self.scratch,
        );
        let a = &self.jac.a;
        let apa = a * &self.p * a.transpose();
        let q = self.q;
        self.p = Mat::from_fn(n, n, |i, j| {
            0.5 * (apa[(i, j)] + apa[(j, i)]) + if i == j { q } else { 0.0 }
        });
        std::mem::swap(&mut self.x, &mut self.x_next);
    }
}
