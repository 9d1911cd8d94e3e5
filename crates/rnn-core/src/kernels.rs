//! Dense row-major matrix kernels for the tape and the f64 step functions.
//!
//! All kernels accumulate (`c += …`). The tape's matrix products go through faer: a
//! hand-written four-row blocked loop was measured against it on the shapes of training
//! (`cargo bench -p rnn-core --bench main -- matmul_nt`: 1.4 µs vs 1.9 µs for 16×27×9 in
//! isolation) but one whole training epoch of the 54-state GRU was no faster with it
//! (110 ms vs 107 ms, same load), so the simpler faer path is used. The blocked loop stays
//! for that measurement ([`crate::bench_support::matmul_nt`]); the dot-product loop
//! [`gemm_nt_hand`] serves the matrix-vector products of the f64 step functions. Products
//! that faer would be given in many small pieces (see [`matmul_add`]) go to the AVX2/FMA
//! kernels of [`fma`], which give the same bits ([`use_fma`] says which).

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

mod fma;

/// True when a product of this size goes to the kernels of [`fma`]: one that [`matmul_add`]
/// would split, into pieces that faer all hands to `nano-gemm`'s matrix kernels. A piece of
/// one row or one column goes to faer's matrix-vector products and a depth of one to its
/// rank-one update instead, which sum in another order; those products stay with faer.
fn use_fma(m: usize, n: usize, k: usize) -> bool {
    /// Whether every piece of `matmul_add`'s split of an m × n destination is at least 2 × 2
    /// (its two halves differ by at most one, so each level has at most two shapes).
    fn blocks(m: usize, n: usize, k: usize) -> bool {
        if m * n * k <= NANO_GEMM_MAX_MNK {
            return m >= 2 && n >= 2;
        }
        if m >= n {
            let h = m / 2;
            blocks(h, n, k) && (m - h == h || blocks(m - h, n, k))
        } else {
            let h = n / 2;
            blocks(m, h, k) && (n - h == h || blocks(m, n - h, k))
        }
    }
    k >= 2 && m * n * k > NANO_GEMM_MAX_MNK && blocks(m, n, k)
}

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

#[cfg_attr(not(any(test, feature = "bench")), allow(dead_code))] // used by the bench workloads only
#[inline]
fn axpy(y: &mut [f64], alpha: f64, x: &[f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += alpha * xi;
    }
}

/// `c[m×n] += a[m×k] · b[n×k]ᵀ` (the `x Wᵀ` of a PyTorch linear layer), through faer.
pub(crate) fn gemm_nt(c: &mut [f64], a: &[f64], b: &[f64], m: usize, n: usize, k: usize) {
    if use_fma(m, n, k) && fma::gemm_nt(c, a, b, m, n, k) {
        return;
    }
    gemm_nt_faer(c, a, b, m, n, k);
}

/// Dot-product loop of [`gemm_nt`] without a transpose: the right form for a
/// matrix-vector product (`n = 1`) in the f64 step functions.
///
/// Four rows of `a` are taken at once against each row of `b` ([`dot_rows`]): four
/// independent accumulation chains instead of one, each summed exactly as [`dot`] sums it, so
/// the result is the same to the bit.
pub(crate) fn gemm_nt_hand(c: &mut [f64], a: &[f64], b: &[f64], m: usize, n: usize, k: usize) {
    let quads = m / 4;
    for j in 0..n {
        let bj = &b[j * k..(j + 1) * k];
        for q in 0..quads {
            let i = 4 * q;
            let rows = [
                &a[i * k..(i + 1) * k],
                &a[(i + 1) * k..(i + 2) * k],
                &a[(i + 2) * k..(i + 3) * k],
                &a[(i + 3) * k..(i + 4) * k],
            ];
            let d = dot_rows(rows, bj);
            for (r, dr) in d.into_iter().enumerate() {
                c[(i + r) * n + j] += dr;
            }
        }
        for i in 4 * quads..m {
            c[i * n + j] += dot(&a[i * k..(i + 1) * k], bj);
        }
    }
}

/// The dot products of four rows with `b`, each accumulated as [`dot`] does (four partial
/// sums over the stride-4 lanes, combined pairwise, then the tail), interleaved for
/// instruction-level parallelism.
#[inline]
fn dot_rows(a: [&[f64]; 4], b: &[f64]) -> [f64; 4] {
    let n = b.len();
    let a = a.map(|r| &r[..n]);
    let mut acc = [[0.0f64; 4]; 4];
    let chunks = n / 4;
    for q in 0..chunks {
        let i = 4 * q;
        let bq = &b[i..i + 4];
        for (acc_r, a_r) in acc.iter_mut().zip(&a) {
            let aq = &a_r[i..i + 4];
            acc_r[0] += aq[0] * bq[0];
            acc_r[1] += aq[1] * bq[1];
            acc_r[2] += aq[2] * bq[2];
            acc_r[3] += aq[3] * bq[3];
        }
    }
    let mut out = [0.0f64; 4];
    for ((o, acc_r), a_r) in out.iter_mut().zip(&acc).zip(&a) {
        let mut s = (acc_r[0] + acc_r[1]) + (acc_r[2] + acc_r[3]);
        for i in 4 * chunks..n {
            s += a_r[i] * b[i];
        }
        *o = s;
    }
    out
}

/// faer path of [`gemm_nt`].
pub(crate) fn gemm_nt_faer(c: &mut [f64], a: &[f64], b: &[f64], m: usize, n: usize, k: usize) {
    matmul_add(
        MatMut::from_row_major_slice_mut(&mut c[..m * n], m, n),
        MatRef::from_row_major_slice(&a[..m * k], m, k),
        MatRef::from_row_major_slice(&b[..n * k], n, k).transpose(),
    );
}

/// Largest `m·n·k` that faer multiplies with its `nano-gemm` kernels (faer's own threshold).
/// Above it faer calls the assembly kernels of `private-gemm-x86`, which return without a
/// `vzeroupper`: the upper halves of the AVX-512 registers stay dirty, and every legacy-SSE
/// instruction after that (libm's `exp` behind each sigmoid and tanh, this crate's scalar
/// f64 code) runs several times slower until some AVX function clears the state.
const NANO_GEMM_MAX_MNK: usize = 16 * 16 * 16;

/// `dst += lhs · rhs` through faer, split along the larger of m and n until every product is
/// at most [`NANO_GEMM_MAX_MNK`], so that faer always takes its `nano-gemm` path. Splitting
/// rows or columns of `dst` leaves each entry's sum over k to one kernel call; a product at
/// or below the threshold is a single unchanged faer call.
fn matmul_add(dst: MatMut<'_, f64>, lhs: MatRef<'_, f64>, rhs: MatRef<'_, f64>) {
    let (m, n, k) = (dst.nrows(), dst.ncols(), lhs.ncols());
    if m * n * k <= NANO_GEMM_MAX_MNK || m * n == 1 {
        matmul(dst, Accum::Add, lhs, rhs, 1.0, Par::Seq);
    } else if m >= n {
        let h = m / 2;
        let (top, bottom) = dst.split_at_row_mut(h);
        let (l_top, l_bottom) = lhs.split_at_row(h);
        matmul_add(top, l_top, rhs);
        matmul_add(bottom, l_bottom, rhs);
    } else {
        let h = n / 2;
        let (left, right) = dst.split_at_col_mut(h);
        let (r_left, r_right) = rhs.split_at_col(h);
        matmul_add(left, lhs, r_left);
        matmul_add(right, lhs, r_right);
    }
}

/// `c[m×n] += a[m×k] · b[k×n]`, hand loop: four rows of `c` at a time, inner loop along a
/// row of `b` (contiguous, vectorised), so each row of `b` is loaded once per four rows.
#[cfg_attr(not(any(test, feature = "bench")), allow(dead_code))] // used by the bench workloads only
pub(crate) fn gemm_nn_hand(c: &mut [f64], a: &[f64], b: &[f64], m: usize, n: usize, k: usize) {
    let (c, a, b) = (&mut c[..m * n], &a[..m * k], &b[..k * n]);
    let mut blocks = c.chunks_exact_mut(4 * n);
    let mut i = 0;
    for block in &mut blocks {
        let (c0, rest) = block.split_at_mut(n);
        let (c1, rest) = rest.split_at_mut(n);
        let (c2, c3) = rest.split_at_mut(n);
        let (a0, a1, a2, a3) =
            (&a[i * k..], &a[(i + 1) * k..], &a[(i + 2) * k..], &a[(i + 3) * k..]);
        let (c0, c1, c2, c3) = (&mut c0[..n], &mut c1[..n], &mut c2[..n], &mut c3[..n]);
        for (p, br) in b.chunks_exact(n).enumerate() {
            let (s0, s1, s2, s3) = (a0[p], a1[p], a2[p], a3[p]);
            let br = &br[..n];
            for j in 0..n {
                let bv = br[j];
                c0[j] += s0 * bv;
                c1[j] += s1 * bv;
                c2[j] += s2 * bv;
                c3[j] += s3 * bv;
            }
        }
        i += 4;
    }
    for cr in blocks.into_remainder().chunks_exact_mut(n) {
        let ar = &a[i * k..(i + 1) * k];
        for (&s, br) in ar.iter().zip(b.chunks_exact(n)) {
            axpy(cr, s, br);
        }
        i += 1;
    }
}

/// For a product `a · b` that [`use_fma`] leaves to faer but [`matmul_add`] splits: which
/// entries faer sums in the destination itself, or `None` if a piece of the split is a
/// single entry. The pieces of one row (1 × c, c ≥ 2) go to faer's column-major
/// matrix-vector product (of the transposed problem), which runs each entry's chain in the
/// destination, `c = fma(a, b, c)` over the depth; the other pieces go to `nano-gemm`, which
/// sums from −0 and adds the sum to the destination. `None` as well for a product of one
/// column (`n = 1`), which faer sums by dot products. [`fma::gemm_nn_direct`] runs both.
fn nn_direct_entries(m: usize, n: usize, k: usize) -> Option<Vec<bool>> {
    /// Marks the pieces of the split of the block at (r0, c0) of size rows × cols.
    fn mark(
        (rows, cols, k): (usize, usize, usize),
        (r0, c0, n): (usize, usize, usize),
        direct: &mut [bool],
    ) -> bool {
        if rows * cols * k <= NANO_GEMM_MAX_MNK || rows * cols == 1 {
            if rows * cols == 1 {
                return false;
            }
            if rows == 1 {
                direct[r0 * n + c0..r0 * n + c0 + cols].fill(true);
            }
            return true;
        }
        if rows >= cols {
            let h = rows / 2;
            mark((h, cols, k), (r0, c0, n), direct)
                && mark((rows - h, cols, k), (r0 + h, c0, n), direct)
        } else {
            let h = cols / 2;
            mark((rows, h, k), (r0, c0, n), direct)
                && mark((rows, cols - h, k), (r0, c0 + h, n), direct)
        }
    }
    // A product of one column is faer's row-major matrix-vector product (dot products, summed
    // in another order), whole or in pieces.
    if k < 2 || n < 2 || m * n * k <= NANO_GEMM_MAX_MNK {
        return None;
    }
    let mut direct = vec![false; m * n];
    mark((m, n, k), (0, 0, n), &mut direct).then_some(direct)
}

/// `c[m×n] += a[m×k] · b[k×n]`.
pub(crate) fn gemm_nn(c: &mut [f64], a: &[f64], b: &[f64], m: usize, n: usize, k: usize) {
    if use_fma(m, n, k) {
        if fma::gemm_nn(c, a, b, m, n, k) {
            return;
        }
    } else if let Some(direct) = nn_direct_entries(m, n, k)
        && fma::gemm_nn_direct(c, a, b, (m, n, k), &direct)
    {
        return;
    }
    matmul_add(
        MatMut::from_row_major_slice_mut(&mut c[..m * n], m, n),
        MatRef::from_row_major_slice(&a[..m * k], m, k),
        MatRef::from_row_major_slice(&b[..k * n], k, n),
    );
}

/// `c[m×n] += a[k×m]ᵀ · b[k×n]` (weight gradients `dYᵀ X`), through faer.
pub(crate) fn gemm_tn(c: &mut [f64], a: &[f64], b: &[f64], m: usize, n: usize, k: usize) {
    if use_fma(m, n, k) && fma::gemm_tn(c, a, b, m, n, k) {
        return;
    }
    matmul_add(
        MatMut::from_row_major_slice_mut(&mut c[..m * n], m, n),
        MatRef::from_row_major_slice(&a[..k * m], k, m).transpose(),
        MatRef::from_row_major_slice(&b[..k * n], k, n),
    );
}

/// Adds the column sums of `a[m×n]` to `c[n]`.
pub(crate) fn add_colsum(c: &mut [f64], a: &[f64], m: usize, n: usize) {
    for i in 0..m {
        for (cj, aj) in c[..n].iter_mut().zip(&a[i * n..(i + 1) * n]) {
            *cj += aj;
        }
    }
}

/// `tanh x = 1 - 2 / (e^{2x} + 1)`: through `exp`, which is several times cheaper than libm's
/// `tanh` (an `expm1` inside); the absolute error stays at the level of f64 rounding
/// (~1e-16), which is what the golden tests against PyTorch check.
#[inline]
pub(crate) fn tanh(x: f64) -> f64 {
    if x.abs() > 20.0 {
        return x.signum();
    }
    1.0 - 2.0 / ((2.0 * x).exp() + 1.0)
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
