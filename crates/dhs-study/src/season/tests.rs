//! The season study's plan on a tiny study (the tiny network, a three-"day" season of
//! 4-hour days; nothing is simulated or trained) and on the committed study: the units and
//! their names, which inputs each key holds, and bad studies as errors naming the field.

use std::path::{Path, PathBuf};

use super::report::calendar;
use super::{Policy, SeasonStudy, is_season_study, plan};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .nth(2)
        .expect("the crate is inside the workspace")
}

fn tiny() -> PathBuf {
    root().join("tests/fixtures/tiny")
}

/// The tiny season scenario: the tiny day's scenario on a profile of 3 days of 4 hours with
/// the outdoor and ground temperatures, from 1 October, with a heating curve.
fn scenario_text() -> String {
    let text = std::fs::read_to_string(tiny().join("control/scenario.toml")).expect("scenario");
    let text = text
        .replacen("day = \"day.csv\"", "day = \"season.csv\"\nstart = \"10-01\"", 1)
        .replacen("steps = 12\n", "steps = 144\n", 1);
    format!("{text}\n[heating_curve]\npoints = [[-7.0, 85.0], [15.0, 65.0]]\n")
}

fn profile_csv() -> String {
    let mut s = String::from("hour,price_eur_mwh,demand_frac_1,demand_frac_2,T_out,T_ground\n");
    for h in 0..12 {
        s.push_str(&format!("{h},{},0.6,0.5,{},8\n", 40 + 5 * (h % 4), h as f64 - 3.0));
    }
    s
}

/// A tiny season study in `dir` with the given weeks and `extra` lines at the top; returns
/// its path.
fn write_study(dir: &Path, top: &str, weeks: &str, quick: &str) -> PathBuf {
    let t = tiny();
    std::fs::write(dir.join("scenario.toml"), scenario_text()).unwrap();
    std::fs::write(dir.join("season.csv"), profile_csv()).unwrap();
    let study = format!(
        "kind = \"season\"\nname = \"tiny_season\"\ndocument = \"tiny_season.md\"\n\
         network = {net:?}\nmprbs = {mprbs:?}\n{top}\n\
         [model]\nlabel = \"PI-GRU\"\nconfig = {cfg:?}\ndemand = \"season.csv\"\n\
         [[climate]]\nname = \"a\"\nlabel = \"A\"\nscenario = \"scenario.toml\"\n\
         {weeks}\n\
         [[variant]]\nname = \"forecast\"\nlabel = \"NMPC\"\n\
         [[variant]]\nname = \"perfect_no_margin\"\nlabel = \"NMPC, true, no margin\"\n\
         perfect_forecast = true\nno_margin = true\n\
         [profiles.quick]\ndata_samples = 200\ndata_seed = 1\nseed = 1\nepochs = 2\n{quick}\n\
         [profiles.full]\ndata_samples = 400\ndata_seed = 1\nseed = 1\nepochs = 5\n\
         week_days = 2\n",
        net = t.join("network.toml"),
        mprbs = t.join("mprbs.toml"),
        cfg = t.join("train/pi_gru.toml"),
    );
    let path = dir.join("study.toml");
    std::fs::write(&path, study).unwrap();
    path
}

const WEEKS: &str = "[[week]]\nclimate = \"a\"\nstart = \"10-01\"\nlabel = \"first\"\nfigure = true\n\
     [[week]]\nclimate = \"a\"\nstart = \"10-02\"\nlabel = \"second\"\n";
const QUICK: &str =
    "season = { start = \"10-02\", days = 2 }\nweek_days = 1\nweeks = [\"a:10-02\"]";

#[test]
fn the_plan_lists_data_model_baselines_and_every_week_and_variant() {
    let tmp = tempfile::tempdir().unwrap();
    let path = write_study(tmp.path(), "far_load = 2", WEEKS, QUICK);
    assert!(is_season_study(&path));
    assert!(!is_season_study(&tiny().join("study.toml")));

    let full = SeasonStudy::read(&path, false).expect("full profile");
    assert_eq!((full.climates[0].start.as_str(), full.climates[0].days), ("10-01", 3));
    let p = plan(&full).expect("plan");
    let names: Vec<String> = p.all.units().iter().map(|u| u.dir_name()).collect();
    let stems: Vec<String> =
        names.iter().map(|n| n.rsplit_once('-').unwrap().0.to_string()).collect();
    assert_eq!(
        stems,
        [
            "season-data",
            "season-model",
            "season-control-a-rule",
            "season-control-a-curve",
            "season-control-a-1001-forecast",
            "season-control-a-1001-perfect_no_margin",
            "season-control-a-1002-forecast",
            "season-control-a-1002-perfect_no_margin",
        ]
    );
    let mut keys: Vec<u64> = p.all.units().iter().map(|u| u.key).collect();
    keys.sort_unstable();
    keys.dedup();
    assert_eq!(keys.len(), 8, "every unit has a key of its own");
    // The full profile's baselines run the whole profile, each NMPC run its week.
    assert!(p.baselines.iter().all(|j| j.part.is_none() && j.week.is_none()));
    assert_eq!(p.baselines[1].policy, Policy::TunedCurve);
    let parts: Vec<(String, usize)> =
        p.nmpc.iter().map(|j| j.part.clone().map(|x| (x.start, x.days)).unwrap()).collect();
    assert_eq!(parts[0], ("10-01".into(), 2));
    assert_eq!(parts[2], ("10-02".into(), 2));
    // The same study reads to the same keys.
    let again = plan(&SeasonStudy::read(&path, false).unwrap()).unwrap();
    assert!(again.all.units().iter().zip(p.all.units()).all(|(a, b)| a.key == b.key));

    // The quick profile: the baselines over its part, only its weeks, its own keys.
    let quick = SeasonStudy::read(&path, true).expect("quick profile");
    let q = plan(&quick).unwrap();
    assert_eq!(q.nmpc.len(), 2);
    assert!(q.nmpc.iter().all(|j| j.part.as_ref().unwrap().start == "10-02"));
    assert!(q.baselines.iter().all(|j| j.part.as_ref().is_some_and(|x| x.days == 2)));
    assert_ne!(q.data, p.data);
}

#[test]
fn each_key_holds_its_inputs_and_no_others() {
    let tmp = tempfile::tempdir().unwrap();
    let path = write_study(tmp.path(), "far_load = 2", WEEKS, QUICK);
    let base = plan(&SeasonStudy::read(&path, false).unwrap()).unwrap();
    // Another scenario text: every closed-loop unit is new, the data and the model are not.
    let mut study = SeasonStudy::read(&path, false).unwrap();
    study.climates[0].texts[0].push_str("\n# another comment\n");
    let other = plan(&study).unwrap();
    assert_eq!((other.data, other.model), (base.data, base.model));
    for (a, b) in
        other.baselines.iter().chain(&other.nmpc).zip(base.baselines.iter().chain(&base.nmpc))
    {
        assert_ne!(a.key, b.key, "{}", a.unit);
    }
    // Another train config: the model and the NMPC's runs are new, the baselines are not.
    let mut study = SeasonStudy::read(&path, false).unwrap();
    study.model_config_text.push_str("\n# another comment\n");
    let other = plan(&study).unwrap();
    assert_eq!(other.data, base.data);
    assert_ne!(other.model, base.model);
    assert!(other.baselines.iter().zip(&base.baselines).all(|(a, b)| a.key == b.key));
    assert!(other.nmpc.iter().zip(&base.nmpc).all(|(a, b)| a.key != b.key));
    // Another demand profile of the identification: everything downstream of the data.
    let mut study = SeasonStudy::read(&path, false).unwrap();
    study.demand_text.push('\n');
    let other = plan(&study).unwrap();
    assert_ne!(other.data, base.data);
    assert!(other.baselines.iter().zip(&base.baselines).all(|(a, b)| a.key == b.key));
}

#[test]
fn bad_season_studies_are_errors_naming_the_field() {
    let cases: [(&str, &str, &str, &str); 5] = [
        ("far_load = 9", WEEKS, QUICK, "field `far_load`: 9 is not a load"),
        (
            "far_load = 2",
            &WEEKS.replacen("climate = \"a\"", "climate = \"b\"", 1),
            QUICK,
            "climate `b` is not a `[[climate]]`",
        ),
        (
            "far_load = 2",
            WEEKS,
            "season = { start = \"10-02\", days = 2 }\nweek_days = 3\nweeks = [\"a:10-02\"]",
            "week `a:10-02`: its 3 days (`week_days` of [profiles.quick]) are not inside",
        ),
        (
            "far_load = 2",
            WEEKS,
            "season = { start = \"10-03\", days = 2 }\nweek_days = 1",
            "[profiles.quick] field `season`: 10-03 + 2 days is not inside climate `a`'s profile",
        ),
        ("far_load = 2\ncolour = 1", WEEKS, QUICK, "colour"),
    ];
    for (top, weeks, quick, want) in cases {
        let tmp = tempfile::tempdir().unwrap();
        let path = write_study(tmp.path(), top, weeks, quick);
        let e = format!("{:#}", SeasonStudy::read(&path, true).expect_err(want));
        assert!(e.contains(want), "{e}");
        assert!(e.contains("study.toml"), "names the file: {e}");
    }
}

/// The committed study reads in both profiles: the quick one a day of the cold climate in
/// every variant, the full one three weeks of seven days in four variants.
#[test]
fn the_committed_season_study_reads() {
    let path = root().join("configs/reproduce/season.toml");
    assert!(is_season_study(&path));
    let quick = plan(&SeasonStudy::read(&path, true).expect("quick")).unwrap();
    assert_eq!((quick.baselines.len(), quick.nmpc.len()), (4, 4));
    let full_study = SeasonStudy::read(&path, false).expect("full");
    let full = plan(&full_study).unwrap();
    assert_eq!((full.baselines.len(), full.nmpc.len()), (4, 12));
    assert_eq!(full_study.profile.week_days, 7);
    assert!(full.baselines.iter().all(|j| j.part.is_none()));
    for c in &full_study.climates {
        let sc = dhs_control::Scenario::from_toml_str(&c.texts[0]).unwrap();
        assert_eq!(sc.backoff.adaptive.map(|a| a.level), Some(0.95), "{}", c.name);
    }
}

#[test]
fn calendar_days_of_the_season() {
    assert_eq!(calendar("10-01", 0), (9, 1));
    assert_eq!(calendar("10-01", 77), (11, 17));
    assert_eq!(calendar("10-01", 92), (0, 1));
    assert_eq!(calendar("10-01", 211), (3, 30));
}
