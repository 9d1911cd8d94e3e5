//! Helpers for the tests of this crate and of the runner (feature `test-support`): not part of
//! the commands' API.

use std::path::Path;

use crate::fsutil::write_atomic;

/// Writes a seeded, untrained 4-state GRU for the tiny network as a model directory
/// (`docs/formats.md` §5) in `dir`.
pub fn write_tiny_model(dir: &Path) {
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
