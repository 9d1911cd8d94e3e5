//! Tests of the observers: the open-loop observer is the model; the EKF converges on an
//! observable model from a wrong initial state, skips updates whose innovation covariance is
//! singular, equals the textbook (allocating) EKF formulas on a nonlinear GRU, gives the same
//! in information form when there are more outputs than states, and reports wrong sizes as
//! errors; the offset-free observers estimate a constant output bias (the
//! scalar filters by their closed form, the augmented EKF with the state as well) and agree
//! with each other when the state is not corrected.

use faer::Mat;
use faer::linalg::solvers::Solve as _;
use rnn_core::{SequenceModel, StepJacobians};

use super::{DisturbanceConfig, EkfConfig, Observer};
use crate::OutputOffset;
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
        let super::Mode::Ekf(e) = &mut ekf.mode else { panic!("an EKF") };
        e.p.fill(0.0);
        e.r.fill(0.0);
        e.q.fill(0.0);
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

/// With more outputs than states the measurement update runs in information form: on a GRU
/// of 4 states for three loads (n_y = 11), with measurements from a second GRU, its states
/// and covariances agree with those of the covariance form over 25 samples. Both forms are
/// exact, so they differ by round-off only.
#[test]
fn information_form_equals_the_covariance_form() {
    let model = stacked_gru(4, 1, 3, 5);
    let plant = stacked_gru(4, 1, 3, 6);
    let d = model.dims();
    assert!(d.n_y > d.n_x, "more outputs than states");
    let scale: Vec<f64> = (0..d.n_y).map(|i| 0.5 + 0.1 * i as f64).collect();
    let cfg = EkfConfig { measurement_std: 0.05, process_std: 0.02, initial_std: 0.3 };
    let mut info = Observer::ekf(&model, &scale, &cfg).expect("valid EKF");
    let mut cov = info.clone();
    {
        let super::Mode::Ekf(e) = &info.mode else { panic!("an EKF") };
        assert!(e.info.is_some(), "information form chosen");
        let super::Mode::Ekf(e) = &mut cov.mode else { panic!("an EKF") };
        e.use_covariance_form();
    }
    let mut scratch = vec![0.0; plant.scratch_len()];
    let (mut xp, mut xpn, mut yp) = (vec![0.0; d.n_x], vec![0.0; d.n_x], vec![0.0; d.n_y]);
    for k in 0..25 {
        let u: Vec<f64> =
            (0..d.n_u)
                .map(|i| {
                    if i == 0 {
                        75.0 + 8.0 * (k as f64 * 0.4).sin()
                    } else {
                        600.0 + 40.0 * i as f64
                    }
                })
                .collect();
        plant.step(&xp, &u, &mut xpn, &mut yp, &mut scratch);
        std::mem::swap(&mut xp, &mut xpn);
        info.update(&model, &u, &yp).expect("sizes");
        cov.update(&model, &u, &yp).expect("sizes");
        for i in 0..d.n_x {
            check_close("state", info.state()[i], cov.state()[i], 1e-9);
        }
        let (pi, pc) = (info.covariance().expect("EKF"), cov.covariance().expect("EKF"));
        for i in 0..d.n_x {
            for j in 0..d.n_x {
                check_close("covariance", pi[(i, j)], pc[(i, j)], 1e-9);
            }
        }
    }
    assert_eq!(info.skipped_updates(), 0);
    assert_eq!(cov.skipped_updates(), 0);
    let moved = info.state().iter().any(|v| v.abs() > 1e-3);
    assert!(moved, "the measurements moved the estimate");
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

/// The plant is the model with a constant output bias. The offset-free observer keeps the
/// open-loop state and its disturbance estimate converges to the bias; its gain follows the
/// scalar Riccati recursion to the closed-form steady state.
#[test]
fn offset_free_observer_estimates_a_constant_output_bias() {
    let model = ScalarModel;
    let bias = [0.7, -1.3];
    let plant = OutputOffset::new(&model, &bias).expect("two offsets");
    let cfg = DisturbanceConfig::default();
    let scale = [2.0, 0.5];
    let mut obs = Observer::offset_free(&model, &scale, 0.05, &cfg).expect("valid observer");
    assert_eq!(obs.disturbance(), Some(&[0.0, 0.0][..]));
    assert!(!obs.is_ekf() && Observer::open_loop(&model).disturbance().is_none());
    let (mut x, mut xn, mut y) = ([0.0], [0.0], [0.0; 2]);
    let mut d_prev = [0.0; 2];
    for k in 0..60 {
        let u = [(k as f64 * 0.3).sin()];
        plant.step(&x, &u, &mut xn, &mut y, &mut []);
        obs.update(&model, &u, &y).expect("sizes");
        x = xn;
        check_close("open-loop state", obs.state()[0], x[0], 1e-14);
        let d = obs.disturbance().expect("disturbances");
        if (20..30).contains(&k) {
            // e − d̂ shrinks by (1 − L∞) per sample once the gain has settled (later, the
            // difference is so small that round-off dominates the ratio).
            let l = cfg.steady_state_gain(0.05);
            for i in 0..2 {
                check_close("gain", (bias[i] - d[i]) / (bias[i] - d_prev[i]), 1.0 - l, 1e-6);
            }
        }
        d_prev.copy_from_slice(d);
    }
    let d = obs.disturbance().expect("disturbances");
    for i in 0..2 {
        check_close("disturbance", d[i], bias[i], 1e-9);
    }
    // The closed form of the steady-state gain for the default levels (module doc).
    check_close("L∞", cfg.steady_state_gain(0.05), 0.32792, 1e-4);
}

/// The augmented EKF with (almost) no state noise is the scalar filters: the state block of
/// P stays (almost) zero and the disturbances decouple per output.
#[test]
fn offset_free_ekf_without_state_noise_is_the_scalar_filter() {
    let model = stacked_gru(4, 2, 2, 3);
    let plant = stacked_gru(4, 2, 2, 4);
    let d = model.dims();
    let scale: Vec<f64> = (0..d.n_y).map(|i| 0.5 + 0.1 * i as f64).collect();
    let dist = DisturbanceConfig::default();
    let quiet = EkfConfig { measurement_std: 0.05, process_std: 1e-12, initial_std: 1e-12 };
    let mut scalar = Observer::offset_free(&model, &scale, 0.05, &dist).expect("valid");
    let mut aug = Observer::offset_free_ekf(&model, &scale, &quiet, &dist).expect("valid");
    assert!(aug.is_ekf());
    let mut scratch = vec![0.0; plant.scratch_len()];
    let (mut xp, mut xpn, mut yp) = (vec![0.0; d.n_x], vec![0.0; d.n_x], vec![0.0; d.n_y]);
    for k in 0..40 {
        let u = [75.0 + 8.0 * (k as f64 * 0.4).sin(), 700.0, 900.0 + 50.0 * (k as f64).cos()];
        plant.step(&xp, &u, &mut xpn, &mut yp, &mut scratch);
        std::mem::swap(&mut xp, &mut xpn);
        scalar.update(&model, &u, &yp).expect("sizes");
        aug.update(&model, &u, &yp).expect("sizes");
        for i in 0..d.n_x {
            check_close("state", aug.state()[i], scalar.state()[i], 1e-8);
        }
        let (da, ds) = (aug.disturbance().expect("d"), scalar.disturbance().expect("d"));
        for i in 0..d.n_y {
            check_close("disturbance", da[i], ds[i], 1e-8);
        }
    }
    assert_eq!(aug.covariance().map(|p| p.nrows()), Some(d.n_x + d.n_y));
}

/// With state noise the augmented EKF estimates the state and the bias together: the true
/// state starts at 5, the estimate at 0, and the plant's outputs carry a constant bias; the
/// augmented system is observable (`[I − A, 0; C, I]` has full rank), so both converge.
#[test]
fn offset_free_ekf_recovers_state_and_bias() {
    let model = ScalarModel;
    let bias = [0.4, -0.6];
    let plant = OutputOffset::new(&model, &bias).expect("two offsets");
    let state = EkfConfig { measurement_std: 0.01, process_std: 1e-3, initial_std: 10.0 };
    let dist = DisturbanceConfig { disturbance_std: 1e-3, initial_std: 5.0 };
    let mut obs = Observer::offset_free_ekf(&model, &[1.0, 1.0], &state, &dist).expect("valid");
    let (mut x, mut xn, mut y) = ([5.0], [0.0], [0.0; 2]);
    for k in 0..200 {
        let u = [(k as f64 * 0.3).sin()];
        plant.step(&x, &u, &mut xn, &mut y, &mut []);
        obs.update(&model, &u, &y).expect("sizes");
        x = xn;
    }
    check_close("state", obs.state()[0], x[0], 1e-3);
    let d = obs.disturbance().expect("disturbances");
    check_close("bias 0", d[0], bias[0], 1e-3);
    check_close("bias 1", d[1], bias[1], 1e-3);
    assert_eq!(obs.skipped_updates(), 0);
}

/// Offsets of the wrong length or non-finite, and invalid disturbance levels, are errors.
#[test]
fn offset_free_sizes_and_levels_are_checked() {
    let model = ScalarModel;
    assert!(matches!(
        OutputOffset::new(&model, &[1.0]),
        Err(NmpcError::DimensionMismatch { expected: 2, got: 1, .. })
    ));
    assert!(matches!(
        OutputOffset::new(&model, &[1.0, f64::INFINITY]),
        Err(NmpcError::NonFinite { index: 1, .. })
    ));
    let bad = DisturbanceConfig { disturbance_std: 0.0, ..DisturbanceConfig::default() };
    assert!(matches!(
        Observer::offset_free(&model, &[1.0, 1.0], 0.05, &bad),
        Err(NmpcError::InvalidConfig { field: "disturbance_std", .. })
    ));
    assert!(matches!(
        Observer::offset_free(&model, &[1.0], 0.05, &DisturbanceConfig::default()),
        Err(NmpcError::DimensionMismatch { expected: 2, got: 1, .. })
    ));
    let mut obs = Observer::offset_free(&model, &[1.0, 1.0], 0.05, &DisturbanceConfig::default())
        .expect("valid");
    assert!(matches!(
        obs.update(&model, &[1.0], &[f64::NAN, 0.0]),
        Err(NmpcError::NonFinite { index: 0, .. })
    ));
}
