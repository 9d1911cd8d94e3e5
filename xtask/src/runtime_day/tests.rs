//! Tests of the runtime-day command's files (the runtime itself is tested in `dhs-runtime`):
//! a short day on the tiny fixture writes one log line per cycle, the state and the summary;
//! an injected fault shows in the log; a bad runtime TOML is an error naming the file.

use std::path::{Path, PathBuf};

use super::*;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_path_buf()
}

/// The tag map of the two-load network.
fn config_text() -> String {
    std::fs::read_to_string(root().join("crates/dhs-runtime/tests/fixtures/tiny_runtime.toml"))
        .expect("the runtime fixture")
}

#[test]
fn a_short_day_writes_its_log_state_and_summary() {
    let tmp = tempfile::tempdir().expect("temporary directory");
    let model = tmp.path().join("model");
    dhs_cli::test_support::write_tiny_model(&model);
    let config = tmp.path().join("runtime.toml");
    std::fs::write(&config, config_text()).expect("config");
    let faults = tmp.path().join("faults.toml");
    std::fs::write(
        &faults,
        "[[fault]]\nkind = \"nan\"\ntag = \"Ts_2\"\nfrom_cycle = 13\ncycles = 1\n",
    )
    .expect("faults");
    let args = |out: &Path, config: &Path| RuntimeDayArgs {
        config: config.to_path_buf(),
        network: root().join("tests/fixtures/tiny/network.toml"),
        scenario: root().join("tests/fixtures/tiny/control/scenario.toml"),
        model: model.clone(),
        faults: Some(faults.clone()),
        cycles: Some(4),
        matrix: false,
        kill_test: None,
        seed: 1,
        out: out.to_path_buf(),
    };
    let out = tmp.path().join("day");
    run(args(&out, &config)).expect("runtime day");
    let log = std::fs::read_to_string(out.join("log.jsonl")).expect("log");
    let lines: Vec<serde_json::Value> =
        log.lines().map(|l| serde_json::from_str(l).expect("json line")).collect();
    // The scenario's pre-run of 12 samples is the warm-up.
    assert_eq!(lines.len(), 12 + 4);
    assert_eq!(lines[12]["mode"], "nmpc");
    assert_eq!(lines[13]["mode"], "hold");
    assert_eq!(lines[13]["checks"]["Ts_2"], "not_finite");
    let state: dhs_runtime::RuntimeState =
        serde_json::from_str(&std::fs::read_to_string(out.join("state.json")).expect("state"))
            .expect("typed state");
    assert_eq!(state.cycle, 16);
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("runtime_summary.json")).expect("summary"),
    )
    .expect("json");
    assert_eq!(summary["cycles"], 16);
    let faulty: Vec<&serde_json::Value> = lines.iter().filter(|l| l["status"] == "fault").collect();
    assert_eq!(summary["fault_cycles"], faulty.len(), "{faulty:?}");
    assert_eq!(faulty.len(), 1, "{faulty:?}");
    // A bad runtime TOML names the file and the field.
    let bad = tmp.path().join("bad.toml");
    std::fs::write(&bad, config_text().replacen("fallback = \"fixed\"", "fallback = \"pid\"", 1))
        .expect("bad config");
    let e = format!("{:#}", run(args(&tmp.path().join("bad"), &bad)).expect_err("bad config"));
    assert!(e.contains("bad.toml") && e.contains("line"), "{e}");
}

#[test]
fn serve_takes_its_files_from_the_runtime_toml_unless_a_flag_names_them() {
    use crate::serve::{ServeArgs, serve_files};
    let files = "\n[files]\nnetwork = \"../aroma.toml\"\nscenario = \"day.toml\"\n\
                 model = \"/models/m\"\nout = \"site\"\nlog = \"logs/runtime.jsonl\"\n";
    let cfg = RuntimeConfig::from_toml_str(&(config_text() + files)).expect("config");
    let args = |network: Option<&str>, out: Option<&str>| ServeArgs {
        config: PathBuf::from("etc/runtime/site.toml"),
        network: network.map(PathBuf::from),
        scenario: None,
        model: None,
        out: out.map(PathBuf::from),
        http: None,
        until_cycle: None,
        poll_ms: 100,
        clock_rate: 1.0,
    };
    let f = serve_files(&args(None, None), &cfg).expect("files");
    assert_eq!(f.network, Path::new("etc/runtime/../aroma.toml"));
    assert_eq!(f.scenario, Path::new("etc/runtime/day.toml"));
    assert_eq!(f.model, Path::new("/models/m"));
    assert_eq!(f.out, Path::new("etc/runtime/site"));
    assert_eq!(f.state, Path::new("etc/runtime/site/state.json"));
    assert_eq!(f.log, Path::new("etc/runtime/logs/runtime.jsonl"));
    // The flags override; with --out the state and the log are in it.
    let f = serve_files(&args(Some("net.toml"), Some("run")), &cfg).expect("files");
    assert_eq!(f.network, Path::new("net.toml"));
    assert_eq!((f.state, f.log), ("run/state.json".into(), "run/log.jsonl".into()));
    // Neither names the network: the error names the field and the flag.
    let bare = RuntimeConfig::from_toml_str(&config_text()).expect("config");
    let e = serve_files(&args(None, Some("run")), &bare).err().expect("no network").to_string();
    assert!(e.contains("site.toml") && e.contains("files.network"), "{e}");
    // An unknown field of [files] is an error.
    let e = RuntimeConfig::from_toml_str(&(config_text() + files + "pki = \"x\"\n"))
        .expect_err("unknown field")
        .to_string();
    assert!(e.contains("pki"), "{e}");
    // The committed site configs parse; AROMA's names its network and scenario, which exist.
    for name in ["aroma", "city150"] {
        let path = root().join(format!("configs/runtime/{name}.toml"));
        let text = std::fs::read_to_string(&path).expect("site config");
        let cfg = RuntimeConfig::from_toml_str(&text).expect("site config parses");
        if name == "aroma" {
            let a = ServeArgs { config: path.clone(), ..args(None, None) };
            let f = serve_files(&a, &cfg).expect("AROMA's files");
            assert!(
                f.network.is_file() && f.scenario.is_file(),
                "{:?} {:?}",
                f.network,
                f.scenario
            );
            assert_eq!(f.state, root().join("configs/runtime/../../runtime/site/state.json"));
        }
    }
}
