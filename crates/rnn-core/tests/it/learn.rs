//! Learning systems with known dynamics to FIT > 95 %, and bad input.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rnn_core::{
    CellKind, Normalization, RnnError, SeqData, StackedDims, StackedRnn, TrainConfig, Trainer, fit,
};

/// A multilevel pseudo-random step input: holds a uniform level in [-1, 1] for 5..30 steps.
fn mprbs(n: usize, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut u = Vec::with_capacity(n);
    while u.len() < n {
        let level = rng.random_range(-1.0..1.0);
        let hold = rng.random_range(5..30);
        u.extend(std::iter::repeat_n(level, hold));
    }
    u.truncate(n);
    u
}

/// First-order lag with a dead time of `delay` steps, `x(k+1) = a x(k) + (1-a) u(k-d)`
/// (unit static gain, time constant -1/ln a steps), followed by an optional static
/// nonlinearity (a Wiener system) `y = x + 0.5 tanh(2x)`.
fn system(u: &[f64], a: f64, delay: usize, wiener: bool) -> Vec<f64> {
    let mut x = 0.0;
    u.iter()
        .enumerate()
        .map(|(k, _)| {
            let y = if wiener { x + 0.5 * f64::tanh(2.0 * x) } else { x };
            let ud = if k >= delay { u[k - delay] } else { 0.0 };
            x = a * x + (1.0 - a) * ud;
            y
        })
        .collect()
}

fn learn(wiener: bool) -> f64 {
    let n = 3000;
    let u = mprbs(n, 11);
    let y = system(&u, 0.85, 3, wiener);
    let n_train = 2000;
    let un = Normalization::from_data(&u[..n_train], 1).unwrap();
    let yn = Normalization::from_data(&y[..n_train], 1).unwrap();
    let (mut u_s, mut y_s) = (u.clone(), y.clone());
    un.normalize_in_place(&mut u_s);
    yn.normalize_in_place(&mut y_s);
    let train = SeqData::new("train", &u_s[..n_train], &y_s[..n_train], 1, 1).unwrap();
    let val = SeqData::new("val", &u_s[n_train..], &y_s[n_train..], 1, 1).unwrap();
    let mut model =
        StackedRnn::new(CellKind::Gru, StackedDims { n_u: 1, hidden: 8, layers: 1, n_y: 1 }, 3)
            .unwrap();
    let cfg = TrainConfig {
        epochs: 150,
        window_len: 100,
        windows_per_epoch: Some(32),
        washout: 10,
        batch_size: 8,
        optimizer: rnn_core::OptimizerConfig::Adam {
            lr: 0.01,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        },
        grad_clip_norm: Some(1.0),
        patience: Some(40),
        seed: 5,
        physics_loss: None,
    };
    let mut epochs = 0;
    let report =
        Trainer::new().train(&mut model, &train, &val, &cfg, &mut |_| epochs += 1).unwrap();
    assert_eq!(epochs, report.history.len());
    assert!(report.history_csv().lines().count() == report.history.len() + 1);
    // The kept parameters reproduce the best epoch's validation FIT.
    let mut pred = Vec::new();
    let (_, f) = Trainer::new().evaluate(&model, &val, cfg.washout, &mut pred).unwrap();
    assert!((f - report.best_val_fit).abs() < 1e-9);
    let y_val = &y_s[n_train + cfg.washout..];
    assert!((fit(y_val, &pred[cfg.washout..], 1).unwrap() - f).abs() < 1e-9);
    f
}

#[test]
fn learns_first_order_lag_with_delay() {
    let f = learn(false);
    assert!(f > 95.0, "FIT {f}");
}

#[test]
fn learns_wiener_system() {
    let f = learn(true);
    assert!(f > 95.0, "FIT {f}");
}

#[test]
fn bad_input_is_typed_error() {
    let u = vec![0.0, 1.0, f64::NAN, 2.0];
    let y = vec![0.0; 4];
    assert!(matches!(
        SeqData::new("train", &u, &y, 1, 1),
        Err(RnnError::NonFinite { row: 2, col: 0, .. })
    ));
    assert!(matches!(
        SeqData::new("train", &y, &y[..3], 1, 1),
        Err(RnnError::ShapeMismatch { .. })
    ));
    let good = vec![0.5; 400];
    let train = SeqData::new("train", &good, &good, 1, 1).unwrap();
    let two = vec![0.5; 800];
    let train2 = SeqData::new("train", &two, &two[..400], 2, 1).unwrap();
    let mut model =
        StackedRnn::new(CellKind::Gru, StackedDims { n_u: 1, hidden: 2, layers: 1, n_y: 1 }, 0)
            .unwrap();
    let cfg = TrainConfig { epochs: 1, window_len: 100, washout: 10, ..TrainConfig::default() };
    let mut t = Trainer::new();
    assert!(matches!(
        t.train(&mut model, &train2, &train, &cfg, &mut |_| {}),
        Err(RnnError::ShapeMismatch { .. })
    ));
    let bad = TrainConfig { washout: 100, ..cfg.clone() };
    assert!(matches!(
        t.train(&mut model, &train, &train, &bad, &mut |_| {}),
        Err(RnnError::InvalidConfig { field: "washout", .. })
    ));
    let long = TrainConfig { window_len: 500, washout: 10, ..cfg.clone() };
    assert!(matches!(
        t.train(&mut model, &train, &train, &long, &mut |_| {}),
        Err(RnnError::TooShort { .. })
    ));
    assert!(matches!(
        StackedRnn::new(CellKind::Lstm, StackedDims { n_u: 1, hidden: 0, layers: 1, n_y: 1 }, 0),
        Err(RnnError::InvalidConfig { .. })
    ));
    let mut other =
        StackedRnn::new(CellKind::Gru, StackedDims { n_u: 1, hidden: 3, layers: 1, n_y: 1 }, 0)
            .unwrap();
    let bytes = model.to_safetensors_bytes().unwrap();
    assert!(matches!(other.load_safetensors_bytes(&bytes), Err(RnnError::Param { .. })));
    assert!(matches!(other.load_safetensors_bytes(b"garbage"), Err(RnnError::SafeTensors(_))));
}
