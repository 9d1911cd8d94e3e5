//! The bad-input corpus: the real command line (`xtask::cli_main` in its own process, the
//! `cli` binary of this crate) on bad or hostile inputs of every command, by class (outputs
//! that would destroy an input, sizes that would exhaust memory or time, values outside
//! their physical range, unclear messages).
//!
//! Asserted for every refused input: a non-zero exit code; exactly one line on stderr, which
//! starts with `error:` and names the file (or argument) and the field or row; no panic
//! text; the working directory byte for byte as before (no output appeared, no input
//! changed); and a refusal well within the time a run would take. For valid edge cases
//! (CRLF line ends, a byte-order mark, reordered columns) the outputs are identical to those
//! of the plain file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// The two-load network of the tiny study (station -> 1 -> 2, 400 m and 300 m).
const NET: &str = include_str!("../fixtures/tiny/network.toml");
const MPRBS: &str = include_str!("../fixtures/tiny/mprbs.toml");
const SCENARIO: &str = include_str!("../fixtures/tiny/control/scenario.toml");
const DAY: &str = include_str!("../fixtures/tiny/control/day.csv");
const GRU: &str = include_str!("../fixtures/tiny/train/gru.toml");
const SS: &str = include_str!("../fixtures/tiny/train/ss.toml");
/// A valid input table of the tiny network.
const INPUTS: &str = "time_s,T0s,P_1,P_2\n0,75,50,60\n300,75,50,60\n600,76,55,65\n900,74,40,70\n";
/// A GeoJSON of a station and one building, joined by a line, in longitude/latitude.
const GEOJSON: &str = r#"{"type": "FeatureCollection", "features": [
 {"type": "Feature", "geometry": {"type": "Point", "coordinates": [12.370, 51.343]},
  "properties": {"id": "s", "kind": "station"}},
 {"type": "Feature", "geometry": {"type": "Point", "coordinates": [12.373, 51.344]},
  "properties": {"id": "b1", "kind": "building", "design_power_kw": 120}},
 {"type": "Feature", "geometry": {"type": "LineString",
  "coordinates": [[12.370, 51.343], [12.373, 51.344]]}, "properties": {"from": "s", "to": "b1"}}
]}"#;

/// Every file below `dir` with its bytes (symlinks as their target).
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap().flatten() {
            let path = entry.path();
            let ft = entry.file_type().unwrap();
            if ft.is_dir() {
                stack.push(path);
            } else if ft.is_symlink() {
                let target = std::fs::read_link(&path).unwrap();
                out.insert(path, target.to_string_lossy().as_bytes().to_vec());
            } else if ft.is_file() {
                out.insert(path.clone(), std::fs::read(&path).unwrap());
            } else {
                out.insert(path, b"<special>".to_vec());
            }
        }
    }
    out
}

/// A scratch directory with the files `files` (name, text).
fn setup(files: &[(&str, &str)]) -> tempfile::TempDir {
    let tmp = tempfile::tempdir().unwrap();
    for (name, text) in files {
        let path = tmp.path().join(name);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, text).unwrap();
    }
    tmp
}

/// Runs the CLI in `dir` with `args`; returns (exit code, stdout, stderr, wall time).
fn run(dir: &Path, args: &[&str]) -> (Option<i32>, String, String, Duration) {
    let start = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_cli"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("the cli binary runs");
    let wall = start.elapsed();
    let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    (out.status.code(), text(&out.stdout), text(&out.stderr), wall)
}

/// Asserts that `args` in a directory holding `files` is refused as the module doc says,
/// with every string of `expect` in the error line.
#[track_caller]
fn check_refused(files: &[(&str, &str)], args: &[&str], expect: &[&str]) {
    let tmp = setup(files);
    check_refused_in(tmp.path(), args, expect);
}

#[track_caller]
fn check_refused_in(dir: &Path, args: &[&str], expect: &[&str]) {
    let before = snapshot(dir);
    let (code, _stdout, stderr, wall) = run(dir, args);
    let case = args.join(" ");
    assert!(code.is_some_and(|c| c != 0), "{case}: exit code {code:?}, stderr {stderr}");
    assert!(!stderr.contains("panicked") && !stderr.contains("RUST_BACKTRACE"), "{case}: {stderr}");
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "{case}: one line on stderr expected, got {stderr}");
    assert!(lines[0].starts_with("error: "), "{case}: {stderr}");
    for e in expect {
        assert!(lines[0].contains(e), "{case}: `{e}` missing from {stderr}");
    }
    assert!(snapshot(dir) == before, "{case}: the directory changed");
    assert!(wall < Duration::from_secs(20), "{case}: refused after {wall:?}");
}

fn with(text: &str, old: &str, new: &str) -> String {
    assert!(text.contains(old), "`{old}` not in the fixture");
    text.replacen(old, new, 1)
}

/// Outputs that are an input (by another name, a hard link), a symlink or a FIFO.
#[test]
fn outputs_never_destroy_inputs() {
    let base = [("net.toml", NET), ("in.csv", INPUTS), ("mprbs.toml", MPRBS)];
    let same = "same file as the input";
    let sim = ["simulate", "--network", "net.toml", "--inputs", "in.csv", "--out"];
    check_refused(&base, &[&sim[..], &["in.csv"]].concat(), &["in.csv", same]);
    check_refused(&base, &[&sim[..], &["./in.csv"]].concat(), &[same]);
    check_refused(&base, &[&sim[..], &["net.toml"]].concat(), &["net.toml", same]);
    check_refused(
        &base,
        &["predict", "--model", "model", "--inputs", "in.csv", "--out", "in.csv"],
        &["in.csv", same],
    );
    check_refused(
        &base,
        &["generate-data", "--network", "net.toml", "--config", "mprbs.toml", "--out", "net.toml"],
        &["net.toml", same],
    );
    check_refused(&base, &["export", "--network", "net.toml", "--geojson", "net.toml"], &[same]);
    check_refused(
        &[("s.geojson", GEOJSON)],
        &["import", "s.geojson", "--out", "s.geojson"],
        &["s.geojson", same],
    );
    let tmp = setup(&base);
    std::fs::hard_link(tmp.path().join("in.csv"), tmp.path().join("linked.csv")).unwrap();
    check_refused_in(tmp.path(), &[&sim[..], &["linked.csv"]].concat(), &[same]);
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink("elsewhere.csv", tmp.path().join("sym.csv")).unwrap();
        check_refused_in(tmp.path(), &[&sim[..], &["sym.csv"]].concat(), &["symbolic link"]);
        let fifo = tmp.path().join("fifo.csv");
        let made = Command::new("mkfifo").arg(&fifo).status().is_ok_and(|s| s.success());
        if made {
            check_refused_in(tmp.path(), &[&sim[..], &["fifo.csv"]].concat(), &["a FIFO"]);
        }
        check_refused_in(
            tmp.path(),
            &["generate-network", "--loads", "3", "--out", "sym.csv"],
            &["sym.csv", "symbolic link"],
        );
    }
}

/// Sizes that would exhaust memory or time are refused before anything is allocated.
#[test]
fn resources_are_bounded() {
    let sim = ["simulate", "--network", "net.toml", "--inputs", "in.csv", "--out", "out.csv"];
    let long = with(NET, "length_m = 400.0", "length_m = 1e300");
    check_refused(&[("net.toml", &long), ("in.csv", INPUTS)], &sim, &["net.toml", "length_m"]);
    let long = with(NET, "length_m = 400.0", "length_m = 1e12");
    check_refused(&[("net.toml", &long), ("in.csv", INPUTS)], &sim, &["net.toml", "length_m"]);
    let base = [("net.toml", NET), ("in.csv", INPUTS)];
    let with_config = |cfg: &'static str| [&sim[..], &["--config", cfg]].concat();
    for (table, field) in [
        ("[sim]\ncell_length_m = 1e-9\n", "cell_length_m"),
        ("[sim]\ninternal_step_s = 1e-9\n", "internal_step_s"),
        ("[sim]\ntau_s = 1e12\n", "tau_s"),
        ("[sim]\ncell_length_m = 0.01\ninternal_step_s = 0.01\n", "cell updates"),
    ] {
        let files = [base[0], base[1], ("sim.toml", table)];
        check_refused(&files, &with_config("sim.toml"), &["sim.toml", field]);
    }
    let far = "time_s,T0s,P_1,P_2\n0,75,50,60\n1e12,75,50,60\n";
    check_refused(
        &[("net.toml", NET), ("in.csv", far)],
        &sim,
        &["in.csv", "row 1", "internal steps"],
    );
    check_refused(
        &[],
        &["generate-network", "--loads", "99999999999", "--out", "n.toml"],
        &["generate-network", "loads"],
    );
    let data = ["generate-data", "--network", "net.toml", "--config", "mprbs.toml"];
    let files = [("net.toml", NET), ("mprbs.toml", MPRBS)];
    for n in ["99999999999", "0"] {
        check_refused(
            &files,
            &[&data[..], &["--samples", n, "--out", "d.csv"]].concat(),
            &["--samples"],
        );
    }
    let train = ["train", "--config", "train/c.toml", "--data", "d.csv", "--out", "m"];
    for (cfg, field) in [
        (with(GRU, "hidden = 4", "hidden = [3000000]"), "hidden"),
        (with(GRU, "hidden = 4", "hidden = -3"), "hidden size -3"),
        (
            with(GRU, "window_len = 32", "window_len = 32\nwindows_per_epoch = 1000000000"),
            "windows_per_epoch",
        ),
        (with(SS, "order = 4", "order = 1000000"), "ss.order"),
    ] {
        let files = [("network.toml", NET), ("train/c.toml", cfg.as_str()), ("d.csv", INPUTS)];
        check_refused(&files, &train, &["train/c.toml", field]);
    }
    let control = [
        "control",
        "--network",
        "net.toml",
        "--scenario",
        "sc.toml",
        "--controller",
        "rule",
        "--out",
        "run",
    ];
    for (sc, field) in [
        (with(SCENARIO, "steps = 12\ntau_s", "steps = 99999999999\ntau_s"), "steps"),
        (with(SCENARIO, "[prerun]\nsteps = 12", "[prerun]\nsteps = 4000000000"), "prerun.steps"),
    ] {
        let files = [("net.toml", NET), ("sc.toml", sc.as_str()), ("day.csv", DAY)];
        check_refused(&files, &control, &["sc.toml", field]);
    }
}

/// Values outside their physical range are refused on read, naming the file, the entry or
/// row and the field.
#[test]
fn values_outside_their_physical_range_are_refused() {
    let sim = ["simulate", "--network", "net.toml", "--inputs", "in.csv", "--out", "out.csv"];
    for (old, new, field) in [
        ("diameter_m = 0.08", "diameter_m = 1e300", "diameter_m"),
        ("diameter_m = 0.08", "diameter_m = 1e-300", "diameter_m"),
        ("return_setpoint_c = 45.0", "return_setpoint_c = -300.0", "return_setpoint_c"),
        ("name = \"tiny\"", "name = \"tiny\"\n[ground]\ntemperature_c = 1e308", "temperature_c"),
        ("design_power_kw = 100.0", "design_power_kw = 1e300", "design_power_kw"),
    ] {
        let net = with(NET, old, new);
        check_refused(&[("net.toml", &net), ("in.csv", INPUTS)], &sim, &["net.toml", field]);
    }
    for (csv, expect) in [
        ("time_s,T0s,P_1,P_2\n0,75,50,60\n300,-500,50,60\n", ["row 2", "T0s"]),
        ("time_s,T0s,P_1,P_2\n0,1e300,50,60\n", ["row 1", "T0s"]),
        ("time_s,T0s,P_1,P_2\n0,75,50,60\n300,75,1e300,60\n", ["row 2", "P_1"]),
    ] {
        check_refused(
            &[("net.toml", NET), ("in.csv", csv)],
            &sim,
            &["in.csv", expect[0], expect[1]],
        );
    }
    // The model readers: the table is read (and refused) before the model directory.
    let predict = ["predict", "--model", "model", "--inputs", "in.csv", "--out", "out.csv"];
    let evaluate = ["evaluate", "--model", "model", "--data", "in.csv"];
    for (csv, expect) in [
        ("time_s,T0s,P_1,P_2\n0,75,50,60\n300,75,50,60\n200,75,50,60\n", ["row 3", "time_s"]),
        ("time_s,T0s,P_1,P_2\n0,75,50,60\n0,75,50,60\n", ["row 2", "time_s"]),
        ("time_s,T0s,P_1,P_2\n0,75,-5,60\n", ["row 1", "P_1"]),
        ("time_s,T0s,P_1,P_2,T0r\n0,75,5,60,1e300\n", ["row 1", "T0r"]),
    ] {
        for args in [&predict[..], &evaluate[..]] {
            check_refused(&[("in.csv", csv)], args, &["in.csv", expect[0], expect[1]]);
        }
    }
    let control = [
        "control",
        "--network",
        "net.toml",
        "--scenario",
        "sc.toml",
        "--controller",
        "rule",
        "--out",
        "run",
    ];
    for (sc, field) in [
        (format!("{SCENARIO}\n[backoff]\nts_min_k = 1e300\n"), "backoff.ts_min_k"),
        (format!("{SCENARIO}\n[noise]\ntemperature_std_k = 1e300\n"), "noise.temperature_std_k"),
        (with(SCENARIO, "[rule]\nt0s_c = 75.0", "[rule]\nt0s_c = -500.0"), "rule.t0s_c"),
    ] {
        let files = [("net.toml", NET), ("sc.toml", sc.as_str()), ("day.csv", DAY)];
        check_refused(&files, &control, &["sc.toml", field]);
    }
}

/// Import errors name the source file and the row or feature; a mixed coordinate file is
/// refused with the feature at fault.
#[test]
fn import_messages_point_at_the_source() {
    let bad_lat = with(GEOJSON, "[12.373, 51.344]},", "[12.373, 95.0]},");
    check_refused(
        &[("s.geojson", &bad_lat)],
        &["import", "s.geojson", "--out", "n.toml"],
        &["s.geojson", "feature 1", "95"],
    );
    let negative = with(GEOJSON, "\"design_power_kw\": 120", "\"design_power_kw\": -120");
    check_refused(
        &[("s.geojson", &negative)],
        &["import", "s.geojson", "--out", "n.toml"],
        &["s.geojson", "feature 1", "design_power_kw"],
    );
    let files = [
        ("d/producers.csv", "id,lon\n0,12.37\n"),
        ("d/consumers.csv", "id,lat,lon,P_heat_max\n0,51.347,12.389,150\n"),
        ("d/pipes.csv", "id,from_node,to_node\n0,producers-0,consumers-0\n"),
    ];
    check_refused(
        &files,
        &["import", "d", "--out", "n.toml"],
        &["producers.csv", "`lon` without `lat`"],
    );
}

/// Runs `args` in `dir`, asserting success, and returns the bytes of `out`.
#[track_caller]
fn ok_output(dir: &Path, args: &[&str], out: &str) -> Vec<u8> {
    let (code, _, stderr, _) = run(dir, args);
    assert_eq!(code, Some(0), "{}: {stderr}", args.join(" "));
    std::fs::read(dir.join(out)).unwrap()
}

/// CRLF line ends, a byte-order mark and reordered columns give the same output as the plain
/// file (an input table, a weather file); a GeoJSON with a byte-order mark imports like the
/// plain one.
#[test]
fn valid_edge_cases_give_identical_results() {
    let crlf = INPUTS.replace('\n', "\r\n");
    let bom = format!("\u{feff}{INPUTS}");
    let reordered: String = INPUTS
        .lines()
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            format!("{},{},{},{}\n", f[3], f[0], f[2], f[1])
        })
        .collect();
    let net_crlf = NET.replace('\n', "\r\n");
    let tmp = setup(&[
        ("net.toml", NET),
        ("net_crlf.toml", &net_crlf),
        ("plain.csv", INPUTS),
        ("crlf.csv", &crlf),
        ("bom.csv", &bom),
        ("reordered.csv", &reordered),
    ]);
    let sim = |net: &str, input: &str, out: &str| {
        ok_output(tmp.path(), &["simulate", "--network", net, "--inputs", input, "--out", out], out)
    };
    let plain = sim("net.toml", "plain.csv", "o_plain.csv");
    assert!(!plain.is_empty());
    assert_eq!(sim("net.toml", "crlf.csv", "o_crlf.csv"), plain);
    assert_eq!(sim("net.toml", "bom.csv", "o_bom.csv"), plain);
    assert_eq!(sim("net.toml", "reordered.csv", "o_reordered.csv"), plain);
    assert_eq!(sim("net_crlf.toml", "plain.csv", "o_net_crlf.csv"), plain);

    let geo_bom = format!("\u{feff}{GEOJSON}");
    let tmp = setup(&[("plain.geojson", GEOJSON), ("bom.geojson", &geo_bom)]);
    let import = |src: &str, out: &str| {
        let text = ok_output(tmp.path(), &["import", src, "--out", out, "--name", "n"], out);
        String::from_utf8(text).unwrap()
    };
    let plain = import("plain.geojson", "plain.toml");
    assert_eq!(import("bom.geojson", "bom.toml").replace("bom.geojson", "plain.geojson"), plain);

    // weather: CRLF, a byte-order mark, the columns swapped
    let w = weather_text();
    let w_crlf = w.replace('\n', "\r\n");
    let w_bom = format!("\u{feff}{w}");
    let w_swapped: String = w
        .lines()
        .map(|l| {
            let (a, b) = l.split_once(',').unwrap();
            format!("{b},{a}\n")
        })
        .collect();
    let tmp = setup(&[
        ("net.toml", NET),
        ("w.csv", &w),
        ("w_crlf.csv", &w_crlf),
        ("w_bom.csv", &w_bom),
        ("w_swapped.csv", &w_swapped),
    ]);
    let demand = |weather: &str, out: &str| {
        let args = ["demand", "--network", "net.toml", "--weather", weather, "--start", "01-07"];
        ok_output(tmp.path(), &[&args[..], &["--days", "2", "--out", out]].concat(), out)
    };
    let plain = demand("w.csv", "d.csv");
    assert!(!plain.is_empty());
    assert_eq!(demand("w_crlf.csv", "d_crlf.csv"), plain);
    assert_eq!(demand("w_bom.csv", "d_bom.csv"), plain);
    assert_eq!(demand("w_swapped.csv", "d_swapped.csv"), plain);
}

/// Six days of hourly weather from Monday 2010-01-04 00:00 (+01:00), −10 … 5 °C.
fn weather_text() -> String {
    let mut s = String::from("time,T_out\n");
    for k in 0..6 * 24 {
        let (day, hour) = (4 + k / 24, k % 24);
        s.push_str(&format!(
            "2010-01-{day:02}T{hour:02}:00+01:00,{:.1}\n",
            -10.0 + (k % 16) as f64
        ));
    }
    s
}

/// Weather files with a gap, a time going back, an unknown column, a value out of range, and
/// the `demand` command's other arguments: each refused, naming the file and row or argument.
#[test]
fn bad_weather_and_demand_arguments_are_refused() {
    let good = weather_text();
    let demand = |w: &'static str| {
        vec![
            "demand",
            "--network",
            "net.toml",
            "--weather",
            w,
            "--start",
            "01-07",
            "--days",
            "2",
            "--seed",
            "1",
            "--out",
            "d.csv",
        ]
    };
    let files = |w: &str| vec![("net.toml", NET.to_string()), ("w.csv", w.to_string())];
    let refuse = |w: &str, args: &[&str], expect: &[&str]| {
        let f = files(w);
        let f: Vec<(&str, &str)> = f.iter().map(|(a, b)| (*a, b.as_str())).collect();
        check_refused(&f, args, expect);
    };
    let args = demand("w.csv");
    // a gap: the hour 2010-01-04T03:00 is missing (data row 4 jumps to 04:00)
    let gap = good.replacen("2010-01-04T03:00+01:00,-7.0\n", "", 1);
    refuse(&gap, &args, &["w.csv", "row 4", "`time`", "1 missing hour"]);
    // non-monotone: data row 3 goes back to 00:00 (and a swap of rows 3 and 4 is a gap first)
    let back = good.replacen("2010-01-04T02:00", "2010-01-04T00:00", 1);
    refuse(&back, &args, &["w.csv", "row 3", "`time`", "not after"]);
    let unknown = good.replacen("time,T_out\n", "time,T_out,wind_m_s\n", 1).replace(",-", ",3,-");
    refuse(&unknown, &args, &["w.csv", "`wind_m_s`", "unknown column"]);
    refuse(&good.replacen(",-9.0\n", ",NaN\n", 1), &args, &["w.csv", "row 2", "`T_out`"]);
    refuse(&good.replacen(",-9.0\n", ",75\n", 1), &args, &["w.csv", "row 2", "`T_out`", "outside"]);
    refuse(
        &good.replacen("2010-01-04T01:00+01:00", "2010-01-04T01:00+02:00", 1),
        &args,
        &["w.csv", "row 2", "offset"],
    );
    refuse(&good.replacen("2010-01-04T01:00", "04.01.2010 01:00", 1), &args, &["w.csv", "row 2"]);
    // the period and the other arguments
    let with_arg = |flag: &str, value: &str, expect: &[&str]| {
        let mut a: Vec<String> = args.iter().map(|s| s.to_string()).collect();
        let i = a.iter().position(|x| x == flag).unwrap();
        a[i + 1] = value.to_string();
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        refuse(&good, &a, expect);
    };
    with_arg("--start", "01-04", &["w.csv", "three days before"]);
    with_arg("--start", "02-01", &["w.csv", "no day 02-01"]);
    with_arg("--start", "13-01", &["--start"]);
    with_arg("--start", "1-7", &["--start", "MM-DD"]);
    with_arg("--days", "4", &["w.csv", "ends after"]);
    with_arg("--days", "0", &["--days"]);
    with_arg("--out", "w.csv", &["w.csv", "same file as the input"]);
    with_arg("--out", "net.toml", &["net.toml", "same file as the input"]);
    refuse(&good, &[&args[..], &["--variation", "0.9"]].concat(), &["--variation", "[0, 0.5]"]);
    refuse(&good, &[&args[..], &["--design-t-out", "-90"]].concat(), &["--design-t-out"]);
    refuse(
        &good,
        &[&args[..], &["--ground-depth-m", "-1"]].concat(),
        &["--ground-depth-m", "depth_m"],
    );
    refuse(
        &good,
        &[&args[..], &["--soil-diffusivity-m2-s", "0"]].concat(),
        &["--soil-diffusivity-m2-s", "diffusivity_m2_s"],
    );
    refuse(
        &good,
        &[&args[..], &["--design-t-out", "25"]].concat(),
        &["net.toml", "node 1", "[0, 10]"],
    );
    let short_price = "hour,price_eur_mwh\n0,50\n1,60\n";
    let f = [("net.toml", NET), ("w.csv", good.as_str()), ("p.csv", short_price)];
    check_refused(&f, &[&args[..], &["--price", "p.csv"]].concat(), &["p.csv", "24 hours"]);
    let bad_price = "hour,price_eur_mwh\n0,x\n";
    let f = [("net.toml", NET), ("w.csv", good.as_str()), ("p.csv", bad_price)];
    check_refused(
        &f,
        &[&args[..], &["--price", "p.csv"]].concat(),
        &["p.csv", "row 1", "`price_eur_mwh`"],
    );
    let net = with(NET, "max_flow_kg_s = 0.8\n", "max_flow_kg_s = 0.8\nbuilding_class = \"ABC\"\n");
    let f = [("net.toml", net.as_str()), ("w.csv", good.as_str())];
    check_refused(&f, &args, &["net.toml", "node 1", "building_class", "ABC"]);
    // generate-data with a demand profile that does not fit the network
    let profile = "hour,price_eur_mwh,demand_frac_1\n0,50,0.5\n";
    let f = [("net.toml", NET), ("mprbs.toml", MPRBS), ("p.csv", profile)];
    let gd = ["generate-data", "--network", "net.toml", "--config", "mprbs.toml"];
    check_refused(
        &f,
        &[&gd[..], &["--demand", "p.csv", "--out", "d.csv"]].concat(),
        &["p.csv", "demand_frac_2"],
    );
    check_refused(
        &f,
        &[&gd[..], &["--demand", "p.csv", "--out", "p.csv"]].concat(),
        &["p.csv", "same file as the input"],
    );
    let noon = good.replacen("2010-01-04T00:00+01:00,-10.0\n", "", 1);
    refuse(&noon, &args, &["w.csv", "local midnight"]);
}

/// Thirty days of hourly history from 2010-01-04 00:00 (+01:00): a daily and a slower
/// temperature swing and two loads with a heating-degree part and a morning peak.
fn history_text() -> String {
    let mut s = String::from("time,T_out,P_1,P_2\n");
    for k in 0..30 * 24 {
        let (day, hour) = (k / 24, k % 24);
        let (y, m, d) = if day < 28 { (2010, 1, 4 + day) } else { (2010, 2, day - 27) };
        let x = k as f64;
        let t = 2.0 + 6.0 * (x / 100.0).sin() + 3.0 * (std::f64::consts::TAU * x / 24.0).sin();
        let peak = if (6..9).contains(&hour) { 20.0 } else { 0.0 };
        let p1 = 80.0 + peak + 6.0 * (15.0 - t).max(0.0);
        let p2 = 40.0 + 3.0 * (15.0 - t).max(0.0);
        s.push_str(&format!("{y}-{m:02}-{d:02}T{hour:02}:00+01:00,{t:.2},{p1:.3},{p2:.3}\n"));
    }
    s
}

/// `forecast` end to end on a small history: the report's fields, the loads' names, the
/// weather input helping on a load that follows the weather, and the same bytes from the
/// same seed.
#[test]
fn forecast_backtests_a_small_history() {
    let h = history_text();
    let tmp = setup(&[("h.csv", &h)]);
    let args = ["forecast", "--history", "h.csv", "--split", "2010-01-29T00:00", "--seed", "3"];
    let a = ok_output(tmp.path(), &[&args[..], &["--out", "a.json"]].concat(), "a.json");
    let b = ok_output(tmp.path(), &[&args[..], &["--out", "b.json"]].concat(), "b.json");
    assert_eq!(a, b, "the same seed gives the same report");
    let r: serde_json::Value = serde_json::from_slice(&a).unwrap();
    assert_eq!(r["seed"], 3);
    assert_eq!(r["horizon_h"], 24);
    assert_eq!(r["split"], "2010-01-29T00:00+01:00");
    assert_eq!(r["fit_hours"], 25 * 24);
    // origins from the split's previous hour to the last whose 24 h lie in the history
    assert_eq!(r["test_origins"], 5 * 24 - 24 + 1);
    assert_eq!(r["mape_pct_by_lead"].as_array().unwrap().len(), 24);
    let loads: Vec<&String> = r["mape_pct_by_load"].as_object().unwrap().keys().collect();
    assert_eq!(loads, ["P_1", "P_2", "P_total"]);
    let with = r["mape_pct"].as_f64().unwrap();
    let without = r["without_weather"]["mape_pct"].as_f64().unwrap();
    assert!(with < without, "with weather {with} %, without {without} %");
    assert!(with > 0.0 && with < 10.0, "{with}");
    assert_eq!(r["mape_pct"], r["mape_pct_by_load"]["P_total"]);
}

/// Histories with missing hours, a time going back, an unknown column, a value that is not
/// a finite number, a split outside the data, too little history, and the command's other
/// arguments: each refused, naming the file and row, column or argument, nothing written.
#[test]
fn bad_histories_are_refused() {
    let good = history_text();
    let args = ["forecast", "--history", "h.csv", "--split", "2010-01-29T00:00", "--out", "r.json"];
    let refuse = |h: &str, args: &[&str], expect: &[&str]| {
        check_refused(&[("h.csv", h)], args, expect);
    };
    // missing hours: 03:00 and 04:00 of the first day (data row 4 jumps to 05:00)
    let gap = good
        .lines()
        .filter(|l| !l.starts_with("2010-01-04T03:00") && !l.starts_with("2010-01-04T04:00"))
        .map(|l| format!("{l}\n"))
        .collect::<String>();
    refuse(&gap, &args, &["h.csv", "row 4", "`time`", "2 missing hour"]);
    let back = good.replacen("2010-01-04T02:00", "2010-01-04T00:00", 1);
    refuse(&back, &args, &["h.csv", "row 3", "`time`", "not after"]);
    let unknown = good.replacen("time,T_out,P_1,P_2\n", "time,T_out,P_1,wind\n", 1);
    refuse(&unknown, &args, &["h.csv", "`wind`", "unknown column"]);
    let row2 = good.lines().nth(2).unwrap().to_string();
    let nan = good.replacen(&row2, &format!("{},NaN", row2.rsplit_once(',').unwrap().0), 1);
    refuse(&nan, &args, &["h.csv", "row 2", "`P_2`", "not a finite number"]);
    let neg = good.replacen(&row2, &format!("{},-4", row2.rsplit_once(',').unwrap().0), 1);
    refuse(&neg, &args, &["h.csv", "row 2", "`P_2`", "outside"]);
    refuse(
        &good.replacen(&row2, "2010-01-04T01:00+01:00,1", 1),
        &args,
        &["h.csv", "row 2", "fields"],
    );
    let with_arg = |flag: &str, value: &str, expect: &[&str]| {
        let mut a: Vec<String> = args.iter().map(|s| s.to_string()).collect();
        let i = a.iter().position(|x| x == flag).unwrap();
        a[i + 1] = value.to_string();
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        refuse(&good, &a, expect);
    };
    with_arg("--split", "2009-12-01T00:00", &["--split", "outside the history", "h.csv"]);
    with_arg("--split", "2010-03-01T00:00", &["--split", "outside the history"]);
    with_arg("--split", "2010-01-29T00:30", &["--split", "on the hour"]);
    with_arg("--split", "2010-01-29T00:00Z", &["--split", "offset"]);
    with_arg("--split", "2010-01-10T00:00", &["h.csv", "too little history", "hours to fit"]);
    with_arg("--split", "2010-02-02T12:00", &["h.csv", "too little history", "after the split"]);
    refuse(&good, &[&args[..], &["--horizon-h", "0"]].concat(), &["--horizon-h"]);
    with_arg("--out", "h.csv", &["h.csv", "same file as the input"]);
    refuse(&good, &[&args[..], &["--sigma-24h-k", "0.1"]].concat(), &["sigma_24h_k"]);
    // a demand profile without its meta JSON
    let profile = "hour,price_eur_mwh,demand_frac_1,T_out\n0,50,0.5,1\n";
    let pargs =
        ["forecast", "--profile", "p.csv", "--split", "2010-01-29T00:00", "--out", "r.json"];
    check_refused(&[("p.csv", profile)], &pargs, &["p.meta.json"]);
}
