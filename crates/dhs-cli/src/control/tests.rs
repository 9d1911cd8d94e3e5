//! Tests of the control command's file handling (the closed loop itself is tested in
//! `dhs-control`): errors name the file, a rule-based day on the tiny fixture writes both
//! outputs, and the summary on disk reads back as the library's typed summary.

use std::path::{Path, PathBuf};

use super::*;
use crate::test_support::write_tiny_model;

/// The repository root (two levels above the crate's directory).
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn model_directory_errors_name_the_file() {
    let tmp = tempfile::tempdir().expect("temporary directory");
    let dir = tmp.path();
    write_tiny_model(dir);
    let m = load_model(dir, None).expect("model directory loads");
    assert!(m.description.starts_with("gru (4 states) from "), "{}", m.description);
    std::fs::remove_file(dir.join("model.safetensors")).expect("remove");
    let msg = load_model(dir, None).expect_err("missing weights").to_string();
    assert!(msg.contains("model.safetensors"), "{msg}");
    let json = dir.join("model.json");
    let text = std::fs::read_to_string(&json).expect("json");
    std::fs::write(&json, text.replace("\"gru\"", "\"pi_gru\"")).expect("write");
    std::fs::write(dir.join("model.safetensors"), b"").expect("write");
    let msg = format!("{:#}", load_model(dir, None).expect_err("pi kind"));
    assert!(msg.contains("model.json"), "{msg}");
}

/// The tiny fixture's rule-based day through the command's function: both files written, the
/// summary on disk equals the returned one, `steps` overrides the scenario's, and a missing
/// model for the NMPC or a bad scenario field are one-line errors naming the file.
#[test]
fn control_day_writes_its_files_and_errors_name_the_file() {
    let tmp = tempfile::tempdir().expect("temporary directory");
    let net = root().join("tests/fixtures/tiny/network.toml");
    let sc = root().join("tests/fixtures/tiny/control/scenario.toml");
    let out = tmp.path().join("rule");
    let s = control_day(
        &net,
        &sc,
        ControllerKind::Rule,
        None,
        &Adjust { steps: Some(6), ..Adjust::default() },
        &out,
    )
    .expect("rule day");
    assert_eq!((s.steps, s.controller.as_str(), s.model.as_str()), (6, "rule", "none"));
    let text = std::fs::read_to_string(out.join("summary.json")).expect("summary");
    let back: dhs_control::DaySummary = serde_json::from_str(&text).expect("typed summary");
    assert_eq!(back, s);
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).expect("trajectory");
    assert_eq!(csv.lines().count(), 7);
    let e = control_day(&net, &sc, ControllerKind::Nmpc, None, &Adjust::default(), &out)
        .expect_err("no model");
    assert!(e.to_string().contains("--model"), "{e}");
    let bad = tmp.path().join("bad.toml");
    let text = std::fs::read_to_string(&sc).expect("scenario");
    std::fs::write(&bad, text.replacen("steps = 12\n", "steps = 0\n", 1)).expect("write");
    std::fs::copy(sc.with_file_name("day.csv"), tmp.path().join("day.csv")).expect("copy day");
    let e = format!(
        "{:#}",
        read_scenario(&bad, &crate::csvio::read_network(&net).unwrap()).err().expect("steps = 0")
    );
    assert!(e.contains("bad.toml") && e.contains("`steps`"), "{e}");
    assert!(!e.contains('\n'), "one line: {e}");
}

/// The heating curve through the command's function on a two-day profile with an outdoor
/// temperature: `--tune` writes the tuning record, the day runs with the shift found (its
/// violation of the lower bound is zero), and the summary names the policy.
#[test]
fn heating_curve_day_with_tuning() {
    let tmp = tempfile::tempdir().expect("temporary directory");
    let net = root().join("tests/fixtures/tiny/network.toml");
    let text = std::fs::read_to_string(root().join("tests/fixtures/tiny/control/scenario.toml"))
        .expect("scenario")
        .replacen("steps = 12\n", "steps = 576\nstart = \"12-31\"\n", 1)
        .replacen(
            "[nmpc]",
            "[heating_curve]\npoints = [[-10.0, 90.0], [15.0, 66.0]]\nt_out_filter_h = 2.0\n\n[nmpc]",
            1,
        );
    let sc = tmp.path().join("scenario.toml");
    std::fs::write(&sc, text).expect("write scenario");
    let day = "hour,price_eur_mwh,demand_frac_1,demand_frac_2,T_out\n".to_string()
        + &(0..48)
            .map(|h| format!("{h},{},0.6,0.7,{}\n", 60 + h % 24, 12.0 - (h % 24) as f64 / 4.0))
            .collect::<String>();
    std::fs::write(tmp.path().join("day.csv"), day).expect("write day");
    let out = tmp.path().join("hc");
    let adjust = Adjust { tune_heating_curve: true, ..Adjust::default() };
    let s = control_day(&net, &sc, ControllerKind::HeatingCurve, None, &adjust, &out)
        .expect("heating-curve days");
    assert_eq!((s.steps, s.controller.as_str()), (576, "heating_curve"));
    assert_eq!(s.violation_ts_low_kh, 0.0);
    let t: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("heating_curve_tuning.json")).expect("tuning file"),
    )
    .expect("json");
    let shift = t["shift_k"].as_f64().expect("shift_k");
    assert!((-20.0..=30.0).contains(&shift), "{shift}");
    assert!(t["trials"].as_array().expect("trials").len() >= 2);
    // A part: the second day of the period (01-01 after 12-31; the fixture's days are 4 h,
    // 48 samples), after the rule-based pre-run over the samples before it; a part past the
    // period's end (12 days) is an error.
    let part = tmp.path().join("part");
    let adjust = Adjust { part: Some(("01-01", 1)), ..Adjust::default() };
    let p =
        control_day(&net, &sc, ControllerKind::HeatingCurve, None, &adjust, &part).expect("part");
    assert_eq!(p.steps, 48);
    let rows = std::fs::read_to_string(part.join("trajectory.csv")).expect("trajectory");
    let price_col = rows.lines().next().unwrap().split(',').position(|c| c == "price_eur_mwh");
    let first_price: f64 =
        rows.lines().nth(1).unwrap().split(',').nth(price_col.unwrap()).unwrap().parse().unwrap();
    assert_eq!(first_price, 64.0, "hour 4 of the profile");
    let adjust = Adjust { part: Some(("12-31", 13)), ..Adjust::default() };
    let e = control_day(&net, &sc, ControllerKind::HeatingCurve, None, &adjust, &part)
        .expect_err("past the end");
    assert!(format!("{e:#}").contains("day.csv: the profile covers 12-31"), "{e:#}");
    assert!(format!("{e:#}").contains("01-12 is not in it"), "{e:#}");
    let plain = tmp.path().join("plain");
    let e = control_day(
        &net,
        &root().join("tests/fixtures/tiny/control/scenario.toml"),
        ControllerKind::HeatingCurve,
        None,
        &Adjust::default(),
        &plain,
    )
    .expect_err("no [heating_curve]");
    assert!(format!("{e:#}").contains("[heating_curve]"), "{e:#}");
}

/// The committed season scenarios read with their profiles: 212 days from 1 October, the
/// heating curve and the outdoor and ground temperatures present, the forecaster, the
/// market price.
#[test]
fn the_committed_season_scenarios_read() {
    let net = crate::csvio::read_network(&root().join("configs/aroma.toml")).expect("aroma");
    for name in ["season_hof.toml", "season_mannheim.toml"] {
        let files =
            read_scenario(&root().join("configs/control").join(name), &net).expect("season");
        let (sc, p) = (&files.scenario, &files.profile);
        assert_eq!(p.days(288), Some(212), "{name}");
        assert_eq!((sc.steps, sc.start.as_deref()), (212 * 288, Some("10-01")), "{name}");
        assert!(sc.heating_curve.is_some(), "{name}");
        assert!(p.t_out_c(0).is_some() && p.t_ground_c(0).is_some(), "{name}");
        // the day-ahead forecaster, and the market price of 2018 by calendar hour: 1 October
        // 00:00 and 1 January 00:00 (+01:00) of datasets/prices/smard_2018_de_day_ahead.csv
        assert_eq!(sc.forecast.kind, dhs_control::ForecastKind::Model, "{name}");
        assert_eq!((sc.forecast.fit_days, sc.forecast.year), (Some(61), Some(2010)), "{name}");
        assert_eq!((p.price(0), p.price(92 * 288)), (56.1, -5.27), "{name}");
    }
}

/// A back-off change replaces the scenario's whole back-off: the committed scenario's adaptive
/// margins are kept without one, dropped by `--no-margin` (`backoff_ts_min_k = 0`), and
/// replaced (not stacked) by a fixed margin or the model quantile.
#[test]
fn a_backoff_change_replaces_the_scenarios_whole_backoff() {
    let text = std::fs::read_to_string(root().join("configs/control/aroma_day.toml"))
        .expect("committed scenario");
    let committed = dhs_control::Scenario::from_toml_str(&text).expect("scenario");
    let level = committed.backoff.adaptive.map(|a| a.level);
    assert_eq!(level, Some(0.95), "the committed scenario's adaptive margins");
    let adjusted = |adjust: Adjust<'_>| {
        let mut sc = committed.clone();
        adjust.apply(&mut sc);
        (sc.backoff.ts_min_k, sc.backoff.model_quantile, sc.backoff.adaptive.map(|a| a.level))
    };
    assert_eq!(adjusted(Adjust::default()), (0.0, None, Some(0.95)));
    let none = Adjust { backoff_ts_min_k: Some(0.0), ..Adjust::default() };
    assert_eq!(adjusted(none), (0.0, None, None));
    let fixed = Adjust { backoff_ts_min_k: Some(0.5), ..Adjust::default() };
    assert_eq!(adjusted(fixed), (0.5, None, None));
    let quantile = Adjust { backoff_model_quantile: Some(0.9), ..Adjust::default() };
    assert_eq!(adjusted(quantile), (0.0, Some(0.9), None));
    let other = nmpc::AdaptiveConfig { level: 0.9, ..committed.backoff.adaptive.expect("margins") };
    let adaptive = Adjust { backoff_adaptive: Some(other), ..Adjust::default() };
    assert_eq!(adjusted(adaptive), (0.0, None, Some(0.9)));
}

/// A season scenario whose profile does not cover the run: `--start` after the season's
/// end, a part running past it, one before its start, and `steps` longer than the profile.
/// Each is one error naming the profile file and the first calendar day it lacks, and
/// nothing is written.
#[test]
fn a_run_outside_its_profile_names_the_file_and_the_day() {
    let tmp = tempfile::tempdir().expect("temporary directory");
    let net = root().join("configs/aroma.toml");
    let sc = root().join("configs/control/season_hof.toml");
    let out = tmp.path().join("out");
    for (from, days, want) in [
        ("04-25", 10, "`--start 04-25 --days 10` runs 04-25 … 05-04, and 05-01 is not in it"),
        ("05-03", 1, "`--start 05-03 --days 1` runs 05-03 … 05-03, and 05-03 is not in it"),
        ("09-20", 2, "runs 09-20 … 09-21, and 09-20 is not in it"),
    ] {
        let adjust = Adjust { part: Some((from, days)), ..Adjust::default() };
        let e = control_day(&net, &sc, ControllerKind::Rule, None, &adjust, &out)
            .expect_err(from)
            .to_string();
        assert!(
            e.contains("season_hof_aroma.csv: the profile covers 10-01 … 04-30 (212 days)"),
            "{e}"
        );
        assert!(e.contains(want), "{e}");
        assert!(!out.exists(), "{from}: something was written");
    }
    let adjust = Adjust { steps: Some(213 * 288), ..Adjust::default() };
    let e = control_day(&net, &sc, ControllerKind::Rule, None, &adjust, &out)
        .expect_err("too many steps")
        .to_string();
    assert!(e.contains("`steps` = 61344 of") && e.contains("05-01 is not in it"), "{e}");
    assert!(!out.exists());
}
