//! Tests of the linear baselines: coefficients recovered from noise-free data of known
//! systems, step Jacobians against finite differences, the tape's free run against the f64
//! simulation, the tape's parameter gradient against finite differences, and the
//! simulation-error training of SS and OE.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::train::TrainConfig;

fn uniform(n: usize, rng: &mut ChaCha8Rng, scale: f64) -> Vec<f64> {
    (0..n).map(|_| scale * rng.random_range(-1.0..1.0)).collect()
}

/// A piecewise-constant random input (levels held for 1-8 samples), row-major `T × n_u`.
fn held_input(t: usize, n_u: usize, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut u = vec![0.0; t * n_u];
    for i in 0..n_u {
        let mut k = 0;
        while k < t {
            let (len, level) = (rng.random_range(1..=8), rng.random_range(-1.0..1.0));
            for kk in k..(k + len).min(t) {
                u[kk * n_u + i] = level;
            }
            k += len;
        }
    }
    u
}

fn simulate<M: SequenceModel>(model: &M, u: &[f64]) -> Vec<f64> {
    let d = model.dims();
    let mut y = vec![0.0; u.len() / d.n_u * d.n_y];
    model.simulate(&vec![0.0; d.n_x], u, &mut y, &mut vec![0.0; d.n_x]);
    y
}

/// A stable 2-input, 2-output ARX system of orders (2, 2, nk): A_1 = 0.6 I + small,
/// A_2 = −0.2 I + small (poles well inside the unit circle), random B, bias.
fn true_arx(nk: usize, seed: u64) -> LagModel {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut m = LagModel::arx_zeros(2, 2, ArxOrders { na: 2, nb: 2, nk }).unwrap();
    let a = m.params.get_mut(m.lag);
    for (q, v) in a.iter_mut().enumerate() {
        let (r, c) = (q / 4, q % 4);
        *v = 0.05 * rng.random_range(-1.0..1.0)
            + if c == r {
                0.6
            } else if c == r + 2 {
                -0.2
            } else {
                0.0
            };
    }
    let b = uniform(8, &mut rng, 1.0);
    m.params.get_mut(m.taps).copy_from_slice(&b);
    m.params.get_mut(m.bias).copy_from_slice(&[0.1, -0.2]);
    m
}

#[track_caller]
fn close(a: &[f64], b: &[f64], tol: f64) {
    assert_eq!(a.len(), b.len());
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!((x - y).abs() <= tol * (1.0 + y.abs()), "entry {i}: {x} vs {y}");
    }
}

// Noise-free data of an ARX system satisfy the regression exactly, so least squares gives
// the coefficients back up to round-off and the 1e-10 relative ridge.
#[test]
fn arx_least_squares_recovers_known_coefficients() {
    for nk in [0, 1, 3] {
        let truth = true_arx(nk, 3 + nk as u64);
        let u = held_input(600, 2, 9);
        let y = simulate(&truth, &u);
        let data = SeqData::new("train", &u, &y, 2, 2).unwrap();
        let fitted = fit_arx(&data, truth.arx_orders()).unwrap();
        close(fitted.params.values(), truth.params.values(), 1e-7);
    }
}

#[test]
fn arx_grid_picks_the_true_orders() {
    let truth = true_arx(1, 4);
    let u = held_input(900, 2, 10);
    let y = simulate(&truth, &u);
    let tr = SeqData::new("train", &u[..1200], &y[..1200], 2, 2).unwrap();
    let va = SeqData::new("val", &u[1200..], &y[1200..], 2, 2).unwrap();
    let grid = ArxGrid { na: vec![1, 2], nb: vec![1, 2], nk: vec![0, 1] };
    let (model, trials) = identify_arx(&tr, &va, &grid, 10).unwrap();
    assert_eq!(trials.len(), 8);
    assert_eq!(model.arx_orders(), ArxOrders { na: 2, nb: 2, nk: 1 });
    let best = trials.iter().find(|t| (t.na, t.nb, t.nk) == (2, 2, 1)).unwrap();
    assert!(best.val_fit > 99.99, "{best:?}");
    // Every smaller order is worse in free run.
    assert!(trials.iter().filter(|t| t.na < 2).all(|t| t.val_fit < 99.9));
}

/// Central differences of `step` with respect to x and u against `step_jacobians`.
#[track_caller]
fn check_jacobians<M: SequenceModel>(model: &M, seed: u64) {
    let d = model.dims();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (x, u) = (uniform(d.n_x, &mut rng, 1.0), uniform(d.n_u, &mut rng, 1.0));
    let mut s = vec![0.0; model.scratch_len()];
    let (mut xn, mut y) = (vec![0.0; d.n_x], vec![0.0; d.n_y]);
    let mut jac = StepJacobians::zeros(d);
    model.step_jacobians(&x, &u, &mut xn, &mut y, &mut jac, &mut s);
    let (mut xn2, mut y2) = (vec![0.0; d.n_x], vec![0.0; d.n_y]);
    model.step(&x, &u, &mut xn2, &mut y2, &mut s);
    assert_eq!((&xn, &y), (&xn2, &y2), "step_jacobians and step disagree");
    let fd = crate::tests::fd_jacobians(model, &x, &u);
    for j in 0..d.n_x + d.n_u {
        for i in 0..d.n_x {
            let (f, an) = if j < d.n_x {
                (fd.a[(i, j)], jac.a[(i, j)])
            } else {
                (fd.b[(i, j - d.n_x)], jac.b[(i, j - d.n_x)])
            };
            assert!((f - an).abs() < 1e-8, "dx+[{i}]/d[{j}]: fd {f} vs {an}");
        }
        for i in 0..d.n_y {
            let (f, an) = if j < d.n_x {
                (fd.c[(i, j)], jac.c[(i, j)])
            } else {
                (fd.d[(i, j - d.n_x)], jac.d[(i, j - d.n_x)])
            };
            assert!((f - an).abs() < 1e-8, "dy[{i}]/d[{j}]: fd {f} vs {an}");
        }
    }
    crate::tests::check_tangents(model, seed);
}

fn randomise(params: &mut ParamStore, seed: u64, scale: f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for v in params.values_mut() {
        *v = scale * rng.random_range(-1.0..1.0);
    }
}

fn oe(nb: usize, nf: usize, nk: usize, seed: u64) -> LagModel {
    let mut m = LagModel::oe_zeros(3, 2, OeOrders { nb, nf, nk }).unwrap();
    randomise(&mut m.params, seed, 0.4);
    m
}

fn ss(order: usize, seed: u64) -> LinearSs {
    let mut m = LinearSs::zeros(3, 2, SsOrder { order }).unwrap();
    randomise(&mut m.params, seed, 0.4);
    m
}

#[test]
fn step_jacobians_match_finite_differences() {
    for nk in [0, 1, 2] {
        let mut arx = LagModel::arx_zeros(3, 2, ArxOrders { na: 2, nb: 2, nk }).unwrap();
        randomise(&mut arx.params, 5 + nk as u64, 0.4);
        check_jacobians(&arx, 1);
        check_jacobians(&oe(2, 3, nk, 6), 2);
    }
    check_jacobians(&ss(4, 7), 3);
}

/// The tape's free run from a zero state over one window (batch 2: two input sequences
/// side by side) against [`SequenceModel::simulate`] of each.
#[track_caller]
fn check_tape_free_run<M: SequenceModel + TrainableModel>(model: &M) {
    let d = SequenceModel::dims(model);
    let t = 12;
    let (ua, ub) = (held_input(t, d.n_u, 1), held_input(t, d.n_u, 2));
    let mut batch = Vec::new();
    for k in 0..t {
        batch.extend_from_slice(&ua[k * d.n_u..(k + 1) * d.n_u]);
        batch.extend_from_slice(&ub[k * d.n_u..(k + 1) * d.n_u]);
    }
    let window = WindowInputs::new(&batch, 2, t, d.n_u).unwrap();
    let mut tape = Tape::new();
    tape.begin(model.params());
    let mut outs = Vec::new();
    model.forward_window(&mut tape, &window, &mut outs).unwrap();
    let (ya, yb) = (simulate(model, &ua), simulate(model, &ub));
    for k in 0..t {
        let v = tape.value(outs[k]);
        close(&v[..d.n_y], &ya[k * d.n_y..(k + 1) * d.n_y], 1e-12);
        close(&v[d.n_y..], &yb[k * d.n_y..(k + 1) * d.n_y], 1e-12);
    }
}

#[test]
fn tape_free_run_equals_simulation() {
    for nk in [0, 2] {
        let mut arx = LagModel::arx_zeros(3, 2, ArxOrders { na: 3, nb: 2, nk }).unwrap();
        randomise(&mut arx.params, 8, 0.3);
        check_tape_free_run(&arx);
        check_tape_free_run(&oe(2, 2, nk, 9));
    }
    check_tape_free_run(&ss(3, 10));
}

/// The window loss `mse(outputs, targets)` as the trainer builds it.
fn window_loss<M: TrainableModel>(model: &M, u: &[f64], y: &[f64], t: usize) -> (f64, Vec<f64>) {
    let window = WindowInputs::new(u, 1, t, model.n_inputs()).unwrap();
    let mut tape = Tape::new();
    tape.begin(model.params());
    let mut outs = Vec::new();
    model.forward_window(&mut tape, &window, &mut outs).unwrap();
    let loss = tape.mse(&outs, y, None).unwrap();
    let l = tape.value(loss)[0];
    tape.backward(loss).unwrap();
    (l, tape.param_grads().to_vec())
}

// Central differences with h = 1e-6 on a loss of order one: error O(h²) ~ 1e-12 plus
// round-off ~1e-10, far below the tolerance.
#[track_caller]
fn check_param_gradient<M: TrainableModel + Clone>(model: &M) {
    let t = 10;
    let u = held_input(t, model.n_inputs(), 3);
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let y = uniform(t * model.n_outputs(), &mut rng, 1.0);
    let (_, grad) = window_loss(model, &u, &y, t);
    let h = 1e-6;
    for (i, g) in grad.iter().enumerate() {
        let (mut p, mut m) = (model.clone(), model.clone());
        p.params_mut().values_mut()[i] += h;
        m.params_mut().values_mut()[i] -= h;
        let fd = (window_loss(&p, &u, &y, t).0 - window_loss(&m, &u, &y, t).0) / (2.0 * h);
        assert!((fd - g).abs() < 1e-6 * (1.0 + fd.abs()), "param {i}: fd {fd} vs {g}");
    }
}

#[test]
fn tape_parameter_gradients_match_finite_differences() {
    let mut arx = LagModel::arx_zeros(3, 2, ArxOrders { na: 2, nb: 2, nk: 0 }).unwrap();
    randomise(&mut arx.params, 11, 0.3);
    check_param_gradient(&arx);
    check_param_gradient(&oe(2, 2, 1, 12));
    check_param_gradient(&ss(3, 13));
}

fn cfg(epochs: usize, lr: f64) -> TrainConfig {
    TrainConfig {
        epochs,
        window_len: 100,
        washout: 10,
        batch_size: 4,
        optimizer: crate::OptimizerConfig::Adam { lr, beta1: 0.9, beta2: 0.999, eps: 1e-8 },
        seed: 1,
        ..TrainConfig::default()
    }
}

// A known stable 2-state, 2-input, 1-output system with a complex pole pair
// (0.8 ± 0.3 i, |λ| = 0.85) and a direct feed-through: the SS model of the same order,
// initialised with real poles, must learn the pair by simulation-error training.
#[test]
fn ss_training_recovers_a_known_system() {
    let mut truth = LinearSs::zeros(2, 1, SsOrder { order: 2 }).unwrap();
    let vals = [
        0.8, 0.3, -0.3, 0.8, // A
        1.0, 0.0, 0.5, -1.0, // B
        0.7, 0.4, // C
        0.2, 0.0, // D
        0.0, 0.0, // b_x
        0.1, // b_y
    ];
    truth.params.values_mut().copy_from_slice(&vals);
    let u = held_input(2000, 2, 21);
    let y = simulate(&truth, &u);
    let tr = SeqData::new("train", &u[..3000], &y[..1500], 2, 1).unwrap();
    let va = SeqData::new("val", &u[3000..], &y[1500..], 2, 1).unwrap();
    // Washout 60: the zero initial state's error decays as 0.85^k, 3e-5 after 60 steps.
    let mut model = LinearSs::init(&tr, SsOrder { order: 2 }, 60, 5).unwrap();
    let init_fit = free_run_fit(&model, &va, 60).unwrap();
    let c = TrainConfig { washout: 60, window_len: 200, ..cfg(200, 0.01) };
    let report = refine(&mut model, &tr, &va, &c, &mut |_| {}).unwrap();
    let fit = free_run_fit(&model, &va, 60).unwrap();
    assert!(report.best_epoch > 0 && init_fit < 90.0, "init {init_fit}: training must matter");
    assert!(fit > 99.9, "FIT {fit} (init {init_fit}, best epoch {})", report.best_epoch);
}

// Noise-free data of an OE system satisfy its equation-error regression exactly, so the
// initial estimate is the system, and training keeps it (the best validation epoch).
#[test]
fn oe_recovers_a_known_system() {
    let orders = OeOrders { nb: 2, nf: 2, nk: 1 };
    let mut truth = LagModel::oe_zeros(2, 2, orders).unwrap();
    // F_1 = 1 − 1.2 q⁻¹ + 0.5 q⁻², F_2 = 1 − 0.7 q⁻¹ + 0.1 q⁻² (stable), rows of oe.f per lag.
    truth.params.get_mut(truth.lag).copy_from_slice(&[-1.2, -0.7, 0.5, 0.1]);
    truth.params.get_mut(truth.taps).copy_from_slice(&[1.0, 0.3, 0.5, -0.2, -0.4, 0.8, 0.1, 0.6]);
    truth.params.get_mut(truth.bias).copy_from_slice(&[0.2, -0.1]);
    let u = held_input(1500, 2, 31);
    let y = simulate(&truth, &u);
    let tr = SeqData::new("train", &u[..2000], &y[..2000], 2, 2).unwrap();
    let va = SeqData::new("val", &u[2000..], &y[2000..], 2, 2).unwrap();
    let mut model = LagModel::oe_init(&tr, orders).unwrap();
    close(model.params.values(), truth.params.values(), 1e-6);
    let report = refine(&mut model, &tr, &va, &cfg(5, 0.001), &mut |_| {}).unwrap();
    assert_eq!(report.best_epoch, 0, "no epoch beats the exact initial estimate");
    close(model.params.values(), truth.params.values(), 1e-6);
    assert!(free_run_fit(&model, &va, 30).unwrap() > 99.9);
}

// With white noise on the measured outputs the equation-error estimate is biased; training
// on the simulation error moves the model towards the noise-free system (validated on
// noise-free outputs).
#[test]
fn oe_training_reduces_the_simulation_error_under_output_noise() {
    let orders = OeOrders { nb: 2, nf: 2, nk: 1 };
    let mut truth = LagModel::oe_zeros(1, 1, orders).unwrap();
    truth.params.get_mut(truth.lag).copy_from_slice(&[-1.5, 0.7]);
    truth.params.get_mut(truth.taps).copy_from_slice(&[0.5, 0.3]);
    let u = held_input(2500, 1, 41);
    let y = simulate(&truth, &u);
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let std: f64 = (y.iter().map(|v| v * v).sum::<f64>() / y.len() as f64).sqrt();
    let noisy: Vec<f64> = y.iter().map(|v| v + 0.3 * std * rng.random_range(-1.0..1.0)).collect();
    let tr = SeqData::new("train", &u[..2000], &noisy[..2000], 1, 1).unwrap();
    let va = SeqData::new("val", &u[2000..], &y[2000..], 1, 1).unwrap();
    let mut model = LagModel::oe_init(&tr, orders).unwrap();
    let init_fit = free_run_fit(&model, &va, 10).unwrap();
    let report = refine(&mut model, &tr, &va, &cfg(60, 0.003), &mut |_| {}).unwrap();
    let fit = free_run_fit(&model, &va, 10).unwrap();
    assert!(report.best_epoch > 0 && fit > init_fit + 5.0, "FIT {fit}, init {init_fit}");
}
