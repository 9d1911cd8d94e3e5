//! Dense row-major matrix kernels for the tape and the f64 step functions.
//!
//! All kernels accumulate (`c += …`). The shapes met in training are tiny (batch 16, widths
//! 3..27, gate blocks up to 108 rows), where a call into faer's general matmul costs more in
//! dispatch than the arithmetic itself. Each kernel therefore uses a hand-written loop below
//! [`FAER_MIN_MACS`] multiply-adds and faer above it. The threshold comes from
//! `cargo bench -p rnn-core -- matmul` (see `benches/main.rs` and the crate doc for the
//! measured numbers).

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

/// Multiply-add count from which faer is used instead of the hand loop.
pub(crate) const FAER_MIN_MACS: usize = 1 << 16;

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let chunks = n / 4;
    for q in 0..chunks {
        let i = 4 * q;
        acc[0] += a[i] * b[i];
        acc[1] += a[i + 1] * b[i + 1];
        acc[2] += a[i + 2] * b[i + 2];
        acc[3] += a[i + 3] * b[i + 3];
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for i in 4 * chunks..n {
        s += a[i] * b[i];
    }
    s
}

#[inline]
fn axpy(y: &mut [f64], alpha: f64, x: &[f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += alpha * xi;
    }
}

/// `c[m×n] += a[m×k] · b[n×k]ᵀ` (the `x Wᵀ` of a PyTorch linear layer).
pub(crate) fn gemm_nt(c: &mut [f64], a: &[f64], b: &[f64], m: usize, n: usize, k: usize) {
    debug_assert!(c.len() >= m * n && a.len() >= m * k && b.len() >= n * k);
    if m * n * k >= FAER_MIN_MACS {
        gemm_nt_faer(c, a, b, m, n, k);
        return;
    }
    gemm_nt_hand(c, a, b, m, n, k);
}

/// Hand loop of [`gemm_nt`].
pub(crate) fn gemm_nt_hand(c: &mut [f64], a: &[f64], b: &[f64], m: usize, n: usize, k: usize) {
    for i in 0..m {
        let ar = &a[i * k..(i + 1) * k];
        let cr = &mut c[i * n..(i + 1) * n];
        for (j, cj) in cr.iter_mut().enumerate() {
            *cj += dot(ar, &b[j * k..(j + 1) * k]);
        }
    }
}

/// faer path of [`gemm_nt`].
pub(crate) fn gemm_nt_faer(c: &mut [f64], a: &[f64], b: &[f64], m: usize, n: usize, k: usize) {
    matmul(
        MatMut::from_row_major_slice_mut(&mut c[..m * n], m, n),
        Accum::Add,
        MatRef::from_row_major_slice(&a[..m * k], m, k),
        MatRef::from_row_major_slice(&b[..n * k], n, k).transpose(),
        1.0,
        Par::Seq,
    );
}

/// `c[m×n] += a[m×k] · b[k×n]`.
pub(crate) fn gemm_nn(c: &mut [f64], a: &[f64], b: &[f64], m: usize, n: usize, k: usize) {
    debug_assert!(c.len() >= m * n && a.len() >= m * k && b.len() >= k * n);
    if m * n * k >= FAER_MIN_MACS {
        matmul(
            MatMut::from_row_major_slice_mut(&mut c[..m * n], m, n),
            Accum::Add,
            MatRef::from_row_major_slice(&a[..m * k], m, k),
            MatRef::from_row_major_slice(&b[..k * n], k, n),
            1.0,
            Par::Seq,
        );
        return;
    }
    for i in 0..m {
        let cr = &mut c[i * n..(i + 1) * n];
        for p in 0..k {
            let s = a[i * k + p];
            if s != 0.0 {
                axpy(cr, s, &b[p * n..(p + 1) * n]);
            }
        }
    }
}

/// `c[m×n] += a[k×m]ᵀ · b[k×n]` (weight gradients `dYᵀ X`).
pub(crate) fn gemm_tn(c: &mut [f64], a: &[f64], b: &[f64], m: usize, n: usize, k: usize) {
    debug_assert!(c.len() >= m * n && a.len() >= k * m && b.len() >= k * n);
    if m * n * k >= FAER_MIN_MACS {
        matmul(
            MatMut::from_row_major_slice_mut(&mut c[..m * n], m, n),
            Accum::Add,
            MatRef::from_row_major_slice(&a[..k * m], k, m).transpose(),
            MatRef::from_row_major_slice(&b[..k * n], k, n),
            1.0,
            Par::Seq,
        );
        return;
    }
    for p in 0..k {
        let ar = &a[p * m..(p + 1) * m];
        let br = &b[p * n..(p + 1) * n];
        for (i, &s) in ar.iter().enumerate() {
            if s != 0.0 {
                axpy(&mut c[i * n..(i + 1) * n], s, br);
            }
        }
    }
}

/// Adds the column sums of `a[m×n]` to `c[n]`.
pub(crate) fn add_colsum(c: &mut [f64], a: &[f64], m: usize, n: usize) {
    for i in 0..m {
        for (cj, aj) in c[..n].iter_mut().zip(&a[i * n..(i + 1) * n]) {
            *cj += aj;
        }
    }
}

/// Logistic sigmoid `1 / (1 + e^{-x})`, overflow-safe.
#[inline]
pub(crate) fn sigmoid(x: f64) -> f64 {
    if x >= 0.0 {
        1.0 / (1.0 + (-x).exp())
    } else {
        let e = x.exp();
        e / (1.0 + e)
    }
}
