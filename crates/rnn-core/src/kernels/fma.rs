//! AVX2/FMA kernels for the tape's large matrix products, the same to the bit as faer's
//! `nano-gemm` path.
//!
//! [`super::matmul_add`] keeps faer on its `nano-gemm` kernels by splitting a product until
//! m·n·k ≤ 16³. With k in the hundreds (a wide GRU's `x Wᵀ`, the return sub-network of a
//! network of many loads) that leaves products of a few entries per call, and the call
//! overhead and the packing of the operands dominate. `nano-gemm` sums each entry as a fused
//! multiply-add chain over the depth in ascending order and adds it to the destination
//! (`c = fma(1, acc, c)`): for `a · b` and `aᵀ · b` in one chain, for `a · bᵀ`, where it packs
//! `b`, one chain per block of 64 depths, added in turn. Splitting along m and n does not
//! change that. The kernels here sum every entry in exactly that way, the chains starting
//! from −0 (the additive identity, so that a chain of zero products keeps its sign), several
//! entries per register and whole rows per call. A test compares them bit for bit with the
//! faer path on every form and on shapes with remainders, several depth blocks and signed
//! zeros; [`super::use_fma`] leaves to faer the products it sums another way. One family of
//! those, `a · b` split into pieces of one row (faer's matrix-vector product, whose chains run
//! in the destination) and others, has its own kernel, [`gemm_nn_direct`], tested the same way.
//!
//! They run on x86-64 with AVX2 and FMA (`pulp::x86::V3`); elsewhere the callers keep
//! [`super::matmul_add`].

use pulp::{Simd, WithSimd};

/// Entries per register.
const LANES: usize = 4;

/// Which operands are transposed.
#[derive(Clone, Copy)]
enum Form {
    /// `c[m×n] += a[m×k] · b[k×n]`, the chains of the entries marked in `direct` run in the
    /// destination itself.
    Nn,
    /// `c[m×n] += a[k×m]ᵀ · b[k×n]`.
    Tn,
    /// `c[m×n] += a[m×k] · b[n×k]ᵀ`.
    Nt,
}

/// One product `c += op(a) · op(b)`: `c` is m × n, k the depth.
struct Product<'a> {
    form: Form,
    c: &'a mut [f64],
    a: &'a [f64],
    b: &'a [f64],
    m: usize,
    n: usize,
    k: usize,
    /// For [`Form::Nn`]: `m × n` flags, true where the entry's chain starts from the
    /// destination's value, or empty (nowhere).
    direct: &'a [bool],
}

/// `c[m×n] += a[m×k] · b[k×n]`; `false` if the machine lacks AVX2/FMA (nothing written).
pub(super) fn gemm_nn(c: &mut [f64], a: &[f64], b: &[f64], m: usize, n: usize, k: usize) -> bool {
    run(Product { form: Form::Nn, c, a, b, m, n, k, direct: &[] })
}

/// `c[m×n] += a[m×k] · b[k×n]`, each entry one fused multiply-add chain over the depth in
/// ascending order: where `direct` (`m × n`, row-major) is true the chain starts from the
/// entry's value (`c = fma(a, b, c)` at every depth), elsewhere from −0 and the destination is
/// added at the end. `false` if the machine lacks AVX2/FMA.
pub(super) fn gemm_nn_direct(
    c: &mut [f64],
    a: &[f64],
    b: &[f64],
    (m, n, k): (usize, usize, usize),
    direct: &[bool],
) -> bool {
    assert_eq!(direct.len(), m * n, "one flag per entry");
    run(Product { form: Form::Nn, c, a, b, m, n, k, direct })
}

/// `c[m×n] += a[k×m]ᵀ · b[k×n]`; `false` if the machine lacks AVX2/FMA.
pub(super) fn gemm_tn(c: &mut [f64], a: &[f64], b: &[f64], m: usize, n: usize, k: usize) -> bool {
    run(Product { form: Form::Tn, c, a, b, m, n, k, direct: &[] })
}

/// `c[m×n] += a[m×k] · b[n×k]ᵀ`; `false` if the machine lacks AVX2/FMA.
pub(super) fn gemm_nt(c: &mut [f64], a: &[f64], b: &[f64], m: usize, n: usize, k: usize) -> bool {
    run(Product { form: Form::Nt, c, a, b, m, n, k, direct: &[] })
}

#[cfg(target_arch = "x86_64")]
fn run(op: Product<'_>) -> bool {
    match pulp::x86::V3::try_new() {
        Some(simd) => {
            Simd::vectorize(simd, op);
            true
        }
        None => false,
    }
}

#[cfg(not(target_arch = "x86_64"))]
fn run(_op: Product<'_>) -> bool {
    false
}

impl WithSimd for Product<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) {
        assert_eq!(S::F64_LANES, LANES, "four f64 lanes (AVX2)");
        let Product { form, c, a, b, m, n, k, direct } = self;
        match form {
            Form::Nn => nn(simd, c, a, b, (m, n, k), direct),
            Form::Tn => tn(simd, c, a, b, m, n, k),
            Form::Nt => nt(simd, c, a, b, m, n, k),
        }
    }
}

/// Entry (i, j) = Σ_p a[i, p] b[p, j]: blocks of up to four rows of `c` by two registers of
/// columns, so each register loaded from `b` serves four rows; a column remainder by partial
/// loads (zero lanes, never stored). Each chain starts from −0, or from the entry's value
/// where `direct` (empty: nowhere) says so.
#[inline(always)]
fn nn<S: Simd>(
    simd: S,
    c: &mut [f64],
    a: &[f64],
    b: &[f64],
    (m, n, k): (usize, usize, usize),
    direct: &[bool],
) {
    for i0 in (0..m).step_by(4) {
        let rows = (m - i0).min(4);
        for j in (0..n).step_by(2 * LANES) {
            let w = (n - j).min(2 * LANES);
            // The chains' starting values, lane by lane.
            let mut acc = [[simd.splat_f64s(-0.0); 2]; 4];
            for (r, acc_r) in acc.iter_mut().enumerate().take(rows) {
                let row = (i0 + r) * n + j;
                let mut lanes = [-0.0; 2 * LANES];
                for (l, v) in lanes.iter_mut().enumerate().take(w) {
                    if direct.get(row + l) == Some(&true) {
                        *v = c[row + l];
                    }
                }
                let (lo, hi) = lanes.split_at(LANES);
                *acc_r = [S::as_simd_f64s(lo).0[0], S::as_simd_f64s(hi).0[0]];
            }
            if rows == 4 && w == 2 * LANES {
                // A whole block: fixed bounds keep the accumulators in registers.
                for p in 0..k {
                    let (v0, v1) = load_pair(simd, &b[p * n + j..p * n + j + w]);
                    for (r, acc_r) in acc.iter_mut().enumerate() {
                        let s = simd.splat_f64s(a[(i0 + r) * k + p]);
                        acc_r[0] = simd.mul_add_e_f64s(s, v0, acc_r[0]);
                        acc_r[1] = simd.mul_add_e_f64s(s, v1, acc_r[1]);
                    }
                }
            } else {
                for p in 0..k {
                    let (v0, v1) = load_pair(simd, &b[p * n + j..p * n + j + w]);
                    for (r, acc_r) in acc.iter_mut().enumerate().take(rows) {
                        let s = simd.splat_f64s(a[(i0 + r) * k + p]);
                        acc_r[0] = simd.mul_add_e_f64s(s, v0, acc_r[0]);
                        acc_r[1] = simd.mul_add_e_f64s(s, v1, acc_r[1]);
                    }
                }
            }
            for (r, acc_r) in acc.iter().enumerate().take(rows) {
                let row = (i0 + r) * n + j;
                let mut lanes = [0.0; 2 * LANES];
                let (lo, hi) = lanes.split_at_mut(LANES);
                S::as_mut_simd_f64s(lo).0[0] = acc_r[0];
                S::as_mut_simd_f64s(hi).0[0] = acc_r[1];
                for (l, &v) in lanes.iter().enumerate().take(w) {
                    c[row + l] =
                        if direct.get(row + l) == Some(&true) { v } else { v + c[row + l] };
                }
            }
        }
    }
}

/// Entry (i, j) = Σ_p a[p, i] b[p, j]: per row i of `c`, two registers of columns at a time
/// (the depth, a batch size, is short).
#[inline(always)]
fn tn<S: Simd>(simd: S, c: &mut [f64], a: &[f64], b: &[f64], m: usize, n: usize, k: usize) {
    let start = simd.splat_f64s(-0.0);
    for i in 0..m {
        for j in (0..n).step_by(2 * LANES) {
            let w = (n - j).min(2 * LANES);
            let mut acc = [start; 2];
            for p in 0..k {
                let (v0, v1) = load_pair(simd, &b[p * n + j..p * n + j + w]);
                let s = simd.splat_f64s(a[p * m + i]);
                acc[0] = simd.mul_add_e_f64s(s, v0, acc[0]);
                acc[1] = simd.mul_add_e_f64s(s, v1, acc[1]);
            }
            add_into(simd, &mut c[i * n + j..i * n + j + w], &acc);
        }
    }
}

/// Entry (i, j) = Σ_p a[i, p] b[j, p]: the lanes run over four rows of `a`, whose columns
/// are gathered into registers once per block of [`DEPTH_BLOCK`] depths, and eight columns j
/// share each such register. Each depth block is one chain, added to the destination in turn.
#[inline(always)]
fn nt<S: Simd>(simd: S, c: &mut [f64], a: &[f64], b: &[f64], m: usize, n: usize, k: usize) {
    const COLS: usize = 8;
    let zero = simd.splat_f64s(0.0);
    let start = simd.splat_f64s(-0.0);
    let mut cols = [zero; DEPTH_BLOCK];
    for i0 in (0..m).step_by(LANES) {
        let rows = (m - i0).min(LANES);
        for p0 in (0..k).step_by(DEPTH_BLOCK) {
            let depth = (k - p0).min(DEPTH_BLOCK);
            for (dp, col) in cols.iter_mut().enumerate().take(depth) {
                let mut lanes = [0.0; LANES];
                for (r, v) in lanes.iter_mut().enumerate().take(rows) {
                    *v = a[(i0 + r) * k + p0 + dp];
                }
                *col = S::as_simd_f64s(&lanes).0[0];
            }
            for j in (0..n).step_by(COLS) {
                let w = (n - j).min(COLS);
                let mut acc = [start; COLS];
                if w == COLS {
                    // A whole block: fixed bounds keep the accumulators in registers.
                    let b_rows: [&[f64]; COLS] = std::array::from_fn(|r| {
                        let at = (j + r) * k + p0;
                        &b[at..at + depth]
                    });
                    for (dp, &ap) in cols[..depth].iter().enumerate() {
                        for (acc_r, b_row) in acc.iter_mut().zip(&b_rows) {
                            let s = simd.splat_f64s(b_row[dp]);
                            *acc_r = simd.mul_add_e_f64s(ap, s, *acc_r);
                        }
                    }
                } else {
                    for (dp, &ap) in cols.iter().enumerate().take(depth) {
                        for (r, acc_r) in acc.iter_mut().enumerate().take(w) {
                            let s = simd.splat_f64s(b[(j + r) * k + p0 + dp]);
                            *acc_r = simd.mul_add_e_f64s(ap, s, *acc_r);
                        }
                    }
                }
                // c = acc + c for the four rows of each column j + r.
                for (r, acc_r) in acc.iter().enumerate().take(w) {
                    let mut lanes = [0.0; LANES];
                    for (l, v) in lanes.iter_mut().enumerate().take(rows) {
                        *v = c[(i0 + l) * n + j + r];
                    }
                    let sum = simd.add_f64s(*acc_r, S::as_simd_f64s(&lanes).0[0]);
                    S::as_mut_simd_f64s(&mut lanes).0[0] = sum;
                    for (l, &v) in lanes.iter().enumerate().take(rows) {
                        c[(i0 + l) * n + j + r] = v;
                    }
                }
            }
        }
    }
}

/// The depth block of `nano-gemm`'s packed path (its `K_BS`).
const DEPTH_BLOCK: usize = 64;

/// A register from up to [`LANES`] values (zeros in the missing lanes).
#[inline(always)]
fn load<S: Simd>(simd: S, x: &[f64]) -> S::f64s {
    if x.len() == LANES {
        let (v, _) = S::as_simd_f64s(x);
        v[0]
    } else {
        simd.partial_load_f64s(x)
    }
}

/// Two registers from up to 2 × [`LANES`] values.
#[inline(always)]
fn load_pair<S: Simd>(simd: S, x: &[f64]) -> (S::f64s, S::f64s) {
    let (lo, hi) = x.split_at(x.len().min(LANES));
    let v1 = if hi.is_empty() { simd.splat_f64s(0.0) } else { load(simd, hi) };
    (load(simd, lo), v1)
}

/// `row += acc`, the two registers of `acc` laid end to end over `row` (at most 2 × LANES).
#[inline(always)]
fn add_into<S: Simd>(simd: S, row: &mut [f64], acc: &[S::f64s; 2]) {
    let (lo, hi) = row.split_at_mut(row.len().min(LANES));
    for (part, &v) in [lo, hi].into_iter().zip(acc) {
        if !part.is_empty() {
            let sum = simd.add_f64s(load(simd, part), v);
            if part.len() == LANES {
                S::as_mut_simd_f64s(part).0[0] = sum;
            } else {
                simd.partial_store_f64s(part, sum);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use faer::{MatMut, MatRef};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Values over many magnitudes and both signs, with exact and signed zeros.
    fn values(len: usize, rng: &mut ChaCha8Rng) -> Vec<f64> {
        (0..len)
            .map(|_| match rng.random_range(0..10) {
                0..=2 => 0.0,
                3 | 4 => -0.0,
                _ => rng.random_range(-1.0..1.0) * 10f64.powi(rng.random_range(-8..8)),
            })
            .collect()
    }

    /// Every form gives the same bits as the faer path it replaces
    /// ([`super::super::matmul_add`]), on every shape it is used for.
    #[test]
    fn fma_kernels_match_the_faer_path_bitwise() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        // Shapes with row, column and depth remainders, several depth blocks, a short
        // depth, and the shapes of a wide GRU's training step (batch 4, 3 × 424 gates).
        let shapes = [
            (4, 48, 300),
            (5, 13, 97),
            (3, 9, 257),
            (16, 33, 70),
            (300, 37, 4),
            (7, 11, 64),
            (6, 10, 65),
            (3, 6, 129),
            (4, 1272, 151),
            (4, 1272, 424),
            (4, 424, 1272),
            (1272, 151, 4),
        ];
        for (m, n, k) in shapes {
            if !super::super::use_fma(m, n, k) {
                continue;
            }
            for form in ["nn", "tn", "nt"] {
                let a = values(m * k, &mut rng);
                let b = values(n * k, &mut rng);
                let c0 = values(m * n, &mut rng);
                let (mut want, mut got) = (c0.clone(), c0.clone());
                let dst = MatMut::from_row_major_slice_mut(&mut want, m, n);
                let ran = match form {
                    "nn" => {
                        super::super::matmul_add(
                            dst,
                            MatRef::from_row_major_slice(&a, m, k),
                            MatRef::from_row_major_slice(&b, k, n),
                        );
                        super::gemm_nn(&mut got, &a, &b, m, n, k)
                    }
                    "tn" => {
                        super::super::matmul_add(
                            dst,
                            MatRef::from_row_major_slice(&a, k, m).transpose(),
                            MatRef::from_row_major_slice(&b, k, n),
                        );
                        super::gemm_tn(&mut got, &a, &b, m, n, k)
                    }
                    _ => {
                        super::super::matmul_add(
                            dst,
                            MatRef::from_row_major_slice(&a, m, k),
                            MatRef::from_row_major_slice(&b, n, k).transpose(),
                        );
                        super::gemm_nt(&mut got, &a, &b, m, n, k)
                    }
                };
                if !ran {
                    assert_eq!(got, c0, "nothing written without AVX2/FMA");
                    continue;
                }
                for (idx, (g, w)) in got.iter().zip(&want).enumerate() {
                    assert_eq!(
                        g.to_bits(),
                        w.to_bits(),
                        "{form} {m}x{n}x{k}: entry {idx}: {g:e} against {w:e}"
                    );
                }
            }
        }
    }

    /// The products [`super::super::use_fma`] leaves to faer whose split has pieces of one
    /// row (faer's matrix-vector path) or one column, as the backward `dY · W` of a GRU of
    /// more than 341 units: [`super::gemm_nn_direct`] gives faer's bits.
    #[test]
    fn direct_chains_match_the_faer_path_bitwise() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let shapes = [
            (4, 424, 1272),
            (4, 151, 1272),
            (3, 424, 1272),
            (16, 37, 1300),
            (2, 9, 2100),
            (1, 424, 1272),
            (5, 6, 4000),
        ];
        assert!(super::super::nn_direct_entries(4000, 1, 7).is_none(), "one column");
        assert!(super::super::nn_direct_entries(1, 1, 9000).is_none(), "one entry");
        assert!(super::super::nn_direct_entries(4, 8, 100).is_none(), "below the split");
        let mut ran_any = false;
        for (m, n, k) in shapes {
            assert!(!super::super::use_fma(m, n, k), "{m}x{n}x{k} stays with faer");
            let Some(direct) = super::super::nn_direct_entries(m, n, k) else {
                continue;
            };
            let a = values(m * k, &mut rng);
            let b = values(n * k, &mut rng);
            let c0 = values(m * n, &mut rng);
            let (mut want, mut got) = (c0.clone(), c0.clone());
            super::super::matmul_add(
                MatMut::from_row_major_slice_mut(&mut want, m, n),
                MatRef::from_row_major_slice(&a, m, k),
                MatRef::from_row_major_slice(&b, k, n),
            );
            if !super::gemm_nn_direct(&mut got, &a, &b, (m, n, k), &direct) {
                assert_eq!(got, c0, "nothing written without AVX2/FMA");
                continue;
            }
            ran_any = true;
            for (idx, (g, w)) in got.iter().zip(&want).enumerate() {
                assert_eq!(
                    g.to_bits(),
                    w.to_bits(),
                    "{m}x{n}x{k}: entry {idx} (direct {}): {g:e} against {w:e}",
                    direct[idx]
                );
            }
        }
        #[cfg(target_arch = "x86_64")]
        assert!(
            ran_any || pulp::x86::V3::try_new().is_none(),
            "the shapes of a wide GRU take the kernel"
        );
        let _ = ran_any;
    }

    /// Products whose split has a one-row or one-column piece, or a depth of one, stay with
    /// faer; the training shapes do not.
    #[test]
    fn products_faer_sums_another_way_stay_with_faer() {
        use super::super::use_fma;
        assert!(!use_fma(1, 7, 700), "one row");
        assert!(!use_fma(9, 1, 700), "one column");
        assert!(!use_fma(2, 2, 3000), "pieces of one entry");
        assert!(!use_fma(5000, 3, 1), "depth one");
        assert!(!use_fma(4, 4, 16), "below the split");
        assert!(use_fma(4, 1272, 424) && use_fma(1272, 151, 4));
    }
}
