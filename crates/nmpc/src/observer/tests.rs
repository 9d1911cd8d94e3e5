//! Tests of the observers: the open-loop observer is the model; the EKF converges on an
//! observable model from a wrong initial state, skips updates whose innovation covariance is
//! singular, equals the textbook (allocating) EKF formulas on a nonlinear GRU, and reports
//! wrong sizes as errors.

use faer::Mat;
use faer::linalg::solvers::Solve as _;
use rnn_core::{SequenceModel, StepJacobians};

use super::{EkfConfig, Observer};
use crate::bench_models::stacked_gru;
use crate::error::NmpcError;
use crate::test_support::ScalarModel;

#[track_caller]
fn check_close(what: &str, got: f64, want: f64, tol: f64) {
    assert!((got - want).abs() <= tol * (1.0 + want.abs()), "{what}: got {got}, want {want}");
}

/// The true state starts at 5, both estimates at 0: the open-loop estimate is the model
/// driven by u (it keeps the initial error, decaying as 0.9^k); the EKF's converges to the
/// true state from the measured outputs.
#[test]
fn open_loop_observer_is_the_model_and_the_ekf_converges() {
    let model = ScalarModel;
    let mut ol = Observer::open_loop(&model);
    let cfg = EkfConfig { measurement_std: 0.01, process_std: 1e-4, initial_std: 10.0 };
    let mut ekf = Observer::ekf(&model, &[1.0, 1.0], &cfg).expect("valid EKF");
    assert!(ekf.is_ekf() && !ol.is_ekf());
    let (mut x_true, mut x_ol) = (5.0, 0.0);
    for k in 0..30 {
        let u = [(k as f64 * 0.3).sin()];
        let y = [2.0 * x_true, x_true + u[0]];
        ol.update(&model, &u, &y).expect("sizes");
        ekf.update(&model, &u, &y).expect("sizes");
        x_true = 0.9 * x_true + 0.5 * u[0];
        x_ol = 0.9 * x_ol + 0.5 * u[0];
        check_close("open loop", ol.state()[0], x_ol, 1e-14);
    }
    check_close("ekf", ekf.state()[0], x_true, 1e-4);
    assert!((ol.state()[0] - x_true).abs() > 0.1, "open loop keeps the initial error");
    assert_eq!(ekf.skipped_updates(), 0);
}

/// With no initial uncertainty (P = 0) and exact measurements (R = 0) the innovation
/// covariance S = C P Cᵀ + R is zero, not positive definite: every measurement update is
/// skipped and counted, and the estimate follows the model exactly.
#[test]
fn ekf_skips_updates_whose_innovation_covariance_is_singular() {
    let model = ScalarModel;
    let mut ekf = Observer::ekf(&model, &[1.0, 1.0], &EkfConfig::default()).expect("valid EKF");
    {
        let e = ekf.ekf.as_deref_mut().expect("an EKF");
        e.p.fill(0.0);
        e.r.fill(0.0);
        e.q = 0.0;
    }
    let mut x = 0.0;
    for k in 0..5 {
        let u = [k as f64];
        ekf.update(&model, &u, &[10.0, 10.0]).expect("sizes");
        x = 0.9 * x + 0.5 * u[0];
        check_close("ekf without updates", ekf.state()[0], x, 1e-14);
    }
    assert_eq!(ekf.skipped_updates(), 5);
}

/// The preallocated EKF against the formulas of the module doc written with allocating faer
/// products, on a two-layer GRU of 2 × 5 states for two loads (nonlinear, n_x = 10, n_y = 8),
/// over 25 samples with measurements from a second GRU (so innovations are not small):
/// states and covariances agree to round-off.
#[test]
fn ekf_equals_the_textbook_formulas_on_a_gru() {
    let model = stacked_gru(5, 2, 2, 3);
    let plant = stacked_gru(5, 2, 2, 4);
    let d = model.dims();
    let scale: Vec<f64> = (0..d.n_y).map(|i| 0.5 + 0.1 * i as f64).collect();
    let cfg = EkfConfig { measurement_std: 0.05, process_std: 0.02, initial_std: 0.3 };
    let mut ekf = Observer::ekf(&model, &scale, &cfg).expect("valid EKF");
    // Reference state.
    let n = d.n_x;
    let r: Vec<f64> = scale.iter().map(|s| (cfg.measurement_std * s).powi(2)).collect();
    let mut x = vec![0.0; n];
    let mut p = Mat::<f64>::from_fn(n, n, |i, j| if i == j { 0.09 } else { 0.0 });
    let mut jac = StepJacobians::zeros(d);
    let mut scratch = vec![0.0; model.scratch_len().max(plant.scratch_len())];
    let (mut xn, mut y) = (vec![0.0; n], vec![0.0; d.n_y]);
    let (mut xp, mut xpn, mut yp) = (vec![0.0; n], vec![0.0; n], vec![0.0; d.n_y]);
    for k in 0..25 {
        let u = [75.0 + 8.0 * (k as f64 * 0.4).sin(), 700.0, 900.0 + 50.0 * (k as f64).cos()];
        plant.step(&xp, &u, &mut xpn, &mut yp, &mut scratch);
        std::mem::swap(&mut xp, &mut xpn);
        ekf.update(&model, &u, &yp).expect("sizes");
        // Reference: measurement update.
        model.step_jacobians(&x, &u, &mut xn, &mut y, &mut jac, &mut scratch);
        let c = jac.c.clone();
        let pct = &p * c.transpose();
        let mut s = &c * &pct;
        for (i, ri) in r.iter().enumerate() {
            s[(i, i)] += ri;
        }
        let llt = s.llt(faer::Side::Lower).expect("S positive definite");
        let kg = llt.solve(pct.transpose()).transpose().to_owned();
        for i in 0..n {
            x[i] += (0..d.n_y).map(|j| kg[(i, j)] * (yp[j] - y[j])).sum::<f64>();
        }
        let ikc = Mat::<f64>::identity(n, n) - &kg * &c;
        let kr = Mat::from_fn(n, d.n_y, |i, j| kg[(i, j)] * r[j]);
        p = &ikc * &p * ikc.transpose() + &kr * kg.transpose();
        // Time update.
        model.step_jacobians(&x, &u, &mut xn, &mut y, &mut jac, &mut scratch);
        let apa = &jac.a * &p * jac.a.transpose();
        p = Mat::from_fn(n, n, |i, j| {
            0.5 * (apa[(i, j)] + apa[(j, i)]) + if i == j { cfg.process_std.powi(2) } else { 0.0 }
        });
        std::mem::swap(&mut x, &mut xn);
        for i in 0..n {
            check_close("state", ekf.state()[i], x[i], 1e-10);
        }
        let pe = ekf.covariance().expect("an EKF");
        for i in 0..n {
            for j in 0..n {
                check_close("covariance", pe[(i, j)], p[(i, j)], 1e-10);
            }
        }
    }
    assert_eq!(ekf.skipped_updates(), 0);
}

/// Sizes and values that come from files (a model directory's statistics, a data row) are
/// errors, not panics.
#[test]
fn wrong_sizes_are_errors() {
    let model = ScalarModel;
    let cfg = EkfConfig::default();
    assert!(matches!(
        Observer::ekf(&model, &[1.0], &cfg),
        Err(NmpcError::DimensionMismatch { expected: 2, got: 1, .. })
    ));
    assert!(matches!(
        Observer::ekf(&model, &[1.0, 0.0], &cfg),
        Err(NmpcError::NonFinite { index: 1, .. })
    ));
    let bad = EkfConfig { process_std: -1.0, ..cfg };
    assert!(matches!(
        Observer::ekf(&model, &[1.0, 1.0], &bad),
        Err(NmpcError::InvalidConfig { field: "process_std", .. })
    ));
    let mut ekf = Observer::ekf(&model, &[1.0, 1.0], &cfg).expect("valid EKF");
    assert!(matches!(
        ekf.update(&model, &[1.0, 2.0], &[0.0, 0.0]),
        Err(NmpcError::DimensionMismatch { expected: 1, got: 2, .. })
    ));
    assert!(matches!(
        ekf.update(&model, &[1.0], &[0.0]),
        Err(NmpcError::DimensionMismatch { expected: 2, got: 1, .. })
    ));
    assert!(matches!(
        ekf.update(&model, &[1.0], &[f64::NAN, 0.0]),
        Err(NmpcError::NonFinite { index: 0, .. })
    ));
    let mut ol = Observer::open_loop(&model);
    assert!(ol.update(&model, &[1.0], &[]).is_err(), "the measurement length is checked too");
}
