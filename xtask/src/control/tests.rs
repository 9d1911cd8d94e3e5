//! Tests of the control command's file handling (the closed loop itself is tested in
//! `dhs-control`): errors name the file, a rule-based day on the tiny fixture writes both
//! outputs, and the summary on disk reads back as the library's typed summary.

use std::path::{Path, PathBuf};

use super::*;

/// The repository root (xtask's parent directory).
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_path_buf()
}

/// Writes a seeded, untrained 4-state GRU for the tiny network as a model directory
/// (`docs/formats.md` §5) in `dir`.
fn write_tiny_model(dir: &Path) {
    use pi_rnn::{Architecture, ModelFile};
    use rnn_core::{CellKind, StackedDims, StackedRnn};
    let inputs: Vec<String> = ["T0s", "P_1", "P_2"].map(String::from).to_vec();
    let outputs: Vec<String> =
        ["T0r", "q0", "Ts_1", "Tc_1", "qc_1", "Ts_2", "Tc_2", "qc_2"].map(String::from).to_vec();
    let names = inputs.iter().chain(&outputs);
    let dims = StackedDims { n_u: 3, hidden: 4, layers: 1, n_y: 8 };
    let model = StackedRnn::new(CellKind::Gru, dims, 11).expect("model");
    let file = ModelFile {
        format: pi_rnn::MODEL_FORMAT.to_string(),
        tau_s: 300.0,
        inputs: inputs.clone(),
        outputs: outputs.clone(),
        signals: names.map(|n| (n.clone(), [50.0, 10.0])).collect(),
        architecture: Architecture::Gru { hidden: 4, layers: 1 },
        seed: 11,
    };
    write_atomic(&dir.join("model.json"), file.to_json_string().expect("json").as_bytes())
        .expect("write json");
    write_atomic(&dir.join("model.safetensors"), &model.to_safetensors_bytes().expect("st"))
        .expect("write weights");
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
