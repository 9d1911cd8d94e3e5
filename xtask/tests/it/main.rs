//! The `xtask` command line, run as a user runs it: exit codes, the one-line `error:` on bad
//! input, and the outputs of `docs/formats.md` §3.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn xtask(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_xtask")).args(args).output().expect("xtask runs")
}

fn aroma() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/aroma.toml")
}

/// Writes `text` to `network.toml` in a fresh temporary directory (removed when the returned
/// guard drops).
fn temp_file(text: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("network.toml");
    std::fs::write(&path, text).expect("temp file");
    (dir, path)
}

/// The command failed with exit code 1, printed nothing on stdout and exactly one stderr line
/// starting with `error:` that contains every fragment of `names`.
#[track_caller]
fn check_error(out: &Output, names: &[&str]) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "exit code; stderr: {stderr}");
    assert!(out.stdout.is_empty(), "stdout: {}", String::from_utf8_lossy(&out.stdout));
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "one stderr line expected: {stderr}");
    assert!(lines[0].starts_with("error: "), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    for name in names {
        assert!(lines[0].contains(name), "`{}` does not name `{name}`", lines[0]);
    }
}

const TWO_NODES: &str = r#"name = "broken"
[[node]]
id = 0
kind = "station"
[[node]]
id = 1
kind = "load"
design_power_kw = 10.0
return_setpoint_c = 45.0
"#;

#[test]
fn graph_reports_an_unknown_node_in_one_error_line() {
    let text =
        format!("{TWO_NODES}[[pipe]]\nfrom = 0\nto = 9\nlength_m = 10.0\ndiameter_m = 0.1\n");
    let (_dir, path) = temp_file(&text);
    let file = path.display().to_string();
    let out = xtask(&["graph", &file]);
    check_error(&out, &[&format!("error: {file}: "), "pipe 0", "`to`", "unknown node 9"]);
}

#[test]
fn graph_reports_an_unknown_field_with_its_line() {
    let text = format!("{TWO_NODES}colour = \"red\"\n");
    let (_dir, path) = temp_file(&text);
    let file = path.display().to_string();
    check_error(&xtask(&["graph", &file, "--json"]), &[&file, "line 10", "colour"]);
}

#[test]
fn graph_reports_a_missing_file() {
    let dir = tempfile::tempdir().expect("temp dir");
    let file = dir.path().join("no-such-dir/network.toml");
    let file = file.display().to_string();
    check_error(&xtask(&["graph", &file]), &[&file]);
}

// `docs/formats.md` §3 and the paper: AROMA's seven reduced edges, no delayed edge.
#[test]
fn graph_json_of_aroma_has_the_papers_reduced_edges() {
    let out = xtask(&["graph", aroma().to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("stdout is JSON");
    let pairs = |key: &str| -> Vec<[u64; 2]> { serde_json::from_value(json[key].clone()).unwrap() };
    assert_eq!(json["name"], "aroma");
    assert_eq!(pairs("reduced_edges"), [[0, 1], [0, 2], [1, 3], [2, 4], [2, 5], [3, 4], [3, 5]]);
    assert!(pairs("delayed_edges").is_empty());
    assert_eq!(json["significant"], serde_json::json!([0, 1, 2, 3, 4, 5]));
    assert_eq!(pairs("edges").len(), 10, "9 pipes, one of them bidirectional");
    assert!(pairs("edges").contains(&[7, 8]) && pairs("edges").contains(&[8, 7]));
    assert_eq!(
        json["nodes"][6],
        serde_json::json!({"id": 6, "kind": "junction", "name": null,
        "distance_m": 500.0, "supply_inlets": [0], "return_inlets": [1, 2]})
    );
}

#[test]
fn graph_text_and_dot_of_aroma() {
    let out = xtask(&["graph", aroma().to_str().unwrap()]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("reduced edges: (0,1) (0,2) (1,3) (2,4) (2,5) (3,4) (3,5)\n"), "{text}");
    assert!(text.contains("delayed edges: none\n"));
    assert!(text.contains("evaluation order: 0 1 2 3 4 5\n"));

    let out = xtask(&["graph", aroma().to_str().unwrap(), "--dot"]);
    assert!(out.status.success());
    let dot = String::from_utf8(out.stdout).unwrap();
    assert!(dot.starts_with("digraph \"aroma\" {"));
    assert!(dot.contains("n7 -> n8 [label=\"282.8 m\", dir=both];"), "{dot}");
    assert!(dot.contains("r3 -> r5;"));
    assert_eq!(dot.matches(" -> r").count(), 7, "seven reduced edges");
}

// Loads 1 and 2 joined by a bidirectional pipe, 1 nearer the station: the cycle 1 <-> 2 is
// broken by delaying the edge back towards the station, (2,1).
#[test]
fn graph_json_lists_delayed_edges_of_a_cycle() {
    let text = format!(
        "{TWO_NODES}[[node]]\nid = 2\nkind = \"load\"\ndesign_power_kw = 10.0\n\
         return_setpoint_c = 45.0\n\
         [[pipe]]\nfrom = 0\nto = 1\nlength_m = 100.0\ndiameter_m = 0.1\n\
         [[pipe]]\nfrom = 0\nto = 2\nlength_m = 300.0\ndiameter_m = 0.1\n\
         [[pipe]]\nfrom = 1\nto = 2\nlength_m = 50.0\ndiameter_m = 0.1\nbidirectional = true\n"
    );
    let (_dir, path) = temp_file(&text);
    let out = xtask(&["graph", path.to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["reduced_edges"], serde_json::json!([[0, 1], [0, 2], [1, 2], [2, 1]]));
    assert_eq!(json["delayed_edges"], serde_json::json!([[2, 1]]));
    assert_eq!(json["order"], serde_json::json!([0, 1, 2]));
}

/// A study file with an unknown field stops `reproduce-paper` before any stage, with one line
/// naming the file, the line and the field.
#[test]
fn reproduce_paper_reports_an_unknown_study_field() {
    let study = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/tiny/study.toml");
    let original = std::fs::read_to_string(&study).expect("tiny study");
    // The inserted field takes the line of `compare = [`.
    let at = original.find("compare = [").expect("a compare list");
    let line = format!("line {}", original[..at].matches('\n').count() + 1);
    let text = original.replace("compare = [", "epochz = 3\ncompare = [");
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let file = dir.join("study.toml");
    std::fs::write(&file, text).expect("temp study");
    let out_dir = dir.join("results");
    let out = xtask(&[
        "reproduce-paper",
        "--study",
        file.to_str().expect("utf-8 path"),
        "--out",
        out_dir.to_str().expect("utf-8 path"),
    ]);
    check_error(&out, &["study.toml", &line, "unknown field `epochz`"]);
    assert!(!out_dir.exists(), "no stage ran");
}

/// A control day that misses a load's demand column stops `reproduce-paper` before the first
/// stage (not after the grid has trained), naming the day file and the column.
#[test]
fn reproduce_paper_checks_the_control_day_before_any_stage() {
    let tiny = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/tiny");
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let abs = |p: &str| tiny.join(p).display().to_string();
    let study = std::fs::read_to_string(tiny.join("study.toml"))
        .expect("tiny study")
        .replace("\"network.toml\"", &format!("{:?}", abs("network.toml")))
        .replace("\"network_walls.toml\"", &format!("{:?}", abs("network_walls.toml")))
        .replace("\"mprbs.toml\"", &format!("{:?}", abs("mprbs.toml")))
        .replace("\"control/scenario.toml\"", "\"scenario.toml\"")
        .replace("\"train/", &format!("\"{}/", abs("train")));
    std::fs::write(dir.join("study.toml"), study).expect("temp study");
    std::fs::copy(tiny.join("control/scenario.toml"), dir.join("scenario.toml")).expect("copy");
    std::fs::write(dir.join("day.csv"), "hour,price_eur_mwh,demand_frac_1\n0,95,0.5\n")
        .expect("day");
    let out_dir = dir.join("results");
    let out = xtask(&[
        "reproduce-paper",
        "--study",
        dir.join("study.toml").to_str().expect("utf-8 path"),
        "--out",
        out_dir.to_str().expect("utf-8 path"),
    ]);
    check_error(&out, &["day.csv", "demand_frac_2"]);
    let units = std::fs::read_dir(&out_dir).map_or(0, |d| d.count());
    assert_eq!(units, 0, "no stage ran");
}
