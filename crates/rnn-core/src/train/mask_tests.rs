//! Training and validation on data with gaps ([`SeqData::with_valid`]): windows never
//! contain a missing sample, missing samples contribute nothing, and an all-valid mask
//! trains exactly as no mask.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::{CellKind, StackedDims, StackedRnn};

fn model(seed: u64) -> StackedRnn {
    StackedRnn::new(CellKind::Gru, StackedDims { n_u: 2, hidden: 3, layers: 1, n_y: 2 }, seed)
        .unwrap()
}

/// A smooth two-input, two-output series of `t` samples.
fn series(t: usize) -> (Vec<f64>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let u: Vec<f64> = (0..2 * t).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut y = vec![0.0; 2 * t];
    for k in 1..t {
        y[2 * k] = 0.8 * y[2 * (k - 1)] + 0.3 * u[2 * k];
        y[2 * k + 1] = 0.5 * y[2 * (k - 1) + 1] - 0.2 * u[2 * k + 1] + 0.1 * u[2 * k];
    }
    (u, y)
}

fn cfg() -> TrainConfig {
    TrainConfig {
        epochs: 3,
        window_len: 12,
        windows_per_epoch: Some(8),
        washout: 3,
        batch_size: 4,
        seed: 9,
        ..TrainConfig::default()
    }
}

/// Segments and window starts of a hand-made mask: samples 5 and 20..=22 missing, windows
/// of 4 from `0..T − 4`.
#[test]
fn window_starts_avoid_every_missing_sample() {
    let (u, y) = series(30);
    let mut valid = vec![true; 30];
    valid[5] = false;
    valid[20..23].iter_mut().for_each(|v| *v = false);
    let d = SeqData::with_valid("d", &u, &y, 2, 2, &valid).unwrap();
    assert_eq!(d.segments(), [0..5, 6..20, 23..30]);
    let starts = d.window_starts(4);
    let expected: Vec<usize> = (0..26).filter(|&s| (s..s + 4).all(|k| valid[k])).collect();
    assert_eq!(starts, expected);
    assert_eq!(starts, [0, 1, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 23, 24, 25]);
    // No mask: every start of the trainer's range.
    let plain = SeqData::new("d", &u, &y, 2, 2).unwrap();
    assert_eq!(plain.window_starts(4), (0..26).collect::<Vec<_>>());
    assert_eq!(plain.segments(), std::iter::once(0..30).collect::<Vec<_>>());
}

/// Missing samples contribute nothing: the same data with the gap holding NaN or holding
/// huge finite values train to the same parameters, bit for bit, and the loss stays finite
/// (a NaN that leaked into a window would make it NaN). Validation on the masked block
/// likewise sees only its runs.
#[test]
fn masked_samples_contribute_nothing_to_loss_or_validation() {
    let (u, y) = series(200);
    let mut valid = [true; 200];
    valid[60..75].iter_mut().for_each(|v| *v = false);
    valid[130] = false;
    let with_gap = |fill: f64| {
        let (mut u, mut y) = (u.clone(), y.clone());
        for k in (0..200).filter(|&k| !valid[k]) {
            u[2 * k..2 * k + 2].fill(fill);
            y[2 * k..2 * k + 2].fill(fill);
        }
        (u, y)
    };
    let (u_nan, y_nan) = with_gap(f64::NAN);
    let (u_big, y_big) = with_gap(1e6);
    let run = |u: &[f64], y: &[f64]| {
        let train = SeqData::with_valid("train", &u[..280], &y[..280], 2, 2, &valid[..140]);
        let val = SeqData::with_valid("val", &u[280..], &y[280..], 2, 2, &valid[140..]);
        let mut m = model(3);
        let report = train_model(&mut m, &train.unwrap(), &val.unwrap());
        (m.params().values().to_vec(), report)
    };
    let (p_nan, r_nan) = run(&u_nan, &y_nan);
    let (p_big, r_big) = run(&u_big, &y_big);
    assert_eq!(p_nan, p_big);
    assert!(r_nan.history.iter().all(|h| h.train_loss.is_finite() && h.val_fit.is_finite()));
    assert_eq!(r_nan.history.len(), 3);
    for (a, b) in r_nan.history.iter().zip(&r_big.history) {
        assert_eq!((a.train_loss, a.val_loss, a.val_fit), (b.train_loss, b.val_loss, b.val_fit));
    }

    // A mini-batch over a window that holds a missing sample is refused, not trained on.
    let train =
        SeqData::with_valid("train", &u_nan[..280], &y_nan[..280], 2, 2, &valid[..140]).unwrap();
    let mut trainer = Trainer::new();
    let e = trainer.batch_loss(&model(3), &train, &[55], &cfg()).expect_err("window over a gap");
    assert!(e.to_string().contains("missing sample 60"), "{e}");
}

fn train_model(m: &mut StackedRnn, train: &SeqData<'_>, val: &SeqData<'_>) -> TrainReport {
    Trainer::new().train(m, train, val, &cfg(), &mut |_| {}).unwrap()
}

/// An all-valid mask trains and validates exactly as no mask (the regular data path).
#[test]
fn all_valid_mask_is_bit_identical_to_no_mask() {
    let (u, y) = series(150);
    let valid = [true; 150];
    let run = |masked: bool| {
        let (tu, ty, vu, vy) = (&u[..200], &y[..200], &u[200..], &y[200..]);
        let (train, val) = if masked {
            (
                SeqData::with_valid("t", tu, ty, 2, 2, &valid[..100]).unwrap(),
                SeqData::with_valid("v", vu, vy, 2, 2, &valid[100..]).unwrap(),
            )
        } else {
            (SeqData::new("t", tu, ty, 2, 2).unwrap(), SeqData::new("v", vu, vy, 2, 2).unwrap())
        };
        let mut m = model(4);
        let r = train_model(&mut m, &train, &val);
        (m.params().values().to_vec(), r.history.iter().map(|h| h.val_fit).collect::<Vec<_>>())
    };
    assert_eq!(run(true), run(false));
}

/// The masked validation FIT is the FIT of each run's free run (from a zero state, after
/// its own washout), stacked: computed here run by run through the unmasked evaluation.
#[test]
fn masked_validation_is_runs_stacked() {
    let (u, y) = series(60);
    let mut valid = vec![true; 60];
    valid[25] = false; // runs 0..25 and 26..60
    valid[58] = false; // and 59..60, shorter than the washout: not scored
    let m = model(2);
    let mut trainer = Trainer::new();
    let data = SeqData::with_valid("v", &u, &y, 2, 2, &valid).unwrap();
    let mut pred = Vec::new();
    let (mse, fit_masked) = trainer.evaluate(&m, &data, 3, &mut pred).unwrap();
    let (mut ys, mut ps) = (Vec::new(), Vec::new());
    for r in [0..25, 26..58] {
        let part = SeqData::new("p", &u[2 * r.start..2 * r.end], &y[2 * r.start..2 * r.end], 2, 2)
            .unwrap();
        let mut p = Vec::new();
        trainer.evaluate(&m, &part, 3, &mut p).unwrap();
        assert_eq!(&pred[2 * r.start..2 * r.end], &p[..]);
        ys.extend_from_slice(&part.y()[6..]);
        ps.extend_from_slice(&p[6..]);
    }
    assert_eq!(fit_masked, crate::fit(&ys, &ps, 2).unwrap());
    let mse_hand =
        ps.iter().zip(&ys).map(|(a, b)| (a - b) * (a - b)).sum::<f64>() / ps.len() as f64;
    assert_eq!(mse, mse_hand);
    assert!(pred[2 * 25].is_nan() && pred[2 * 58].is_nan() && pred[2 * 59].is_nan());
    // Nothing long enough: a clear error.
    let short = vec![true, true, false, true, true, false];
    let d = SeqData::with_valid("v", &u[..12], &y[..12], 2, 2, &short).unwrap();
    let e = trainer.evaluate(&m, &d, 3, &mut pred).expect_err("no run beyond the washout");
    assert!(e.to_string().contains("without a missing sample"), "{e}");
}
