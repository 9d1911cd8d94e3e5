//! Frozen parameters ([`Trainer::with_frozen`]): they keep their value to the bit through
//! training (with and without gradient clipping), the others move, and a mask of the wrong
//! length is a shape error.

use crate::{CellKind, SeqData, StackedDims, StackedRnn, TrainConfig, TrainableModel, Trainer};

/// A two-input, two-output series: a first-order lag of a square wave and a sine.
fn series(n: usize) -> (Vec<f64>, Vec<f64>) {
    let (mut u, mut y) = (Vec::with_capacity(2 * n), Vec::with_capacity(2 * n));
    let (mut a, mut b) = (0.0, 0.0);
    for k in 0..n {
        let u0 = if (k / 17) % 2 == 0 { 1.0 } else { -1.0 };
        let u1 = (0.13 * k as f64).sin();
        a = 0.9 * a + 0.1 * u0;
        b = 0.7 * b + 0.3 * (u0 + u1);
        u.extend_from_slice(&[u0, u1]);
        y.extend_from_slice(&[a, b]);
    }
    (u, y)
}

#[track_caller]
fn check(clip: Option<f64>) {
    let (u, y) = series(400);
    let train = SeqData::new("train", &u[..2 * 300], &y[..2 * 300], 2, 2).unwrap();
    let val = SeqData::new("val", &u[2 * 300..], &y[2 * 300..], 2, 2).unwrap();
    let cfg = TrainConfig {
        epochs: 5,
        window_len: 40,
        washout: 5,
        batch_size: 2,
        seed: 7,
        grad_clip_norm: clip,
        ..TrainConfig::default()
    };
    let dims = StackedDims { n_u: 2, hidden: 3, layers: 2, n_y: 2 };
    let mut model = StackedRnn::new(CellKind::Gru, dims, 5).unwrap();
    let before = model.params().values().to_vec();
    // Freeze the first layer (every tensor named `gru.*_l0`).
    let mut mask = vec![false; before.len()];
    let store = model.params();
    for id in store.ids().filter(|&id| store.name(id).ends_with("_l0")) {
        let off = store.offset(id);
        let (r, c) = store.shape(id);
        mask[off..off + r * c].iter_mut().for_each(|m| *m = true);
    }
    assert!(mask.iter().any(|&m| m) && mask.iter().any(|&m| !m));
    let mut trainer = Trainer::new().with_frozen(mask.clone());
    let report = trainer.train(&mut model, &train, &val, &cfg, &mut |_| {}).unwrap();
    assert!(report.best_epoch > 0, "training kept the initial parameters");
    let after = model.params().values();
    for (i, (&b, &a)) in before.iter().zip(after).enumerate() {
        if mask[i] {
            assert_eq!(b.to_bits(), a.to_bits(), "frozen parameter {i} moved");
        }
    }
    let moved = before.iter().zip(after).zip(&mask).filter(|((b, a), m)| !**m && b != a).count();
    assert!(moved > 0, "no trained parameter moved");
}

#[test]
fn frozen_parameters_keep_their_values() {
    check(None);
    check(Some(0.05));
}

#[test]
fn frozen_mask_of_wrong_length_is_an_error() {
    let (u, y) = series(200);
    let train = SeqData::new("train", &u[..2 * 150], &y[..2 * 150], 2, 2).unwrap();
    let val = SeqData::new("val", &u[2 * 150..], &y[2 * 150..], 2, 2).unwrap();
    let cfg = TrainConfig { epochs: 1, window_len: 20, washout: 2, ..TrainConfig::default() };
    let dims = StackedDims { n_u: 2, hidden: 2, layers: 1, n_y: 2 };
    let mut model = StackedRnn::new(CellKind::Gru, dims, 1).unwrap();
    let err = Trainer::new().with_frozen(vec![true; 3]).train(
        &mut model,
        &train,
        &val,
        &cfg,
        &mut |_| {},
    );
    assert!(matches!(err, Err(crate::RnnError::ShapeMismatch { .. })), "{err:?}");
}
