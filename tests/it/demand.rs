//! `cargo xtask demand` end to end on the tiny network (the `cli` binary): the profile it
//! writes reads back as a `DayProfile` of several days with `T_out` and `T_ground`; at a
//! constant outdoor temperature equal to the design temperature each load's daily mean is its
//! design power; the per-building variation is reproducible from the seed, which the meta
//! JSON records; `generate-data --demand` drives the loads with it and `control` runs a day of
//! it; a one-year weather file is read across its year end.

use std::path::Path;
use std::process::Command;

use dhs_control::DayProfile;
use dhs_graph::Network;

const NET: &str = include_str!("../fixtures/tiny/network.toml");

fn workspace() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ is in the workspace")
}

/// Runs the CLI in `dir`; panics with its stderr unless it succeeds.
fn cli(dir: &Path, args: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_cli"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("the cli binary runs");
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
}

/// `days` days of hourly weather from 2010-01-04 00:00 (+01:00) at `t(k)` °C.
fn weather(days: usize, t: impl Fn(usize) -> f64) -> String {
    let mut s = String::from("time,T_out\n");
    for k in 0..days * 24 {
        s.push_str(&format!("2010-01-{:02}T{:02}:00+01:00,{:.1}\n", 4 + k / 24, k % 24, t(k)));
    }
    s
}

fn demand(dir: &Path, weather: &str, start: &str, days: &str, extra: &[&str], out: &str) {
    let args = [
        &["demand", "--network", "net.toml", "--weather", weather, "--start", start][..],
        &["--days", days, "--out", out],
        extra,
    ]
    .concat();
    cli(dir, &args);
}

#[test]
fn demand_writes_a_profile_of_days_scaled_to_the_design_power() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    std::fs::write(dir.join("net.toml"), NET).unwrap();
    let net = Network::from_toml_str(NET).unwrap();
    // constant −8 °C: T_geo is −8 °C on every day, the default design temperature too
    std::fs::write(dir.join("cold.csv"), weather(6, |_| -8.0)).unwrap();
    demand(dir, "cold.csv", "01-07", "3", &["--variation", "0"], "flat.csv");
    let text = std::fs::read_to_string(dir.join("flat.csv")).unwrap();
    let header = text.lines().next().unwrap();
    assert_eq!(
        header, "hour,price_eur_mwh,demand_frac_1,demand_frac_2,T_out",
        "no year, no T_ground"
    );
    assert_eq!(text.lines().count(), 1 + 72);
    let p = DayProfile::from_csv_for_network(&text, &net, 12).expect("reads as a profile");
    assert_eq!(p.len(), 3 * 288);
    assert_eq!(p.days(288), Some(3));
    assert_eq!(p.t_out_c(5), Some(-8.0));
    assert_eq!(p.t_ground_c(5), None);
    // the default price: configs/control/day.csv's hour 0 (95) and hour 23 (100), every day
    assert_eq!(p.price(0), 95.0);
    assert_eq!(p.price(288 + 23 * 12), 100.0);
    for day in 0..3 {
        for (i, design) in [100.0, 150.0].into_iter().enumerate() {
            let mean: f64 = (0..288).map(|k| p.demand(day * 288 + k)[i]).sum::<f64>() / 288.0;
            assert!((mean / design - 1.0).abs() < 2e-3, "day {day} load {i}: {mean} of {design}");
        }
    }
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("flat.meta.json")).unwrap())
            .unwrap();
    assert_eq!(meta["seed"], 1);
    assert_eq!(meta["design_t_out_c"], -8.0);
    assert_eq!(meta["loads"][0]["building_class"], "MFH");

    // the variation: seeded, recorded, different per seed and per load
    let wavy = weather(6, |k| -5.0 + (k % 24) as f64 * 0.5);
    std::fs::write(dir.join("w.csv"), &wavy).unwrap();
    demand(dir, "w.csv", "01-07", "2", &["--seed", "4"], "a.csv");
    demand(dir, "w.csv", "01-07", "2", &["--seed", "4"], "b.csv");
    demand(dir, "w.csv", "01-07", "2", &["--seed", "5"], "c.csv");
    demand(dir, "w.csv", "01-07", "2", &["--variation", "0"], "z.csv");
    let read = |f: &str| std::fs::read_to_string(dir.join(f)).unwrap();
    assert_eq!(read("a.csv"), read("b.csv"), "same seed, same bytes");
    assert_ne!(read("a.csv"), read("c.csv"));
    let meta: serde_json::Value = serde_json::from_str(&read("c.meta.json")).unwrap();
    assert_eq!(meta["seed"], 5);
    let a = DayProfile::from_csv_for_network(&read("a.csv"), &net, 1).unwrap();
    let z = DayProfile::from_csv_for_network(&read("z.csv"), &net, 1).unwrap();
    let ratio = |k: usize, i: usize| a.demand(k)[i] / z.demand(k)[i];
    assert!((0..48).any(|k| (ratio(k, 0) - ratio(k, 1)).abs() > 1e-3), "loads vary apart");
    assert!((0..48).all(|k| (ratio(k, 0) - 1.0).abs() < 0.4));

    // generate-data driven by the profile: each row's demands are the profile's hour
    let mprbs = include_str!("../fixtures/tiny/mprbs.toml");
    std::fs::write(dir.join("mprbs.toml"), mprbs).unwrap();
    let gd = ["generate-data", "--network", "net.toml", "--config", "mprbs.toml"];
    cli(dir, &[&gd[..], &["--samples", "30", "--demand", "a.csv", "--out", "gd.csv"]].concat());
    let data = read("gd.csv");
    let mut rows = data.lines();
    let cols: Vec<&str> = rows.next().unwrap().split(',').collect();
    let (c1, c2) = (
        cols.iter().position(|c| *c == "P_1").unwrap(),
        cols.iter().position(|c| *c == "P_2").unwrap(),
    );
    let a12 = DayProfile::from_csv_for_network(&read("a.csv"), &net, 12).unwrap();
    for (r, line) in rows.enumerate() {
        let f: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        assert!((f[c1] - a12.demand(r)[0]).abs() < 1e-4, "row {r}");
        assert!((f[c2] - a12.demand(r)[1]).abs() < 1e-4, "row {r}");
    }
    assert!(read("gd.meta.json").contains("\"demand_file\": \"a.csv\""));

    // control runs one day of it (the rule: no model needed)
    demand(dir, "w.csv", "01-07", "1", &[], "day.csv");
    let scenario = include_str!("../fixtures/tiny/control/scenario.toml").replacen(
        "steps_per_day = 48",
        "steps_per_day = 288",
        1,
    );
    assert!(scenario.contains("steps_per_day = 288"));
    std::fs::write(dir.join("scenario.toml"), scenario).unwrap();
    let ctl = ["control", "--network", "net.toml", "--scenario", "scenario.toml"];
    cli(dir, &[&ctl[..], &["--controller", "rule", "--out", "ctl"]].concat());
    assert!(read("ctl/summary.json").contains("cost"));

    // a committed one-year file read across its year end: 31 December, then 1 January
    let mannheim = workspace().join("datasets/weather/try2010_12_mannheim.csv");
    let m = mannheim.to_str().unwrap();
    demand(dir, m, "12-31", "2", &[], "ny.csv");
    let ny = DayProfile::from_csv_for_network(&read("ny.csv"), &net, 1).unwrap();
    let w = std::fs::read_to_string(&mannheim).unwrap();
    let t_of = |stamp: &str| -> f64 {
        let line = w.lines().find(|l| l.starts_with(stamp)).unwrap();
        line.split(',').nth(1).unwrap().parse().unwrap()
    };
    assert_eq!(ny.t_out_c(0), Some(t_of("2010-12-31T00:00")));
    assert_eq!(ny.t_out_c(24), Some(t_of("2010-01-01T00:00")));
    assert_eq!(ny.len(), 48);
    // the ground at 1 m lags the air: colder at the year's end than in autumn, within the
    // year's air range, and continuous across the year end
    let (g0, g24) = (ny.t_ground_c(23).unwrap(), ny.t_ground_c(24).unwrap());
    assert!((g0 - g24).abs() < 0.05, "{g0} {g24}");
    assert!((0.0..15.0).contains(&g0), "{g0}");
}
