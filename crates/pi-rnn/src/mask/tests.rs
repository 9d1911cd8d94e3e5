//! Tests of identification and metrics on data with gaps: a gap never enters a window or a
//! metric, the amount masked is reported, gap-free data give the unmasked results bit for bit.

use dhs_graph::generate::{GenConfig, random_network};
use dhs_graph::{Network, reduce};

use super::*;
use crate::tests::{identify_config, teacher_rows};
use crate::{Identified, free_run_metrics, model_file};

/// The teacher data of the pi-rnn tests on a generated 3-load network, `n_rows` rows.
fn teacher(n_rows: usize) -> (Network, Table) {
    let net = random_network(&GenConfig {
        n_nodes: 6,
        n_loads: 3,
        n_extra_loops: 0,
        n_bidirectional: 0,
        seed: 3,
    });
    let file = model_file(&net, &reduce(&net), &identify_config().model, 300.0, 7).unwrap();
    let table = teacher_rows(file, n_rows, [600.0, 140.0], [300.0, 100.0]);
    (net, table)
}

/// The table with the cells of `column` in `rows` replaced by `fill` (NaN: missing).
fn with_cells(table: &Table, column: &str, rows: &[usize], fill: f64) -> Table {
    let (columns, mut data) = table.clone().into_parts();
    let c = columns.iter().position(|n| n == column).unwrap();
    for &r in rows {
        data[r * columns.len() + c] = fill;
    }
    Table::with_missing(columns, data).unwrap()
}

fn identify(net: &Network, table: &Table) -> Identified {
    crate::identify(net, table, &identify_config(), 5, &mut |_| {}).unwrap()
}

#[test]
fn valid_rows_need_every_model_signal_including_ptot() {
    let (_, table) = teacher(20);
    let ids = dhs_signals::demand_ids(table.columns());
    let gap = with_cells(&table, &format!("P_{}", ids[1]), &[4], f64::NAN);
    let names = vec![format!("Ptot_{}", ids[0])];
    let v = valid_rows(&gap, &names, 0..20).unwrap();
    assert_eq!(v.iter().filter(|x| !**x).count(), 1);
    assert!(!v[4], "Ptot of another load sums the missing demand");
    assert_eq!(valid_rows(&gap, &[format!("P_{}", ids[0])], 0..20).unwrap(), vec![true; 20]);
    assert!(gap.has_missing() && !table.has_missing());
    // Values out of the data CSV's physical ranges are refused, naming row and column.
    let cols = vec!["time_s".to_string(), "T0s".into(), "P_1".into()];
    let t = Table::with_missing(cols, vec![0.0, 75.0, f64::NAN, 300.0, -500.0, 1.0]).unwrap();
    let e = t.check_ranges().unwrap_err().to_string();
    assert!(e.contains("row 2: column `T0s`") && e.contains("out of range"), "{e}");
    // time_s may not be missing.
    let (columns, mut data) = table.clone().into_parts();
    data[0] = f64::NAN;
    assert!(Table::with_missing(columns, data).is_err());
}

#[test]
fn training_report_counts_rows_of_gap_free_windows() {
    // Rows 0..20, window 5, starts 0..15; rows 7 and 12 missing: runs 0..7, 8..12, 13..20.
    let mut valid = vec![true; 20];
    valid[7] = false;
    valid[12] = false;
    let r = training_report(&valid, 5);
    // Starts 0..=2 cover 0..7; run 8..12 is too short; run 13..20 has starts 13, 14 (< 15),
    // covering 13..19 (row 19 only by start 15, which the trainer never draws).
    assert_eq!(r, MaskReport { rows: 20, missing_rows: 2, runs: 3, used_rows: 7 + 6 });
    let m = metrics_report(&valid, 2, 3);
    assert_eq!(m, MaskReport { rows: 20, missing_rows: 2, runs: 3, used_rows: 5 + 2 + 5 });
}

/// On gap-free data the masked metrics are the unmasked ones, bit for bit; with a gap the
/// values in the gap do not matter (NaN or 1e6 give the same metrics), and the metrics are
/// those of the two runs stacked.
#[test]
fn masked_metrics_ignore_the_gap_and_equal_unmasked_without_one() {
    let (net, table) = teacher(400);
    let out = identify(&net, &table);
    let file = &out.file.file;
    let (u, y) = crate::normalised_io(file, &table, 340..400).unwrap();
    let all = vec![true; 60];
    let (plain, p_plain) = free_run_metrics(&out.model, &file.outputs, &u, &y, 8).unwrap();
    let (masked, p_masked) =
        crate::free_run_metrics_masked(&out.model, &file.outputs, &u, &y, &all, 8).unwrap();
    assert_eq!(p_plain, p_masked);
    assert_eq!(
        (plain.fit_mean, plain.r2_min, plain.r2_max, &plain.per_output),
        (masked.fit_mean, masked.r2_min, masked.r2_max, &masked.per_output)
    );
    assert_eq!(
        masked.masked,
        Some(MaskReport { rows: 60, missing_rows: 0, runs: 1, used_rows: 52 })
    );

    let mut valid = all.clone();
    valid[30] = false;
    let metric = |fill: f64| {
        let (mut u, mut y) = (u.clone(), y.clone());
        let (n_u, n_y) = (file.inputs.len(), file.outputs.len());
        u[30 * n_u..31 * n_u].fill(fill);
        y[30 * n_y..31 * n_y].fill(fill);
        crate::free_run_metrics_masked(&out.model, &file.outputs, &u, &y, &valid, 8).unwrap()
    };
    let (m_nan, p_nan) = metric(f64::NAN);
    let (m_big, _) = metric(1e6);
    assert_eq!(m_nan, m_big);
    assert!(m_nan.fit_mean.is_finite());
    assert_eq!(m_nan.masked.unwrap().used_rows, (30 - 8) + (29 - 8));
    // Run 31..60 starts from a zero state: its predictions are those of its own free run.
    let n_y = file.outputs.len();
    let (_, p_run) = free_run_metrics(
        &out.model,
        &file.outputs,
        &u[31 * file.inputs.len()..],
        &y[31 * n_y..],
        8,
    )
    .unwrap();
    assert_eq!(&p_nan[31 * n_y..], &p_run[..]);
    assert!(p_nan[30 * n_y].is_nan());
}

/// Identification on data with gaps (NaN in the gap: a value that leaked into a window, a
/// statistic or a metric would make it NaN): every epoch's loss and validation FIT are
/// finite, the statistics are those of the valid rows, the reports are recorded; a table
/// with no missing value built by `Table::with_missing` identifies exactly as
/// `Table::new`'s.
#[test]
fn identification_masks_gaps_and_reports_them() {
    let (net, table) = teacher(400);
    let gap_rows: Vec<usize> = (100..110).chain([300, 350]).collect();
    let t0s = "T0s";
    let nan = identify(&net, &with_cells(&table, t0s, &gap_rows, f64::NAN));
    assert_eq!(nan.report.history.len(), 3);
    assert!(nan.report.history.iter().all(|h| h.train_loss.is_finite() && h.val_fit.is_finite()));
    assert!(nan.test.fit_mean.is_finite());
    let masked = nan.file.masked.expect("masked report");
    assert_eq!(masked.train, training_report(&mask_of(&gap_rows, 0, 280), 30));
    assert_eq!(
        (masked.train.missing_rows, masked.val.missing_rows, masked.test.missing_rows),
        (10, 1, 1)
    );
    assert_eq!(nan.test.masked, Some(masked.test));
    assert_eq!(masked.test.used_rows, (350 - 340 - 8) + (400 - 351 - 8));
    // The statistics of T0s are those of its valid training rows.
    let valid_t0s: Vec<f64> = (0..280)
        .filter(|r| !gap_rows.contains(r))
        .map(|r| table.signal(t0s, r..r + 1).unwrap()[0])
        .collect();
    let mean = valid_t0s.iter().sum::<f64>() / valid_t0s.len() as f64;
    assert!((nan.file.file.signals[t0s][0] - mean).abs() < 1e-9 * mean);

    // Gap-free data through with_missing: the unmasked identification, bit for bit.
    let (columns, data) = table.clone().into_parts();
    let same = identify(&net, &Table::with_missing(columns, data).unwrap());
    let plain = identify(&net, &table);
    assert_eq!(same.model_json().unwrap(), plain.model_json().unwrap());
    assert_eq!(same.safetensors().unwrap(), plain.safetensors().unwrap());
    assert!(plain.file.masked.is_none() && plain.test.masked.is_none());
}

fn mask_of(missing: &[usize], a: usize, b: usize) -> Vec<bool> {
    (a..b).map(|r| !missing.contains(&r)).collect()
}

/// Too few gap-free samples for one window, or for a scored run, is a clear error naming
/// the block; the linear kinds refuse data with gaps.
#[test]
fn too_short_gap_free_data_are_clear_errors() {
    let (net, table) = teacher(400);
    // A gap every 25 rows: no run of 31 rows for a window of 30.
    let rows: Vec<usize> = (0..400).step_by(25).collect();
    let e = crate::identify(
        &net,
        &with_cells(&table, "T0s", &rows, f64::NAN),
        &identify_config(),
        1,
        &mut |_| {},
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("training block (rows 0..280) has no run of 31 samples"), "{e}");
    let rows: Vec<usize> = (280..400).step_by(9).collect();
    let e = crate::identify(
        &net,
        &with_cells(&table, "T0s", &rows, f64::NAN),
        &identify_config(),
        1,
        &mut |_| {},
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("validation block (rows 280..340) has no run of 10 samples"), "{e}");
}
