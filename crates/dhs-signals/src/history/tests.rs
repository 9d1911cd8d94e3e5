//! Tests of the history reader and of the resampling rule on hand-made series.

use super::*;

#[track_caller]
fn check_resampled(text: &str, tau_s: f64, max_gap_s: f64, expected: &[&[f64]]) -> Resampled {
    let h = History::from_csv_str(text).expect("valid history");
    let r = h.resample(tau_s, max_gap_s).expect("resampled");
    let n = r.columns.len();
    assert_eq!(r.values.len(), expected.len() * n, "rows of {:?}", r.values);
    for (k, row) in expected.iter().enumerate() {
        for (c, &e) in row.iter().enumerate() {
            let v = r.values[k * n + c];
            let same = (e.is_nan() && v.is_nan()) || (v - e).abs() <= 1e-12 * e.abs().max(1.0);
            assert!(same, "row {k}, column {}: {v} != {e}", r.columns[c]);
        }
    }
    r
}

/// The same instant written in three offsets: 10:00Z = 11:00+01:00 = 04:30-05:30.
#[test]
fn iso_time_offsets_and_forms() {
    let z = parse_iso_time("2024-01-15T10:00:00Z").unwrap();
    assert_eq!(z, ((days_from(2024, 1, 15) * 86400 + 36000) as f64, Some(0)));
    for s in ["2024-01-15T11:00:00+01:00", "2024-01-15T04:30-05:30", "2024-01-15 11:00+0100"] {
        assert_eq!(parse_iso_time(s).unwrap().0, z.0, "{s}");
    }
    assert_eq!(parse_iso_time("2024-01-15T12:00+02").unwrap().0, z.0);
    // No offset: read as UTC; fractional seconds kept.
    assert_eq!(parse_iso_time("2024-01-15T10:00:00").unwrap(), (z.0, None));
    assert_eq!(parse_iso_time("2024-01-15T10:00:07.25Z").unwrap().0, z.0 + 7.25);
    // Across midnight and a leap day.
    assert_eq!(
        parse_iso_time("2024-03-01T00:30+01:00").unwrap().0,
        parse_iso_time("2024-02-29T23:30Z").unwrap().0
    );
    for bad in ["2024-13-01T00:00Z", "2023-02-29T00:00Z", "2024-01-01T24:00Z", "2024-01-01", "x"] {
        assert!(parse_iso_time(bad).is_err(), "{bad}");
    }
    assert_eq!(format_iso_time(z.0 as i64, 60), "2024-01-15T11:00:00+01:00");
    assert_eq!(format_iso_time(z.0 as i64, 0), "2024-01-15T10:00:00Z");
    assert_eq!(parse_iso_time(&format_iso_time(z.0 as i64 + 59, -330)).unwrap().0, z.0 + 59.0);
}

fn days_from(y: i32, m: u32, d: u32) -> i64 {
    crate::weather::days_from_civil(y, m, d)
}

/// A daylight-saving switch (offset +02:00 to +01:00) keeps the UTC stamps 5 min apart and
/// resamples into consecutive bins.
#[test]
fn daylight_saving_switch_is_continuous() {
    let text = "time,T0s\n2023-10-29T02:55:00+02:00,70\n2023-10-29T02:00:00+01:00,71\n\
                2023-10-29T02:05:00+01:00,72\n";
    let h = History::from_csv_str(text).unwrap();
    assert_eq!(h.time_column(), TimeColumn::Iso);
    assert_eq!(h.time_s()[1] - h.time_s()[0], 300.0);
    let t0 = h.time_s()[0];
    check_resampled(text, 300.0, 0.0, &[&[t0, 70.0], &[t0 + 300.0, 71.0], &[t0 + 600.0, 72.0]]);
}

/// Irregular spacing: bin [0, 300) holds 10 and 20 (mean 15), bin [300, 600) holds 40 at
/// 599.5 s, bin [600, 900) 50 at exactly 600 s (a bin is closed at its start).
#[test]
fn irregular_samples_average_within_their_bin() {
    let text = "time_s,T0s,P_1\n0,10,1\n250,20,3\n599.5,40,\n600,50,7\n";
    let r = check_resampled(
        text,
        300.0,
        0.0,
        &[&[0.0, 15.0, 2.0], &[300.0, 40.0, f64::NAN], &[600.0, 50.0, 7.0]],
    );
    assert_eq!(r.columns, ["time_s", "T0s", "P_1"]);
    let rep = r.report;
    assert_eq!((rep.source_rows, rep.bins, rep.empty_cells, rep.missing_cells), (4, 3, 1, 1));
    assert_eq!(rep.rows_with_missing, 1);
    // The empty cell of P_1 lies between two filled bins: a max gap of one bin fills it
    // halfway between 2 and 7.
    let r = check_resampled(
        text,
        300.0,
        300.0,
        &[&[0.0, 15.0, 2.0], &[300.0, 40.0, 4.5], &[600.0, 50.0, 7.0]],
    );
    assert_eq!((r.report.interpolated_cells, r.report.missing_cells), (1, 0));
}

/// Gaps at τ = 60 s: no stamp in bin 2 ([120, 180)), an empty T0s at 200 s (bin 3), a run
/// of four empty T0r cells (bins 5..=8) and an empty first T0r. With max_gap_s = 120 (two
/// bins): T0s's two-bin gap between 2 and 4 is interpolated (2 + 2/3, 3 + 1/3), T0r's
/// one-bin gap between 5 and 6 gives 5.5; the four-bin run and the leading cell stay missing.
#[test]
fn short_gaps_interpolate_long_gaps_and_ends_stay_missing() {
    let text = "time_s,T0s,T0r\n0,1,\n60,2,5\n\n200,,6\n240,4,7\n300,5,\n360,6,\n420,7,\n\
                480,8,\n540,9,20\n";
    let nan = f64::NAN;
    let r = check_resampled(
        text,
        60.0,
        120.0,
        &[
            &[0.0, 1.0, nan],
            &[60.0, 2.0, 5.0],
            &[120.0, 2.0 + 2.0 / 3.0, 5.5],
            &[180.0, 3.0 + 1.0 / 3.0, 6.0],
            &[240.0, 4.0, 7.0],
            &[300.0, 5.0, nan],
            &[360.0, 6.0, nan],
            &[420.0, 7.0, nan],
            &[480.0, 8.0, nan],
            &[540.0, 9.0, 20.0],
        ],
    );
    let rep = r.report;
    assert_eq!((rep.empty_cells, rep.interpolated_cells, rep.missing_cells), (8, 3, 5));
    assert_eq!(rep.rows_with_missing, 5);
    // Without interpolation every empty bin stays missing.
    let h = History::from_csv_str(text).unwrap();
    let r0 = h.resample(60.0, 0.0).unwrap().report;
    assert_eq!((r0.interpolated_cells, r0.missing_cells), (0, 8));
    // A max gap below one bin interpolates nothing either.
    assert_eq!(h.resample(60.0, 59.0).unwrap().report, r0);
}

/// A regular series on the grid resamples to itself, bit for bit.
#[test]
fn regular_series_resamples_to_itself() {
    let mut text = String::from("time_s,T0s,P_1,Ts_1\n");
    let mut expected = Vec::new();
    for k in 0..20 {
        let (a, b, c) =
            (70.0 + 0.1 * f64::from(k), 100.0 / f64::from(k + 3), 65.0 - 0.3 * f64::from(k));
        text.push_str(&format!("{},{a:?},{b:?},{c:?}\n", 300 * k));
        expected.push(vec![f64::from(300 * k), a, b, c]);
    }
    let h = History::from_csv_str(&text).unwrap();
    let r = h.resample(300.0, DEFAULT_MAX_GAP_S).unwrap();
    let flat: Vec<f64> = expected.into_iter().flatten().collect();
    assert_eq!(r.values, flat);
    assert_eq!(r.report.empty_cells, 0);
    assert!(!is_history(&text), "a regular file stays the data CSV");
}

#[test]
fn classification_of_files() {
    assert!(is_history("time,T0s\n2024-01-01T00:00Z,70\n"));
    assert!(is_history("time_s,T0s\n0,70\n300,\n"));
    assert!(is_history("time_s,T0s\n0,70\n300,71\n700,72\n"));
    assert!(!is_history("time_s,T0s\n0,70\n300,71\n600,72\n"));
    // Unreadable numbers or a non-increasing time are left to the regular reader's errors.
    assert!(!is_history("time_s,T0s\n0,70\n300,abc\n"));
    assert!(!is_history("T0s,P_1\n70,1\n"));
}

#[track_caller]
fn check_err(text: &str, expected: &str) {
    let e = History::from_csv_str(text).expect_err(text).to_string();
    assert!(e.contains(expected), "{e:?} lacks {expected:?}");
}

#[test]
fn bad_histories_are_clear_errors() {
    check_err("time_s,T0s\n0,70\n300,71\n300,72\n", "row 3, column `time_s`: 300 is not after");
    check_err(
        "time,T0s\n2024-01-01T01:00Z,70\n2024-01-01T01:30+01:00,71\n",
        "row 2, column `time`: 2024-01-01T01:30+01:00 is not after",
    );
    check_err("time_s,T0s,flow\n0,70,1\n", "column `flow`: unknown column");
    check_err("time_s,T0s\n0,70\n300,7O\n", "row 2, column `T0s`: \"7O\" is not a finite number");
    check_err("time_s,T0s\n0,NaN\n", "row 1, column `T0s`");
    check_err("time,T0s\n2024-01-01 00:00,70\n2024-01-01T00:05Z,71\n", "mixed");
    check_err("time,T0s\nyesterday,70\n", "row 1, column `time`: \"yesterday\"");
    check_err("T0s,P_1\n70,1\n", "column `time`: missing");
    check_err("time,time_s,T0s\n", "one time column");
    check_err("time_s,T0s,T0s\n", "appears twice");
    check_err("time_s,T0s\n0,70,1\n", "row 1: 3 fields");
    check_err("time_s,T0s\n", "no data rows");
    let h = History::from_csv_str("time_s,T0s\n0,70\n").unwrap();
    assert!(h.resample(0.0, 0.0).is_err());
    assert!(h.resample(300.0, f64::NAN).is_err());
}
