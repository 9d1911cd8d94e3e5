//! `cargo xtask reproduce-paper --study` on the tiny season study
//! (`tests/fixtures/tiny/season/study.toml`: the tiny network, three "days" of 4 hours, the
//! tiny PI-GRU, the baselines over two days and the NMPC on one in two variants), through the
//! `xtask` library: every unit of the plan is computed once and a rerun computes nothing; the
//! document's tables hold the units' numbers; the cold day's figure is an SVG document; the
//! NMPC with the scenario's adaptive margins reports them and the run without does not.
//!
//! Nothing here asserts a timing.

use std::path::Path;

use serde_json::Value;

fn run(dir: &Path) -> Value {
    let mut args = xtask::ReproduceArgs::new(true);
    args.study = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/tiny/season/study.toml");
    args.out = Some(dir.join("results"));
    args.docs = Some(dir.join("docs"));
    xtask::reproduce_paper(args).expect("reproduce-paper on the tiny season study");
    let text = std::fs::read_to_string(dir.join("results/manifest.json")).expect("manifest");
    serde_json::from_str(&text).expect("manifest JSON")
}

fn summary(dir: &str) -> Value {
    let text = std::fs::read_to_string(Path::new(dir).join("summary.json")).expect("summary");
    let v: Value = serde_json::from_str(&text).expect("summary JSON");
    v["summary"].clone()
}

#[test]
fn the_tiny_season_study_runs_once_and_its_rerun_computes_nothing() {
    let tmp = tempfile::Builder::new().prefix("dhs-it-season-").tempdir().unwrap();
    let first = run(tmp.path());
    let units = first["units"].as_array().expect("units");
    let stems: Vec<&str> =
        units.iter().map(|u| u["unit"].as_str().unwrap().rsplit_once('-').unwrap().0).collect();
    assert_eq!(
        stems,
        [
            "season-data",
            "season-model",
            "season-control-a-rule",
            "season-control-a-curve",
            "season-control-a-1002-forecast",
            "season-control-a-1002-no_margin",
        ]
    );
    assert!(units.iter().all(|u| u["cached"] == false && u["provenance"].is_object()));
    let dir = |i: usize| units[i]["dir"].as_str().unwrap().to_string();
    // The baselines ran the profile's two days, the NMPC one; the margins as the variant says.
    for i in 2..4 {
        assert_eq!(summary(&dir(i))["days"].as_array().map(Vec::len), Some(2), "{}", dir(i));
    }
    let (margin, none) = (summary(&dir(4)), summary(&dir(5)));
    assert_eq!((margin["steps"].as_u64(), none["steps"].as_u64()), (Some(48), Some(48)));
    assert!(margin["ts_margins"].is_object(), "the scenario's adaptive margins: {margin}");
    assert!(none["ts_margins"].is_null(), "--no-margin: {none}");
    let tuning = std::fs::read_to_string(Path::new(&dir(3)).join("heating_curve_tuning.json"))
        .expect("the curve's commissioning");
    let shift = serde_json::from_str::<Value>(&tuning).unwrap()["shift_k"].as_f64().unwrap();

    let doc = std::fs::read_to_string(tmp.path().join("docs/tiny_season.md")).expect("document");
    for want in [
        "## The baselines: seasonal table",
        "## The NMPC on sampled weeks",
        "## The margin: with and without the adaptive back-off",
        "figures/season_cold_week_a.svg",
        &format!("| {shift:+.2} |"),
        &format!(
            "{:.3} / {:.2}",
            margin["mean_solve_s"].as_f64().unwrap(),
            margin["max_solve_s"].as_f64().unwrap()
        ),
    ] {
        assert!(doc.contains(want), "`{want}` not in the document:\n{doc}");
    }
    let svg = std::fs::read_to_string(tmp.path().join("docs/figures/season_cold_week_a.svg"))
        .expect("figure");
    assert!(svg.starts_with("<svg") && svg.contains("supply temperature of load 2"));

    // The rerun finds every unit done and writes the same document but for the run's wall time.
    let second = run(tmp.path());
    let again = second["units"].as_array().expect("units");
    assert_eq!(again.len(), units.len());
    assert!(again.iter().all(|u| u["cached"] == true), "{again:?}");
    let doc2 = std::fs::read_to_string(tmp.path().join("docs/tiny_season.md")).unwrap();
    let strip = |d: &str| {
        d.lines().filter(|l| !l.contains("Wall time of this run")).collect::<Vec<_>>().join("\n")
    };
    assert_eq!(strip(&doc), strip(&doc2));
}
