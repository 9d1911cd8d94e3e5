//! The runtime as a real process over OPC UA, killed and restarted: `cli runtime-day
//! --kill-test 3` runs the tiny network's day with `cli serve` processes (this crate's
//! command-line binary) against the emulator's OPC UA server in lock-step, kills the serving
//! process with SIGKILL at three random cycles and restarts it from its state file.
//!
//! Asserted (from `kill_test.json`): the three kills happened; the plant's set-points and
//! supply temperatures equal those of the in-memory day within the restart tolerance of
//! `dhs-control` (1e-6 K); the plant took the heartbeats 0, 1, ..., n - 1 in order, one per
//! sample (no cycle lost, none applied twice); a restarted process wrote its pending command
//! again at most once per kill.

use std::path::Path;
use std::process::Command;

#[test]
fn a_serving_process_killed_with_sigkill_continues_the_day() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root");
    let tmp = tempfile::tempdir().expect("temporary directory");
    let model = tmp.path().join("model");
    dhs_cli::test_support::write_tiny_model(&model);
    let config = root.join("crates/dhs-runtime/tests/fixtures/tiny_runtime.toml");
    let out = tmp.path().join("kill");
    let res = Command::new(env!("CARGO_BIN_EXE_cli"))
        .args(["runtime-day", "--kill-test", "3", "--seed", "5", "--cycles", "8", "--config"])
        .arg(&config)
        .arg("--network")
        .arg(root.join("tests/fixtures/tiny/network.toml"))
        .arg("--scenario")
        .arg(root.join("tests/fixtures/tiny/control/scenario.toml"))
        .arg("--model")
        .arg(&model)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("cli runs");
    let stderr = String::from_utf8_lossy(&res.stderr);
    let serve_err = std::fs::read_to_string(out.join("serve.stderr")).unwrap_or_default();
    assert!(res.status.success(), "{stderr}\nserve:\n{serve_err}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("kill_test.json")).expect("json"))
            .expect("report");
    let samples = report["samples"].as_u64().expect("samples");
    assert_eq!(samples, 12 + 8);
    assert_eq!(report["killed_at"].as_array().expect("kills").len(), 3, "{report}");
    assert!(report["max_setpoint_diff_k"].as_f64().expect("diff") <= 1e-6, "{report}");
    assert!(report["max_ts_diff_k"].as_f64().expect("diff") <= 1e-6, "{report}");
    assert_eq!(report["heartbeats_in_order"], true, "{report}");
    assert!(report["repeated_heartbeats"].as_u64().expect("repeats") <= 3, "{report}");
    // Each restart said how it started.
    assert_eq!(serve_err.matches("start: Resumed").count(), 3, "{serve_err}");
}
