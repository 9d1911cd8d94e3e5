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
    p: Vec<f64>,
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
        let mut p = vec![0.0; d.n_x * d.n_x];
        for i in 0..d.n_x {
            p[i * d.n_x + i] = initial_std * initial_std;
        }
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
        let m = self.y.len();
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
        let mut pct = vec![0.0; n * m];
        for i in 0..n {
            for j in 0..m {
                let mut s = 0.0;
                for l in 0..n {
                    s += self.p[i * n + l] * c[(j, l)];
                }
                pct[i * m + j] = s;
            }
        }
        let mut s_mat = vec![0.0; m * m];
        for i in 0..m {
            for j in 0..m {
                let mut s = 0.0;
                for l in 0..n {
                    s += c[(i, l)] * pct[l * m + j];
                }
                s_mat[i * m + j] = s;
            }
            s_mat[i * m + i] += self.r[i];
        }
        if cholesky_in_place(&mut s_mat, m) {
            // K = PCt S⁻¹: solve S Kᵀ = PCtᵀ row by row (S symmetric).
            let mut k_gain = pct.clone();
            for i in 0..n {
                cholesky_solve(&s_mat, m, &mut k_gain[i * m..(i + 1) * m]);
            }
            let innov: Vec<f64> = y_meas.iter().zip(&self.y).map(|(a, b)| a - b).collect();
            for i in 0..n {
                self.x[i] += (0..m).map(|j| k_gain[i * m + j] * innov[j]).sum::<f64>();
            }
            // Joseph form: P = (I − KC) P (I − KC)ᵀ + K R Kᵀ.
            let mut ikc = vec![0.0; n * n];
            for i in 0..n {
                for j in 0..n {
                    let kc: f64 = (0..m).map(|l| k_gain[i * m + l] * c[(l, j)]).sum();
                    ikc[i * n + j] = if i == j { 1.0 } else { 0.0 } - kc;
                }
            }
            let tmp = matmul(&ikc, &self.p, n);
            let mut p_new = matmul_bt(&tmp, &ikc, n);
            for i in 0..n {
                for j in 0..n {
                    p_new[i * n + j] += (0..m)
                        .map(|l| k_gain[i * m + l] * self.r[l] * k_gain[j * m + l])
                        .sum::<f64>();
                }
            }
            self.p = p_new;
        } else {
            self.skipped_updates += 1;
        }
        // Time update at x̂(k|k).
        model.step_jacobians(
            &self.x,
            u,
            &mut self.x_next,
            &mut self.y,
            &mut self.jac,
            &mut self.scratch,
        );
        let a = &self.jac.a;
        let mut ap = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                ap[i * n + j] = (0..n).map(|l| a[(i, l)] * self.p[l * n + j]).sum();
            }
        }
        for i in 0..n {
            for j in 0..n {
                let v: f64 = (0..n).map(|l| ap[i * n + l] * a[(j, l)]).sum();
                self.p[i * n + j] = v;
            }
        }
        for i in 0..n {
            for j in 0..i {
                let v = 0.5 * (self.p[i * n + j] + self.p[j * n + i]);
                self.p[i * n + j] = v;
                self.p[j * n + i] = v;
            }
            self.p[i * n + i] += self.q;
        }
        std::mem::swap(&mut self.x, &mut self.x_next);
    }
}

/// a b, both n × n row-major.
fn matmul(a: &[f64], b: &[f64], n: usize) -> Vec<f64> {
    let mut out = vec![0.0; n * n];
    for i in 0..n {
        for l in 0..n {
            let ail = a[i * n + l];
            if ail != 0.0 {
                for j in 0..n {
                    out[i * n + j] += ail * b[l * n + j];
                }
            }
        }
    }
    out
}

/// a bᵀ, both n × n row-major.
fn matmul_bt(a: &[f64], b: &[f64], n: usize) -> Vec<f64> {
    let mut out = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            out[i * n + j] = (0..n).map(|l| a[i * n + l] * b[j * n + l]).sum();
        }
    }
    out
}

/// Lower Cholesky factor of the symmetric m × m `s` in place (upper part left as is); false
/// if `s` is not positive definite.
pub(crate) fn cholesky_in_place(s: &mut [f64], m: usize) -> bool {
    for j in 0..m {
        let mut d = s[j * m + j];
        for l in 0..j {
            d -= s[j * m + l] * s[j * m + l];
        }
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let d = d.sqrt();
        s[j * m + j] = d;
        for i in j + 1..m {
            let mut v = s[i * m + j];
            for l in 0..j {
                v -= s[i * m + l] * s[j * m + l];
            }
            s[i * m + j] = v / d;
        }
    }
    true
}

/// Solves L Lᵀ z = b in place with the factor of [`cholesky_in_place`].
pub(crate) fn cholesky_solve(l: &[f64], m: usize, b: &mut [f64]) {
    for i in 0..m {
        let mut v = b[i];
        for k in 0..i {
            v -= l[i * m + k] * b[k];
        }
        b[i] = v / l[i * m + i];
    }
    for i in (0..m).rev() {
        let mut v = b[i];
        for k in i + 1..m {
            v -= l[k * m + i] * b[k];
        }
        b[i] = v / l[i * m + i];
    }
}
