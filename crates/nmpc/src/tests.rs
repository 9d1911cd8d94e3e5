//! Tests of the benchmarked models' step Jacobians against central finite differences, and
//! of the bench bodies at their smallest size.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rnn_core::{SequenceModel, StepJacobians};

use crate::SqpSettings;
use crate::bench_models::BenchModel;
use crate::test_support::BenchSetup;

/// Checks A, B, C, D of `model` at a random point against central differences of `step`:
/// (f(z + h e) − f(z − h e)) / 2h has error O(h²) ~ 1e-10 for these smooth maps (h = 1e-5 in
/// normalised units; inputs are perturbed by h·usd-scale steps of 1e-3 physical units).
#[track_caller]
fn check_jacobians(model: &dyn SequenceModel, seed: u64) {
    let d = model.dims();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let x: Vec<f64> = (0..d.n_x).map(|_| rng.random_range(-0.8..0.8)).collect();
    let mut u = vec![rng.random_range(65.0..85.0)];
    u.extend((1..d.n_u).map(|_| rng.random_range(400.0..1200.0)));
    let mut scratch = vec![0.0; model.scratch_len()];
    let mut jac = StepJacobians::zeros(d);
    let (mut xn, mut y) = (vec![0.0; d.n_x], vec![0.0; d.n_y]);
    model.step_jacobians(&x, &u, &mut xn, &mut y, &mut jac, &mut scratch);
    let (mut xn2, mut y2) = (vec![0.0; d.n_x], vec![0.0; d.n_y]);
    model.step(&x, &u, &mut xn2, &mut y2, &mut scratch);
    assert_eq!(xn, xn2, "step_jacobians and step agree on x_next");
    assert_eq!(y, y2, "step_jacobians and step agree on y");
    let fd = |xp: &[f64], up: &[f64], xm: &[f64], um: &[f64], h: f64, scratch: &mut [f64]| {
        let (mut a, mut b) = (vec![0.0; d.n_x], vec![0.0; d.n_y]);
        let (mut c, mut e) = (vec![0.0; d.n_x], vec![0.0; d.n_y]);
        model.step(xp, up, &mut a, &mut b, scratch);
        model.step(xm, um, &mut c, &mut e, scratch);
        let dx: Vec<f64> = a.iter().zip(&c).map(|(p, m)| (p - m) / (2.0 * h)).collect();
        let dy: Vec<f64> = b.iter().zip(&e).map(|(p, m)| (p - m) / (2.0 * h)).collect();
        (dx, dy)
    };
    let mut worst = 0.0f64;
    for c in 0..d.n_x {
        let h = 1e-5;
        let (mut xp, mut xm) = (x.clone(), x.clone());
        xp[c] += h;
        xm[c] -= h;
        let (dx, dy) = fd(&xp, &u, &xm, &u, h, &mut scratch);
        for r in 0..d.n_x {
            worst = worst.max((dx[r] - jac.a[(r, c)]).abs());
        }
        for r in 0..d.n_y {
            worst = worst.max((dy[r] - jac.c[(r, c)]).abs() / 5.0);
        }
    }
    for c in 0..d.n_u {
        let h = 1e-3;
        let (mut up, mut um) = (u.clone(), u.clone());
        up[c] += h;
        um[c] -= h;
        let (dx, dy) = fd(&x, &up, &x, &um, h, &mut scratch);
        for r in 0..d.n_x {
            worst = worst.max((dx[r] - jac.b[(r, c)]).abs() * 5.0);
        }
        for r in 0..d.n_y {
            worst = worst.max((dy[r] - jac.d[(r, c)]).abs());
        }
    }
    assert!(worst < 1e-7, "Jacobian vs finite differences: worst error {worst:e}");
}

// The controller relies on the models' step Jacobians: those of the benchmarked pi-rnn
// PI-GRU and rnn-core stacked GRU (in physical units) agree with central differences.
#[test]
fn bench_model_jacobians_match_finite_differences() {
    check_jacobians(&BenchModel::PiGru30.build(), 13);
    check_jacobians(&BenchModel::Gru54.build(), 12);
    check_jacobians(&crate::bench_models::stacked_gru(4, 2, 2, 3), 11);
}

// The bench bodies at their smallest size: for each benchmarked model a cold and a warm
// solve on a 12-step horizon give usable statuses, and each phase of an SQP iteration runs.
#[test]
fn bench_bodies_run_at_the_smallest_size() {
    for which in [BenchModel::PiGru30, BenchModel::Gru54, BenchModel::Gru90] {
        let mut b = BenchSetup::new(which.build(), 12);
        let cold = b.solve_cold();
        assert!(cold.status.is_usable(), "{which:?}: {:?}", cold.status);
        let x1 = b.next_state(cold.applied_t0s_c);
        let warm = b.solve_warm(&x1, cold.applied_t0s_c);
        assert!(warm.status.is_usable(), "{which:?}: {:?}", warm.status);
        b.prepare_phases();
        assert!(b.phase_simulation().is_finite());
        b.phase_jacobians();
        b.phase_condensing();
        assert!(b.phase_qp(), "{which:?}");
    }
}

// The city-scale bench bodies at a small size: the district PI-GRU with one sub-network per
// load and with load clusters has exact step Jacobians and directional derivatives, and the
// controller solves on it.
#[test]
fn city_bench_bodies_run_at_a_small_size() {
    for clusters in [None, Some(3)] {
        let model = crate::bench_models::city_pi_gru(12, clusters);
        check_jacobians(&model, 14);
        let d = model.dims();
        let mut rng = ChaCha8Rng::seed_from_u64(15);
        let x: Vec<f64> = (0..d.n_x).map(|_| rng.random_range(-0.8..0.8)).collect();
        let mut u = vec![75.0];
        u.extend((1..d.n_u).map(|_| rng.random_range(400.0..1200.0)));
        let w = 5;
        let dx: Vec<f64> = (0..d.n_x * w).map(|_| rng.random_range(-1.0..1.0)).collect();
        let du: Vec<f64> = (0..d.n_u * w).map(|_| rng.random_range(-1.0..1.0)).collect();
        let err = rnn_core::tangent_mismatch(&model, &x, &u, w, &dx, &du);
        assert!(err < 1e-10, "{clusters:?}: step_tangents against the Jacobians: {err:e}");
        let mut b = BenchSetup::with_loads(model, 12, 12);
        let cold = b.solve_cold();
        assert!(cold.status.is_usable(), "{clusters:?}: {:?}", cold.status);
        b.prepare_phases();
        b.phase_jacobians();
        b.phase_condensing();
        assert!(b.phase_qp(), "{clusters:?}");
        let structured =
            SqpSettings { qp_solver: crate::QpMethod::Structured, ..SqpSettings::default() };
        b.controller.set_sqp_settings(structured).expect("valid settings");
        assert!(b.phase_qp(), "{clusters:?}, structured QP method without a time limit");
    }
}

#[test]
fn controller_is_send() {
    fn assert_send<T: Send>() {}
    assert_send::<crate::Controller>();
}
