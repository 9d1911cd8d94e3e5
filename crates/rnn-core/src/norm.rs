//! Normalisation statistics and the [`Scaled`] wrapper that exposes a model trained on
//! normalised signals in physical units.

use crate::error::{RnnError, shape_err};
use crate::model::{ModelDims, SequenceModel, StepJacobians, Tangents};

/// Per-signal mean and standard deviation; `normalised = (value - mean) / std`.
#[derive(Debug, Clone, PartialEq)]
pub struct Normalization {
    mean: Vec<f64>,
    std: Vec<f64>,
}

impl Normalization {
    /// From explicit statistics (every std positive and finite).
    pub fn new(mean: Vec<f64>, std: Vec<f64>) -> Result<Normalization, RnnError> {
        if mean.len() != std.len() {
            return Err(shape_err("Normalization", mean.len(), std.len()));
        }
        for (i, (&m, &s)) in mean.iter().zip(&std).enumerate() {
            if !(m.is_finite() && s > 0.0 && s.is_finite()) {
                return Err(RnnError::NonFinite {
                    what: "normalisation statistics (mean finite, std > 0)",
                    row: 0,
                    col: i,
                });
            }
        }
        Ok(Normalization { mean, std })
    }

    /// The identity (mean 0, std 1) for `n` signals.
    pub fn identity(n: usize) -> Normalization {
        Normalization { mean: vec![0.0; n], std: vec![1.0; n] }
    }

    /// Mean and population standard deviation (as `numpy.std`) of each column of the
    /// row-major `T × n` `data`, which should be the training split only. A constant column
    /// gets std 1 so that it normalises to zero.
    pub fn from_data(data: &[f64], n: usize) -> Result<Normalization, RnnError> {
        if n == 0 || data.is_empty() || !data.len().is_multiple_of(n) {
            return Err(shape_err(
                "Normalization::from_data",
                format!("a non-empty multiple of {n}"),
                data.len(),
            ));
        }
        if let Some(i) = data.iter().position(|v| !v.is_finite()) {
            return Err(RnnError::NonFinite { what: "normalisation data", row: i / n, col: i % n });
        }
        let t = (data.len() / n) as f64;
        let mut mean = vec![0.0; n];
        for row in data.chunks_exact(n) {
            mean.iter_mut().zip(row).for_each(|(m, v)| *m += v);
        }
        mean.iter_mut().for_each(|m| *m /= t);
        let mut var = vec![0.0; n];
        for row in data.chunks_exact(n) {
            for ((s, v), m) in var.iter_mut().zip(row).zip(&mean) {
                *s += (v - m) * (v - m);
            }
        }
        let std = var
            .iter()
            .zip(&mean)
            .map(|(v, m)| {
                let s = (v / t).sqrt();
                if s > 1e-12 * (1.0 + m.abs()) { s } else { 1.0 }
            })
            .collect();
        Ok(Normalization { mean, std })
    }

    /// Number of signals.
    pub fn len(&self) -> usize {
        self.mean.len()
    }

    /// True if there are no signals.
    pub fn is_empty(&self) -> bool {
        self.mean.is_empty()
    }

    /// Means.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// Standard deviations.
    pub fn std(&self) -> &[f64] {
        &self.std
    }

    /// Normalises row-major `T × n` data in place.
    pub fn normalize_in_place(&self, data: &mut [f64]) {
        for row in data.chunks_exact_mut(self.mean.len()) {
            for ((v, m), s) in row.iter_mut().zip(&self.mean).zip(&self.std) {
                *v = (*v - m) / s;
            }
        }
    }

    /// De-normalises row-major `T × n` data in place.
    pub fn denormalize_in_place(&self, data: &mut [f64]) {
        for row in data.chunks_exact_mut(self.mean.len()) {
            for ((v, m), s) in row.iter_mut().zip(&self.mean).zip(&self.std) {
                *v = *v * s + m;
            }
        }
    }
}

/// A [`SequenceModel`] on normalised signals exposed in physical units:
/// `u_n = (u - μ_u) / σ_u`, `y = σ_y ⊙ y_n + μ_y`; the state stays internal. Jacobians:
/// `A` unchanged, `B = B_n diag(1/σ_u)`, `C = diag(σ_y) C_n`, `D = diag(σ_y) D_n diag(1/σ_u)`.
#[derive(Debug, Clone)]
pub struct Scaled<M> {
    inner: M,
    u_norm: Normalization,
    y_norm: Normalization,
}

impl<M: SequenceModel> Scaled<M> {
    /// Wraps `inner`; the statistics must have `n_u` and `n_y` entries.
    pub fn new(
        inner: M,
        u_norm: Normalization,
        y_norm: Normalization,
    ) -> Result<Scaled<M>, RnnError> {
        let d = inner.dims();
        if u_norm.len() != d.n_u {
            return Err(shape_err("Scaled input statistics", d.n_u, u_norm.len()));
        }
        if y_norm.len() != d.n_y {
            return Err(shape_err("Scaled output statistics", d.n_y, y_norm.len()));
        }
        Ok(Scaled { inner, u_norm, y_norm })
    }

    /// The wrapped model.
    pub fn inner(&self) -> &M {
        &self.inner
    }

    /// Input statistics.
    pub fn input_norm(&self) -> &Normalization {
        &self.u_norm
    }

    /// Output statistics.
    pub fn output_norm(&self) -> &Normalization {
        &self.y_norm
    }

    fn split<'s>(&self, u: &[f64], scratch: &'s mut [f64]) -> (&'s [f64], &'s mut [f64]) {
        let n_u = u.len();
        let (un, rest) = scratch.split_at_mut(n_u);
        for (((d, v), m), s) in un.iter_mut().zip(u).zip(&self.u_norm.mean).zip(&self.u_norm.std) {
            *d = (v - m) / s;
        }
        (un, rest)
    }
}

impl<M: SequenceModel> SequenceModel for Scaled<M> {
    fn dims(&self) -> ModelDims {
        self.inner.dims()
    }

    fn scratch_len(&self) -> usize {
        self.inner.dims().n_u + self.inner.scratch_len()
    }

    fn step(&self, x: &[f64], u: &[f64], x_next: &mut [f64], y: &mut [f64], scratch: &mut [f64]) {
        let (un, rest) = self.split(u, scratch);
        self.inner.step(x, un, x_next, y, rest);
        self.y_norm.denormalize_in_place(y);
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
        let (un, rest) = self.split(u, scratch);
        self.inner.step_jacobians(x, un, x_next, y, jac, rest);
        self.y_norm.denormalize_in_place(y);
        let d = self.inner.dims();
        for j in 0..d.n_u {
            let su = self.u_norm.std[j];
            for i in 0..d.n_x {
                jac.b[(i, j)] /= su;
            }
            for i in 0..d.n_y {
                jac.d[(i, j)] *= self.y_norm.std[i] / su;
            }
        }
        for i in 0..d.n_y {
            for j in 0..d.n_x {
                jac.c[(i, j)] *= self.y_norm.std[i];
            }
        }
    }

    fn tangent_scratch_len(&self, width: usize) -> usize {
        let n_u = self.inner.dims().n_u;
        n_u * (1 + width) + self.inner.tangent_scratch_len(width)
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
        tan.check(self.inner.dims());
        let w = tan.width;
        let (un, rest) = self.split(u, scratch);
        let (dun, rest) = rest.split_at_mut(tan.du.len());
        for ((dst, src), s) in
            dun.chunks_exact_mut(w).zip(tan.du.chunks_exact(w)).zip(&self.u_norm.std)
        {
            for (a, b) in dst.iter_mut().zip(src) {
                *a = b / s;
            }
        }
        let inner = Tangents { width: w, dx: tan.dx, du: dun, dx_next: tan.dx_next, dy: tan.dy };
        self.inner.step_tangents(x, un, x_next, y, inner, rest);
        self.y_norm.denormalize_in_place(y);
        for (row, s) in tan.dy.chunks_exact_mut(w).zip(&self.y_norm.std) {
            row.iter_mut().for_each(|v| *v *= s);
        }
    }
}
