//! Unit tests across modules: step Jacobians and whole-sequence gradients against finite
//! differences, the physical-units wrapper, metrics, optimizers, `model.json`.
//!
//! Finite differences are central, `(f(v + h) - f(v - h)) / 2h` with `h = 1e-6`: the
//! truncation error is `O(h²)` and the rounding error `O(ε/h) ≈ 1e-10`, so agreement to
//! `1e-6 (1 + |J|)` checks the analytic derivatives.

use faer::Mat;
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;

fn random(n: usize, rng: &mut ChaCha8Rng, scale: f64) -> Vec<f64> {
    (0..n).map(|_| scale * rng.random_range(-1.0..1.0)).collect()
}

/// Central-difference Jacobians of `model.step` at (x, u), `h = 1e-6` (module doc).
pub(crate) fn fd_jacobians(model: &dyn SequenceModel, x: &[f64], u: &[f64]) -> StepJacobians {
    StepJacobians::central_difference(model, x, u, 1e-6)
}

#[track_caller]
fn assert_close(name: &str, a: &Mat<f64>, b: &Mat<f64>, tol: f64) {
    assert_eq!((a.nrows(), a.ncols()), (b.nrows(), b.ncols()), "{name} shape");
    for i in 0..a.nrows() {
        for j in 0..a.ncols() {
            let (x, y) = (a[(i, j)], b[(i, j)]);
            assert!(
                (x - y).abs() <= tol * (1.0 + x.abs()),
                "{name}[{i},{j}]: analytic {x}, fd {y}"
            );
        }
    }
}

#[track_caller]
fn check_jacobians(model: &dyn SequenceModel, seed: u64, x_scale: f64, u_scale: f64) {
    let d = model.dims();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let x = random(d.n_x, &mut rng, x_scale);
    let u = random(d.n_u, &mut rng, u_scale);
    let mut jac = StepJacobians::zeros(d);
    let mut scratch = vec![0.0; model.scratch_len()];
    let (mut xn, mut y) = (vec![0.0; d.n_x], vec![0.0; d.n_y]);
    model.step_jacobians(&x, &u, &mut xn, &mut y, &mut jac, &mut scratch);
    let (mut xn2, mut y2) = (vec![0.0; d.n_x], vec![0.0; d.n_y]);
    model.step(&x, &u, &mut xn2, &mut y2, &mut scratch);
    assert_eq!(xn, xn2, "step_jacobians and step disagree on x_next");
    assert_eq!(y, y2, "step_jacobians and step disagree on y");
    let fd = fd_jacobians(model, &x, &u);
    assert_close("A", &jac.a, &fd.a, 1e-6);
    assert_close("B", &jac.b, &fd.b, 1e-6);
    assert_close("C", &jac.c, &fd.c, 1e-6);
    assert_close("D", &jac.d, &fd.d, 1e-6);
    check_tangents(model, seed);
}

/// `step_tangents` along random directions (three, one of them zero in u) against the dense
/// Jacobians.
#[track_caller]
pub(crate) fn check_tangents(model: &dyn SequenceModel, seed: u64) {
    let d = model.dims();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7a);
    let (x, u) = (random(d.n_x, &mut rng, 0.8), random(d.n_u, &mut rng, 1.0));
    let w = 3;
    let dx = random(d.n_x * w, &mut rng, 1.0);
    let mut du = random(d.n_u * w, &mut rng, 1.0);
    du.chunks_exact_mut(w).for_each(|r| r[0] = 0.0);
    let err = tangent_mismatch(model, &x, &u, w, &dx, &du);
    assert!(err < 1e-12, "step_tangents against the Jacobians: {err:e}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(10))]

    /// Analytic A, B, C, D of stacked GRU/LSTM models of random sizes match finite differences.
    #[test]
    fn stacked_jacobians_match_fd(lstm in any::<bool>(), n_u in 1usize..4, hidden in 1usize..5,
                                  layers in 1usize..4, n_y in 1usize..4, seed in any::<u64>()) {
        let kind = if lstm { CellKind::Lstm } else { CellKind::Gru };
        let model = StackedRnn::new(kind, StackedDims { n_u, hidden, layers, n_y }, seed).unwrap();
        check_jacobians(&model, seed, 1.0, 1.0);
    }

    /// Whole-sequence gradients (loss over a batch of windows with washout) w.r.t. every
    /// parameter of a stacked GRU/LSTM match finite differences of the loss.
    #[test]
    fn sequence_gradients_match_fd(lstm in any::<bool>(), layers in 1usize..3, seed in any::<u64>()) {
        let kind = if lstm { CellKind::Lstm } else { CellKind::Gru };
        let dims = StackedDims { n_u: 2, hidden: 3, layers, n_y: 2 };
        let mut model = StackedRnn::new(kind, dims, seed).unwrap();
        let (bsz, t, wash) = (2, 6, 2);
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 1);
        let u = random(t * bsz * 2, &mut rng, 1.0);
        let target = random((t - wash) * bsz * 2, &mut rng, 1.0);
        let loss_of = |m: &StackedRnn, tape: &mut Tape| {
            tape.begin(m.params());
            let mut outs = Vec::new();
            m.forward_window(tape, &WindowInputs::new(&u, bsz, t, 2).unwrap(), &mut outs).unwrap();
            tape.mse(&outs[wash..], &target, None).unwrap()
        };
        let mut tape = Tape::new();
        let l = loss_of(&model, &mut tape);
        tape.backward(l).unwrap();
        let g = tape.param_grads().to_vec();
        let h = 1e-6;
        for (i, &gi) in g.iter().enumerate() {
            let v0 = model.params().values()[i];
            model.params_mut().values_mut()[i] = v0 + h;
            let lp = { let l = loss_of(&model, &mut tape); tape.value(l)[0] };
            model.params_mut().values_mut()[i] = v0 - h;
            let lm = { let l = loss_of(&model, &mut tape); tape.value(l)[0] };
            model.params_mut().values_mut()[i] = v0;
            let fd = (lp - lm) / (2.0 * h);
            prop_assert!((fd - gi).abs() <= 1e-6 * (1.0 + gi.abs()), "param {i}: tape {gi}, fd {fd}");
        }
    }
}

/// Jacobians of the standard models at the benchmark sizes (n_x = 30 and 54).
#[test]
fn jacobians_at_bench_sizes() {
    for hidden in [5, 9] {
        let model =
            StackedRnn::new(CellKind::Gru, StackedDims { n_u: 6, hidden, layers: 6, n_y: 17 }, 4)
                .unwrap();
        check_jacobians(&model, 9, 0.8, 1.0);
    }
}

/// The physical-units wrapper: outputs are de-normalised outputs of the normalised model,
/// and its Jacobians match finite differences in physical units.
#[test]
fn scaled_model_units_and_jacobians() {
    let inner =
        StackedRnn::new(CellKind::Gru, StackedDims { n_u: 2, hidden: 3, layers: 2, n_y: 2 }, 1)
            .unwrap();
    let un = Normalization::new(vec![70.0, 400.0], vec![5.0, 150.0]).unwrap();
    let yn = Normalization::new(vec![45.0, 8.0], vec![3.0, 2.5]).unwrap();
    let scaled = Scaled::new(inner.clone(), un.clone(), yn.clone()).unwrap();
    let d = scaled.dims();
    let x = vec![0.1, -0.2, 0.3, 0.0, 0.5, -0.4];
    let u_phys = vec![72.0, 250.0];
    let mut u_n = u_phys.clone();
    un.normalize_in_place(&mut u_n);
    let (mut xa, mut ya) = (vec![0.0; d.n_x], vec![0.0; d.n_y]);
    let (mut xb, mut yb) = (vec![0.0; d.n_x], vec![0.0; d.n_y]);
    scaled.step(&x, &u_phys, &mut xa, &mut ya, &mut vec![0.0; scaled.scratch_len()]);
    inner.step(&x, &u_n, &mut xb, &mut yb, &mut vec![0.0; inner.scratch_len()]);
    yn.denormalize_in_place(&mut yb);
    assert_eq!(xa, xb);
    assert!(ya.iter().zip(&yb).all(|(a, b)| (a - b).abs() < 1e-12));
    let mut jac = StepJacobians::zeros(d);
    scaled.step_jacobians(
        &x,
        &u_phys,
        &mut xa,
        &mut ya,
        &mut jac,
        &mut vec![0.0; scaled.scratch_len()],
    );
    // Finite differences in physical units: step sizes relative to the signal scale.
    let fd = {
        let mut jf = StepJacobians::zeros(d);
        let mut s = vec![0.0; scaled.scratch_len()];
        for j in 0..d.n_x + d.n_u {
            let h = if j < d.n_x { 1e-6 } else { 1e-6 * un.std()[j - d.n_x] };
            let (mut xp, mut up, mut xm, mut um) =
                (x.clone(), u_phys.clone(), x.clone(), u_phys.clone());
            if j < d.n_x {
                xp[j] += h;
                xm[j] -= h
            } else {
                up[j - d.n_x] += h;
                um[j - d.n_x] -= h
            }
            let (mut x1, mut y1, mut x2, mut y2) =
                (vec![0.0; d.n_x], vec![0.0; d.n_y], vec![0.0; d.n_x], vec![0.0; d.n_y]);
            scaled.step(&xp, &up, &mut x1, &mut y1, &mut s);
            scaled.step(&xm, &um, &mut x2, &mut y2, &mut s);
            for i in 0..d.n_x {
                let v = (x1[i] - x2[i]) / (2.0 * h);
                if j < d.n_x { jf.a[(i, j)] = v } else { jf.b[(i, j - d.n_x)] = v }
            }
            for i in 0..d.n_y {
                let v = (y1[i] - y2[i]) / (2.0 * h);
                if j < d.n_x { jf.c[(i, j)] = v } else { jf.d[(i, j - d.n_x)] = v }
            }
        }
        jf
    };
    assert_close("A", &jac.a, &fd.a, 1e-6);
    assert_close("B", &jac.b, &fd.b, 1e-6);
    assert_close("C", &jac.c, &fd.c, 1e-5);
    assert_close("D", &jac.d, &fd.d, 1e-5);
}

/// FIT and R² on hand-computable cases: a perfect prediction gives 100; predicting the
/// per-output mean gives 0; for y = (1, 3) and ŷ = (2, 2) the error norm equals the
/// deviation norm, FIT = R² = 0; for ŷ = (1, 2), FIT = 100 (1 - 1/√2), R² = 100 (1 - 1/2).
#[test]
fn metrics_hand_cases() {
    let y = [1.0, 10.0, 3.0, 20.0];
    assert!((fit(&y, &y, 2).unwrap() - 100.0).abs() < 1e-12);
    let mean = [2.0, 15.0, 2.0, 15.0];
    assert!(fit(&y, &mean, 2).unwrap().abs() < 1e-12);
    assert!(r2(&y, &mean, 2).unwrap().iter().all(|r| r.abs() < 1e-12));
    let f = fit(&[1.0, 3.0], &[1.0, 2.0], 1).unwrap();
    assert!((f - 100.0 * (1.0 - 1.0 / 2f64.sqrt())).abs() < 1e-12);
    assert!((r2(&[1.0, 3.0], &[1.0, 2.0], 1).unwrap()[0] - 50.0).abs() < 1e-12);
    assert!(matches!(fit(&y, &y[..2], 2), Err(RnnError::ShapeMismatch { .. })));
}

/// Adam's first step moves each parameter by `-lr sign(g)` (bias-corrected m/√v = g/|g|);
/// RMSProp's first step by `-lr g / (√(1-α) |g|)`.
#[test]
fn optimizer_first_steps() {
    let mut p = vec![1.0, -2.0];
    let g = [0.5, -3.0];
    Optimizer::new(OptimizerConfig::adam(), 2).step(&mut p, &g);
    assert!((p[0] - (1.0 - 0.003)).abs() < 1e-9 && (p[1] - (-2.0 + 0.003)).abs() < 1e-9);
    let mut q = vec![0.0];
    Optimizer::new(OptimizerConfig::RmsProp { lr: 0.1, alpha: 0.99, eps: 0.0 }, 1)
        .step(&mut q, &[2.0]);
    assert!((q[0] + 0.1 / 0.01f64.sqrt()).abs() < 1e-12);
    let mut c = vec![3.0, 4.0];
    assert_eq!(clip_grad_norm(&mut c, 1.0), 5.0);
    assert!((c[0] - 0.6).abs() < 1e-6 && (c[1] - 0.8).abs() < 1e-6);
}

/// Normalisation statistics: population mean/std per column; constant columns get std 1.
#[test]
fn normalization_from_data() {
    let data = [1.0, 5.0, 3.0, 5.0];
    let n = Normalization::from_data(&data, 2).unwrap();
    assert_eq!(n.mean(), &[2.0, 5.0]);
    assert_eq!(n.std(), &[1.0, 1.0]);
    let mut d = data;
    n.normalize_in_place(&mut d);
    assert_eq!(d, [-1.0, 0.0, 1.0, 0.0]);
    n.denormalize_in_place(&mut d);
    assert_eq!(d, data);
    assert!(matches!(
        Normalization::from_data(&[1.0, f64::NAN], 1),
        Err(RnnError::NonFinite { row: 1, .. })
    ));
}

/// The safetensors bytes rebuild a model identical to the original.
#[test]
fn safetensors_round_trip() {
    let model =
        StackedRnn::new(CellKind::Gru, StackedDims { n_u: 2, hidden: 3, layers: 2, n_y: 1 }, 8)
            .unwrap();
    let mut loaded = StackedRnn::zeros(CellKind::Gru, model.stacked_dims()).unwrap();
    loaded.load_safetensors_bytes(&model.to_safetensors_bytes().unwrap()).unwrap();
    assert_eq!(loaded, model);
}

/// The benchmark workloads at their smallest size: a training epoch (two windows, one
/// batch, validation) gives a finite loss and FIT, and the step/Jacobian bench agrees with
/// the model.
#[test]
fn bench_bodies_smallest_size() {
    let signal = |n: usize, cols: usize, f: f64| -> Vec<f64> {
        (0..n * cols).map(|i| ((i / cols) as f64 * f + (i % cols) as f64).sin()).collect()
    };
    let data = bench_support::EpochData {
        n_u: 6,
        n_y: 17,
        train_u: signal(700, 6, 0.05),
        train_y: signal(700, 17, 0.03),
        val_u: signal(100, 6, 0.05),
        val_y: signal(100, 17, 0.03),
    };
    let cfg = TrainConfig { batch_size: 4, ..TrainConfig::default() };
    let mut e = bench_support::EpochBench::new(data, 2, 6, cfg, 1).unwrap();
    assert_eq!(e.windows_per_epoch(), 2);
    assert_eq!(e.steps_per_epoch(), 2 * 300 + 100);
    let (loss, fit) = e.run_epoch().unwrap();
    assert!(loss.is_finite() && fit.is_finite());
    let mut s = bench_support::StepBench::new(5);
    assert_eq!(s.n_x(), 30);
    let y0 = s.step();
    assert!(s.step_jacobians().is_finite());
    assert_eq!(s.step(), y0);
    let (a, b) = ([1.0, 2.0, 3.0, 4.0], [1.0, 0.0, 0.0, 1.0]);
    let mut tbuf = Vec::new();
    for kernel in
        [bench_support::Kernel::Blocked, bench_support::Kernel::Dot, bench_support::Kernel::Faer]
    {
        let mut c = [0.0; 4];
        bench_support::matmul_nt(&mut c, &a, &b, 2, 2, 2, kernel, &mut tbuf);
        assert_eq!(c, a, "{kernel:?}");
    }
}

/// Products above faer's nano-gemm threshold are split into blocks below it: every entry is
/// still the full sum over k (checked against a plain triple loop) for the three layouts.
#[test]
fn split_products_match_the_plain_sum() {
    let (m, n, k) = (16, 81, 27);
    let a: Vec<f64> = (0..m * k).map(|i| (i as f64 * 0.37).sin()).collect();
    let b: Vec<f64> = (0..n * k).map(|i| (i as f64 * 0.11).cos()).collect();
    let bt: Vec<f64> = (0..k * n).map(|i| b[(i % n) * k + i / n]).collect(); // b as k×n
    let at: Vec<f64> = (0..k * m).map(|i| a[(i % m) * k + i / m]).collect(); // a as k×m
    let mut want = vec![0.5; m * n];
    for i in 0..m {
        for j in 0..n {
            want[i * n + j] += (0..k).map(|p| a[i * k + p] * b[j * k + p]).sum::<f64>();
        }
    }
    let (mut nt, mut nn, mut tn) = (vec![0.5; m * n], vec![0.5; m * n], vec![0.5; m * n]);
    crate::kernels::gemm_nt(&mut nt, &a, &b, m, n, k);
    crate::kernels::gemm_nn(&mut nn, &a, &bt, m, n, k);
    crate::kernels::gemm_tn(&mut tn, &at, &bt, m, n, k);
    for got in [&nt, &nn, &tn] {
        let worst = got.iter().zip(&want).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-12, "max deviation {worst}");
    }
}

/// The row-blocked kernels of the f64 step functions give, to the bit, what their one-row
/// forms give: `gemm_nt_hand` (four rows per pass) against one dot product per entry, and
/// `madd_rows` (a block of rows per pass over `src`) against one `axpy` per coefficient, on
/// shapes with remainders and with zero coefficients.
#[test]
fn blocked_step_kernels_match_their_one_row_forms_bitwise() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for (m, n, k) in [(1, 1, 1), (3, 1, 5), (4, 1, 4), (11, 1, 2003), (9, 3, 7)] {
        let a = random(m * k, &mut rng, 1.0);
        let b = random(n * k, &mut rng, 1.0);
        let mut got = random(m * n, &mut rng, 1.0);
        let mut want = got.clone();
        crate::kernels::gemm_nt_hand(&mut got, &a, &b, m, n, k);
        for i in 0..m {
            for j in 0..n {
                let (ar, bj) = (&a[i * k..(i + 1) * k], &b[j * k..(j + 1) * k]);
                let mut acc = [0.0f64; 4];
                for q in 0..k / 4 {
                    for l in 0..4 {
                        acc[l] += ar[4 * q + l] * bj[4 * q + l];
                    }
                }
                let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
                for p in 4 * (k / 4)..k {
                    s += ar[p] * bj[p];
                }
                want[i * n + j] += s;
            }
        }
        assert_eq!(got, want, "gemm_nt_hand {m}x{n}x{k}");
    }
    for (m, k, ncol) in [(1, 1, 1), (7, 3, 13), (8, 5, 4), (19, 2000, 13)] {
        let mut a = random(m * k, &mut rng, 1.0);
        for v in a.iter_mut().step_by(3) {
            *v = 0.0;
        }
        let src = random(k * ncol, &mut rng, 1.0);
        let mut got = random(m * ncol, &mut rng, 1.0);
        let mut want = got.clone();
        madd_rows(&mut got, &a, &src, ncol);
        for i in 0..m {
            for p in 0..k {
                axpy(
                    a[i * k + p],
                    &src[p * ncol..(p + 1) * ncol],
                    &mut want[i * ncol..(i + 1) * ncol],
                );
            }
        }
        assert_eq!(got, want, "madd_rows {m}x{k}x{ncol}");
    }
}

/// Data for the physics-informed penalty tests: 2 inputs (smooth multilevel signals) and 4
/// outputs, pairs (upper 0, lower 1) and (upper 2, lower 3). Outputs 0 and 2 follow the
/// inputs; output 1 is output 0 plus `gap` and output 3 is output 2 minus 1, so with
/// `gap > 0` the data themselves break the first order and a model fitted to them does too.
fn penalty_data(n: usize, gap: f64) -> (Vec<f64>, Vec<f64>) {
    let mut u = Vec::with_capacity(2 * n);
    let mut y = Vec::with_capacity(4 * n);
    for k in 0..n {
        let t = k as f64;
        let (a, b) = ((0.07 * t).sin(), (0.031 * t).cos());
        u.extend_from_slice(&[a, b]);
        let s0 = 0.6 * a + 0.3 * b;
        let s2 = 0.5 * b - 0.2 * a;
        y.extend_from_slice(&[s0, s0 + gap, s2, s2 - 1.0]);
    }
    (u, y)
}

fn penalty_model(seed: u64) -> StackedRnn {
    StackedRnn::new(CellKind::Gru, StackedDims { n_u: 2, hidden: 4, layers: 1, n_y: 4 }, seed)
        .unwrap()
}

/// Statistics that make the physical outputs differ from the normalised ones (so the
/// de-normalisation of the penalty is exercised): y = mean + std ŷ.
const PEN_MEAN: [f64; 4] = [70.0, 69.5, 60.0, 40.0];
const PEN_STD: [f64; 4] = [2.0, 1.5, 4.0, 3.0];

fn penalty_pairs() -> OrderPenalty {
    OrderPenalty::new(&[(0, 1), (2, 3)], &PEN_MEAN, &PEN_STD).unwrap()
}

/// The penalised loss on the tape has the value of the module doc, `MSE + w Σ relu(v)² /
/// (B (T - washout) n_pairs)` with `v = y_lower - y_upper` in physical units (checked
/// against the direct f64 formula of [`OrderPenalty::value`] on the tape's own outputs), and
/// its parameter gradient matches central finite differences of that loss.
#[test]
fn penalised_loss_value_and_gradient() {
    let (u, y) = penalty_data(120, 0.0);
    let data = SeqData::new("train", &u, &y, 2, 4).unwrap();
    let cfg = TrainConfig {
        window_len: 20,
        washout: 5,
        physics_loss: Some(PhysicsLossConfig { weight: 0.3 }),
        ..TrainConfig::default()
    };
    let starts = [3, 40, 77];
    let mut model = penalty_model(7);
    let mut trainer = Trainer::with_order_penalty(penalty_pairs());
    let loss = trainer.batch_loss(&model, &data, &starts, &cfg).unwrap();
    let total = trainer.tape().value(loss)[0];
    // The parts, recomputed outside the tape from the predicted outputs.
    let (mut pred, mut target) = (Vec::new(), Vec::new());
    for (k, &o) in trainer.outputs().iter().enumerate().skip(cfg.washout) {
        pred.extend_from_slice(trainer.tape().value(o));
        for &s in &starts {
            target.extend_from_slice(&y[(s + k) * 4..(s + k + 1) * 4]);
        }
    }
    let mse =
        pred.iter().zip(&target).map(|(p, t)| (p - t) * (p - t)).sum::<f64>() / pred.len() as f64;
    let pen = penalty_pairs().value(&pred).unwrap();
    let mut direct = 0.0;
    for row in pred.chunks_exact(4) {
        let phys: Vec<f64> = (0..4).map(|j| PEN_MEAN[j] + PEN_STD[j] * row[j]).collect();
        direct += (phys[1] - phys[0]).max(0.0).powi(2) + (phys[3] - phys[2]).max(0.0).powi(2);
    }
    direct /= (pred.len() / 4 * 2) as f64;
    assert!(pen > 0.0, "the case must violate the order somewhere");
    assert!((pen - direct).abs() <= 1e-12 * (1.0 + direct), "{pen} vs {direct}");
    assert!((total - (mse + 0.3 * pen)).abs() <= 1e-12 * (1.0 + total), "{total}");

    trainer.tape_mut().backward(loss).unwrap();
    let grads = trainer.tape().param_grads().to_vec();
    let h = 1e-6;
    let mut eval = |model: &StackedRnn| {
        let l = trainer.batch_loss(model, &data, &starts, &cfg).unwrap();
        trainer.tape().value(l)[0]
    };
    for (i, &g) in grads.iter().enumerate() {
        let v0 = model.params().values()[i];
        model.params_mut().values_mut()[i] = v0 + h;
        let plus = eval(&model);
        model.params_mut().values_mut()[i] = v0 - h;
        let minus = eval(&model);
        model.params_mut().values_mut()[i] = v0;
        let fd = (plus - minus) / (2.0 * h);
        assert!((fd - g).abs() <= 1e-6 * (1.0 + g.abs()), "parameter {i}: tape {g}, fd {fd}");
    }
}

/// Without `physics_loss`, with `weight = 0`, with or without the pairs, training is the plain
/// MSE training bit for bit; a positive weight changes it; bad settings are typed errors.
#[test]
fn physics_loss_absent_or_zero_is_the_plain_loss() {
    let (u, y) = penalty_data(300, 0.3);
    let train_data = SeqData::new("train", &u[..2 * 240], &y[..4 * 240], 2, 4).unwrap();
    let val = SeqData::new("val", &u[2 * 240..], &y[4 * 240..], 2, 4).unwrap();
    let base = TrainConfig {
        epochs: 4,
        window_len: 30,
        washout: 5,
        batch_size: 2,
        seed: 3,
        ..TrainConfig::default()
    };
    let run = |trainer: &mut Trainer, cfg: &TrainConfig| {
        let mut model = penalty_model(1);
        let report = trainer.train(&mut model, &train_data, &val, cfg, &mut |_| {}).unwrap();
        let losses: Vec<u64> = report.history.iter().map(|r| r.train_loss.to_bits()).collect();
        (losses, model.params().values().to_vec())
    };
    let zero =
        TrainConfig { physics_loss: Some(PhysicsLossConfig { weight: 0.0 }), ..base.clone() };
    let plain = run(&mut Trainer::new(), &base);
    assert_eq!(run(&mut Trainer::new(), &zero), plain);
    assert_eq!(run(&mut Trainer::with_order_penalty(penalty_pairs()), &base), plain);
    assert_eq!(run(&mut Trainer::with_order_penalty(penalty_pairs()), &zero), plain);
    let on = TrainConfig { physics_loss: Some(PhysicsLossConfig { weight: 0.1 }), ..base.clone() };
    assert_ne!(run(&mut Trainer::with_order_penalty(penalty_pairs()), &on).0, plain.0);
    // A positive weight without pairs, pairs for other outputs, a negative weight.
    let mut model = penalty_model(1);
    let err = Trainer::new().train(&mut model, &train_data, &val, &on, &mut |_| {});
    assert!(matches!(err, Err(RnnError::InvalidConfig { field: "physics_loss", .. })));
    let three = OrderPenalty::new(&[(0, 1)], &[0.0; 3], &[1.0; 3]).unwrap();
    let err =
        Trainer::with_order_penalty(three).train(&mut model, &train_data, &val, &on, &mut |_| {});
    assert!(matches!(err, Err(RnnError::ShapeMismatch { .. })));
    let neg = TrainConfig { physics_loss: Some(PhysicsLossConfig { weight: -1.0 }), ..base };
    assert!(matches!(
        neg.validate(),
        Err(RnnError::InvalidConfig { field: "physics_loss.weight", .. })
    ));
    for (pairs, std) in
        [(&[][..], 1.0), (&[(0, 0)][..], 1.0), (&[(0, 4)][..], 1.0), (&[(0, 1)][..], 0.0)]
    {
        assert!(OrderPenalty::new(pairs, &[0.0; 4], &[std; 4]).is_err(), "{pairs:?} {std}");
    }
}

/// The `[train]` TOML: absent `physics_loss` is `None`, the table form parses, unknown keys
/// are errors.
#[test]
fn physics_loss_toml() {
    let plain: TrainConfig = toml::from_str("epochs = 3").unwrap();
    assert_eq!(plain, TrainConfig { epochs: 3, ..TrainConfig::default() });
    let on: TrainConfig = toml::from_str("physics_loss = { weight = 0.25 }").unwrap();
    assert_eq!(on.physics_loss, Some(PhysicsLossConfig { weight: 0.25 }));
    assert!(toml::from_str::<TrainConfig>("physics_loss = { weight = 1, scale = 2 }").is_err());
    assert!(toml::from_str::<TrainConfig>("physics_loss = {}").is_err());
}

/// A penalty that the data themselves violate: with the test statistics and output 1 =
/// output 0 + 0.3 (normalised), `v = 69.5 + 1.5 (ŷ0 + 0.3) - 70 - 2 ŷ0 = -0.05 - 0.5 ŷ0`,
/// positive wherever `ŷ0 < -0.1` (about 40 % of the samples). Training with a large weight
/// leaves the free-run prediction with a clearly smaller penalty than training without it,
/// from the same seed.
#[test]
fn penalty_drives_the_violation_down() {
    let (u, y) = penalty_data(900, 0.3);
    let train_data = SeqData::new("train", &u[..2 * 700], &y[..4 * 700], 2, 4).unwrap();
    let val = SeqData::new("val", &u[2 * 700..], &y[4 * 700..], 2, 4).unwrap();
    let violation = |weight: Option<f64>| {
        let cfg = TrainConfig {
            epochs: 40,
            window_len: 60,
            washout: 5,
            batch_size: 4,
            seed: 2,
            optimizer: OptimizerConfig::Adam { lr: 0.01, beta1: 0.9, beta2: 0.999, eps: 1e-8 },
            physics_loss: weight.map(|weight| PhysicsLossConfig { weight }),
            ..TrainConfig::default()
        };
        let mut model = penalty_model(5);
        let mut trainer = Trainer::with_order_penalty(penalty_pairs());
        trainer.train(&mut model, &train_data, &val, &cfg, &mut |_| {}).unwrap();
        let mut pred = Vec::new();
        trainer.evaluate(&model, &train_data, cfg.washout, &mut pred).unwrap();
        penalty_pairs().value(&pred[4 * cfg.washout..]).unwrap()
    };
    let data_pen = penalty_pairs().value(&y[..4 * 700]).unwrap();
    let (without, with) = (violation(None), violation(Some(10.0)));
    assert!(data_pen > 0.0 && without > 0.0, "data {data_pen}, without {without}");
    assert!(with < 0.5 * without, "with {with}, without {without}");
}
