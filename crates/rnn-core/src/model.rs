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

    /// The step Jacobians of `model` at `(x, u)` by central differences of
    /// [`SequenceModel::step`], `(f(v + h) - f(v - h)) / 2h` in each coordinate: a check of
    /// a model's analytic [`SequenceModel::step_jacobians`]. The truncation error is `O(h²)`
    /// and the rounding error `O(ε / h)`; `h = 1e-6` balances them for values of order one.
    /// `x` and `u` must have the model's `n_x` and `n_u` entries.
    pub fn central_difference(
        model: &dyn SequenceModel,
        x: &[f64],
        u: &[f64],
        h: f64,
    ) -> StepJacobians {
        let d = model.dims();
        let mut jac = StepJacobians::zeros(d);
        let mut scratch = vec![0.0; model.scratch_len()];
        let mut eval = |x: &[f64], u: &[f64]| {
            let (mut xn, mut y) = (vec![0.0; d.n_x], vec![0.0; d.n_y]);
            model.step(x, u, &mut xn, &mut y, &mut scratch);
            (xn, y)
        };
        for j in 0..d.n_x + d.n_u {
            let (mut xp, mut up, mut xm, mut um) = (x.to_vec(), u.to_vec(), x.to_vec(), u.to_vec());
            if j < d.n_x {
                xp[j] += h;
                xm[j] -= h;
            } else {
                up[j - d.n_x] += h;
                um[j - d.n_x] -= h;
            }
            let ((xnp, yp), (xnm, ym)) = (eval(&xp, &up), eval(&xm, &um));
            for i in 0..d.n_x {
                let v = (xnp[i] - xnm[i]) / (2.0 * h);
                if j < d.n_x { jac.a[(i, j)] = v } else { jac.b[(i, j - d.n_x)] = v }
            }
            for i in 0..d.n_y {
                let v = (yp[i] - ym[i]) / (2.0 * h);
                if j < d.n_x { jac.c[(i, j)] = v } else { jac.d[(i, j - d.n_x)] = v }
            }
        }
        jac
    }
}

/// The directions of [`SequenceModel::step_tangents`]: `width` tangent columns, every
/// matrix row-major (row i of `dx` is the direction of state i).
#[derive(Debug)]
pub struct Tangents<'a> {
    /// Number of directions.
    pub width: usize,
    /// State directions, n_x × width.
    pub dx: &'a [f64],
    /// Input directions, n_u × width.
    pub du: &'a [f64],
    /// Output: next-state directions A dx + B du, n_x × width.
    pub dx_next: &'a mut [f64],
    /// Output: output directions C dx + D du, n_y × width.
    pub dy: &'a mut [f64],
}

impl Tangents<'_> {
    /// Panics unless the four matrices have the shapes of `dims` and `width`.
    pub fn check(&self, dims: ModelDims) {
        let w = self.width;
        assert_eq!(self.dx.len(), dims.n_x * w, "step_tangents: dx shape");
        assert_eq!(self.du.len(), dims.n_u * w, "step_tangents: du shape");
        assert_eq!(self.dx_next.len(), dims.n_x * w, "step_tangents: dx_next shape");
        assert_eq!(self.dy.len(), dims.n_y * w, "step_tangents: dy shape");
    }
}

/// `dst += a src`, skipped when a = 0 (the inner loop of forward-mode directional
/// derivatives).
#[inline]
pub fn axpy(a: f64, src: &[f64], dst: &mut [f64]) {
    if a != 0.0 {
        for (d, s) in dst.iter_mut().zip(src) {
            *d += a * s;
        }
    }
}

/// Rows of `dst` that share one pass over the rows of `src` in [`madd_rows`].
const MADD_ROW_BLOCK: usize = 8;

/// `dst[i, :] += Σ_p a[i, p] src[p, :]` for row-major `dst` (m × ncol), `a` (m × k) and `src`
/// (k × ncol), m = `dst.len() / ncol`, k = `a.len() / m`: the directions of m signals from
/// those of k signals they depend on. Each entry is summed over p in ascending order with the
/// zero coefficients skipped, exactly as m · k calls of [`axpy`] would, so the result is the
/// same to the bit; a block of rows of `dst` shares each row of `src`, which matters when
/// `src` is larger than the first-level cache (a sub-network reading thousands of signals).
#[inline]
pub fn madd_rows(dst: &mut [f64], a: &[f64], src: &[f64], ncol: usize) {
    if ncol == 0 || dst.is_empty() {
        return;
    }
    let m = dst.len() / ncol;
    let k = a.len() / m;
    debug_assert_eq!(dst.len(), m * ncol, "madd_rows: dst shape");
    debug_assert_eq!(a.len(), m * k, "madd_rows: a shape");
    debug_assert!(src.len() >= k * ncol, "madd_rows: src shape");
    for (blk_i, blk) in dst.chunks_mut(MADD_ROW_BLOCK * ncol).enumerate() {
        let i0 = blk_i * MADD_ROW_BLOCK;
        for (p, s) in src.chunks_exact(ncol).take(k).enumerate() {
            for (r, row) in blk.chunks_exact_mut(ncol).enumerate() {
                let c = a[(i0 + r) * k + p];
                if c != 0.0 {
                    for (d, sv) in row.iter_mut().zip(s) {
                        *d += c * sv;
                    }
                }
            }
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

    /// Length of the scratch buffer [`SequenceModel::step_tangents`] needs for `width`
    /// tangent directions. The default is [`SequenceModel::scratch_len`], enough for the
    /// default `step_tangents`.
    fn tangent_scratch_len(&self, width: usize) -> usize {
        let _ = width;
        self.scratch_len()
    }

    /// One step with forward-mode directional derivatives at (x, u): same outputs as
    /// [`SequenceModel::step`], plus, for the `width` directions held in `tan`,
    ///
    /// ```text
    /// dx_next = A dx + B du,    dy = C dx + D du.
    /// ```
    ///
    /// This is what a shooting method needs when the directions are few (the blocked inputs
    /// of a controller) and the state is large: a model whose Jacobians are sparse (a PI model
    /// along the reduced graph) propagates the directions through its layers in about `width`
    /// times the cost of a step, without forming A. The default forms the dense Jacobians with
    /// [`SequenceModel::step_jacobians`] (allocating them on each call) and multiplies;
    /// `StackedRnn`, `Scaled` and pi-rnn's models override it (the small linear baselines
    /// keep the default). `scratch` has at least
    /// [`SequenceModel::tangent_scratch_len`] values.
    fn step_tangents(
        &self,
        x: &[f64],
        u: &[f64],
        x_next: &mut [f64],
        y: &mut [f64],
        tan: Tangents<'_>,
        scratch: &mut [f64],
    ) {
        let dims = self.dims();
        tan.check(dims);
        let mut jac = StepJacobians::zeros(dims);
        self.step_jacobians(x, u, x_next, y, &mut jac, &mut scratch[..self.scratch_len()]);
        let w = tan.width;
        for (rows_out, m_x, m_u, n_out) in [
            (&mut *tan.dx_next, &jac.a, &jac.b, dims.n_x),
            (&mut *tan.dy, &jac.c, &jac.d, dims.n_y),
        ] {
            for i in 0..n_out {
                let row = &mut rows_out[i * w..(i + 1) * w];
                row.fill(0.0);
                for (j, src) in tan.dx.chunks_exact(w).enumerate() {
                    axpy(m_x[(i, j)], src, row);
                }
                for (j, src) in tan.du.chunks_exact(w).enumerate() {
                    axpy(m_u[(i, j)], src, row);
                }
            }
        }
    }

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

/// The largest difference between `model`'s [`SequenceModel::step_tangents`] along the
/// `width` directions `dx`, `du` (row-major, as in [`Tangents`]) and the same directional
/// derivatives formed from its dense [`SequenceModel::step_jacobians`], relative to
/// `1 + |value|`; also checks that both give the outputs of [`SequenceModel::step`] exactly
/// (returns infinity if not). For implementations of `step_tangents`; allocates.
pub fn tangent_mismatch(
    model: &dyn SequenceModel,
    x: &[f64],
    u: &[f64],
    width: usize,
    dx: &[f64],
    du: &[f64],
) -> f64 {
    let d = model.dims();
    let w = width;
    let len = model.scratch_len().max(model.tangent_scratch_len(w));
    let mut scratch = vec![0.0; len];
    let (mut xn, mut y) = (vec![0.0; d.n_x], vec![0.0; d.n_y]);
    let (mut xn_t, mut y_t) = (vec![0.0; d.n_x], vec![0.0; d.n_y]);
    let (mut dxn, mut dy) = (vec![0.0; d.n_x * w], vec![0.0; d.n_y * w]);
    model.step(x, u, &mut xn, &mut y, &mut scratch);
    let tan = Tangents { width: w, dx, du, dx_next: &mut dxn, dy: &mut dy };
    model.step_tangents(x, u, &mut xn_t, &mut y_t, tan, &mut scratch);
    if xn != xn_t || y != y_t {
        return f64::INFINITY;
    }
    let mut jac = StepJacobians::zeros(d);
    model.step_jacobians(x, u, &mut xn_t, &mut y_t, &mut jac, &mut scratch);
    let mut worst = 0.0f64;
    for (got, m_x, m_u) in [(&dxn, &jac.a, &jac.b), (&dy, &jac.c, &jac.d)] {
        for (i, row) in got.chunks_exact(w).enumerate() {
            for (c, &g) in row.iter().enumerate() {
                let mut want = 0.0;
                for (j, r) in dx.chunks_exact(w).enumerate() {
                    want += m_x[(i, j)] * r[c];
                }
                for (j, r) in du.chunks_exact(w).enumerate() {
                    want += m_u[(i, j)] * r[c];
                }
                worst = worst.max((g - want).abs() / (1.0 + want.abs()));
            }
        }
    }
    worst
}
