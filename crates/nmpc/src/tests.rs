//! Tests of the test-support models: analytic step Jacobians against central finite
//! differences, and the bench bodies at their smallest size.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rnn_core::{SequenceModel, StepJacobians};

use crate::test_support::{BenchModel, BenchSetup, WiredGru};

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

#[test]
fn stacked_gru_jacobians_match_finite_differences() {
    check_jacobians(&WiredGru::stacked(&[5, 9, 15], 5, 3), 11);
    check_jacobians(&WiredGru::stacked(&[9; 6], 5, 1), 12);
}

#[test]
fn pigru_jacobians_match_finite_differences() {
    check_jacobians(&WiredGru::aroma_pigru([3, 3, 3, 4, 8, 9], 1), 13);
    check_jacobians(&WiredGru::aroma_pigru([2, 5, 1, 3, 4, 6], 7), 14);
}

// The PI-GRU's wiring: load 3 takes only load 1's supply temperature (AROMA_UP), so its state
// and outputs cannot depend on load 2's state; the return net's outputs depend on every load.
#[test]
fn pigru_wiring_follows_the_reduced_graph() {
    let m = WiredGru::aroma_pigru([3, 3, 3, 4, 8, 9], 1);
    let d = m.dims();
    let x = vec![0.1; d.n_x];
    let u = [75.0, 800.0, 800.0, 800.0, 800.0, 800.0];
    let mut jac = StepJacobians::zeros(d);
    let mut scratch = vec![0.0; m.scratch_len()];
    let (mut xn, mut y) = (vec![0.0; d.n_x], vec![0.0; d.n_y]);
    m.step_jacobians(&x, &u, &mut xn, &mut y, &mut jac, &mut scratch);
    // states: load1 0..3, load2 3..6, load3 6..9
    for r in 6..9 {
        for c in 3..6 {
            assert_eq!(jac.a[(r, c)], 0.0, "load 3 state must not see load 2's state");
        }
        assert_ne!(jac.a[(r, 0)], 0.0, "load 3 state sees load 1's state through Ts_1");
    }
    // T0r (output 0) depends on load 5's state (21..29)
    assert!((21..29).any(|c| jac.c[(0, c)] != 0.0));
}

// The bench bodies at their smallest size: a cold and a warm solve of PI-GRU30 on a 12-step
// horizon give usable statuses, and each phase of an SQP iteration runs.
#[test]
fn bench_bodies_run_at_the_smallest_size() {
    let mut b = BenchSetup::new(BenchModel::PiGru30, 12);
    let cold = b.solve_cold();
    assert!(cold.status.is_usable(), "{:?}", cold.status);
    let x1 = b.next_state(cold.applied_t0s_c);
    let warm = b.solve_warm(&x1, cold.applied_t0s_c);
    assert!(warm.status.is_usable(), "{:?}", warm.status);
    b.prepare_phases();
    assert!(b.phase_simulation().is_finite());
    b.phase_jacobians();
    b.phase_condensing();
    assert!(b.phase_qp());
}

// Weights from arrays (the anchor's export format): with all weights zero every gate
// pre-activation is 0, so r = z = σ(0) = ½ and n = tanh(0) = 0, giving h' = ½ h and y = ymu
// (the read-out is zero); arrays that do not fit give None.
#[test]
fn weights_from_arrays() {
    let (h, n_u, n_y) = (2, 2, 5);
    let arrays = vec![
        vec![0.0; 3 * h * n_u],
        vec![0.0; 3 * h * h],
        vec![0.0; 3 * h],
        vec![0.0; 3 * h],
        vec![0.0; n_y * h],
    ];
    let m = WiredGru::stacked_from_arrays(&[h], 1, arrays.clone()).expect("fits");
    let (mut xn, mut y) = (vec![0.0; h], vec![0.0; n_y]);
    let mut scratch = vec![0.0; m.scratch_len()];
    m.step(&[0.4, -0.2], &[70.0, 900.0], &mut xn, &mut y, &mut scratch);
    assert_eq!(xn, vec![0.2, -0.1]);
    assert_eq!(y, vec![50.0, 30.0, 75.0, 45.0, 6.0]);
    assert!(WiredGru::stacked_from_arrays(&[h], 1, arrays[..4].to_vec()).is_none());
    let mut wrong = arrays;
    wrong[1].pop();
    assert!(WiredGru::stacked_from_arrays(&[h], 1, wrong).is_none());
}

// The controller can move to another thread (xtask may run closed loops in parallel).
#[test]
fn controller_is_send() {
    fn assert_send<T: Send>() {}
    assert_send::<crate::Controller>();
}
