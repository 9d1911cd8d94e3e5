//! The sequence-model trait shared by every identified model and used by the controller.
//!
//! A model is a discrete-time state-space system (paper `eq:rnn`)
//!
//! ```text
//! x(k+1) = f(x(k), u(k))
//! y(k)   = g(x(k), u(k))
//! ```
//!
//! For a PyTorch-style RNN with `h_k = cell(u_k, h_{k-1})` and `y_k = head(h_k)` the state is
//! `x(k) = h_{k-1}`, so `x(k+1) = h_k` and `y(k) = head(f(x(k), u(k)))`: the output depends on
//! the input of the same step (`D = dy/du` is not zero).

use faer::Mat;

/// Dimensions of a [`SequenceModel`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ModelDims {
    /// Number of states n_x.
    pub n_x: usize,
    /// Number of inputs n_u.
    pub n_u: usize,
    /// Number of outputs n_y.
    pub n_y: usize,
}

/// Step Jacobians at one point (x, u), all dense, f64.
#[derive(Debug, Clone)]
pub struct StepJacobians {
    /// A = d x(k+1) / d x(k), shape n_x × n_x.
    pub a: Mat<f64>,
    /// B = d x(k+1) / d u(k), shape n_x × n_u.
    pub b: Mat<f64>,
    /// C = d y(k) / d x(k), shape n_y × n_x.
    pub c: Mat<f64>,
    /// D = d y(k) / d u(k), shape n_y × n_u.
    pub d: Mat<f64>,
}

impl StepJacobians {
    /// Zero matrices of the right shapes.
    pub fn zeros(dims: ModelDims) -> StepJacobians {
        StepJacobians {
            a: Mat::zeros(dims.n_x, dims.n_x),
            b: Mat::zeros(dims.n_x, dims.n_u),
            c: Mat::zeros(dims.n_y, dims.n_x),
            d: Mat::zeros(dims.n_y, dims.n_u),
        }
    }
}

/// A recurrent state-space model evaluated in f64, with exact step Jacobians.
///
/// Signals are in the model's own units: a model that normalises its signals internally
/// takes and returns physical values. Hot-path methods are allocation-free: they write into
/// caller-owned slices and use a caller-owned `scratch` of at least [`SequenceModel::scratch_len`]
/// values. Slice lengths must match [`SequenceModel::dims`] (a mismatch is a programming error
/// and panics).
pub trait SequenceModel: Send + Sync {
    /// State, input and output dimensions.
    fn dims(&self) -> ModelDims;

    /// Length of the scratch buffer the step functions need.
    fn scratch_len(&self) -> usize;

    /// One step: writes `x_next = f(x, u)` (length n_x) and `y = g(x, u)` (length n_y).
    fn step(&self, x: &[f64], u: &[f64], x_next: &mut [f64], y: &mut [f64], scratch: &mut [f64]);

    /// One step with its Jacobians at (x, u): same outputs as [`SequenceModel::step`], plus
    /// `jac` filled with A, B, C, D.
    fn step_jacobians(
        &self,
        x: &[f64],
        u: &[f64],
        x_next: &mut [f64],
        y: &mut [f64],
        jac: &mut StepJacobians,
        scratch: &mut [f64],
    );

    /// Free-run simulation from state `x0` over the inputs `u` (row-major, T × n_u); writes the
    /// outputs into `y` (row-major, T × n_y) and leaves the final state in `x_final`.
    fn simulate(&self, x0: &[f64], u: &[f64], y: &mut [f64], x_final: &mut [f64]) {
        let dims = self.dims();
        assert_eq!(x0.len(), dims.n_x, "simulate: x0 length");
        assert_eq!(x_final.len(), dims.n_x, "simulate: x_final length");
        assert!(dims.n_y > 0, "simulate: a model without outputs");
        let steps = y.len() / dims.n_y;
        assert_eq!(y.len(), steps * dims.n_y, "simulate: y length");
        assert_eq!(u.len(), steps * dims.n_u, "simulate: u length");
        let mut scratch = vec![0.0; self.scratch_len()];
        let mut x = x0.to_vec();
        for k in 0..steps {
            let uk = &u[k * dims.n_u..(k + 1) * dims.n_u];
            let yk = &mut y[k * dims.n_y..(k + 1) * dims.n_y];
            self.step(&x, uk, x_final, yk, &mut scratch);
            x.copy_from_slice(x_final);
        }
        x_final.copy_from_slice(&x);
    }
}
