//! `train --init-from` end to end on a short AROMA data set: zero epochs on the unchanged
//! network write the old model's parameters byte for byte; a sixth load is adapted with the
//! matching recorded in `model.json`; a standard GRU is refused with one clear error.

use std::path::{Path, PathBuf};

use crate::train::{TrainArgs, run};
use crate::{csvio, evaluate};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A data set of `samples` rows on `network` (a `configs/` file) and a 2-epoch config of
/// `kind` with `[model]` body `body` on that network.
fn setup(dir: &Path, network: &str, kind: &str, body: &str, samples: usize) -> (PathBuf, PathBuf) {
    let net_path = root().join("configs").join(network);
    let net = csvio::read_network(&net_path).unwrap();
    let mprbs =
        crate::generate_data::read_mprbs_config(&root().join("configs/data/aroma_mprbs.toml"))
            .unwrap();
    let data = dir.join(format!("{network}.csv"));
    if !data.exists() {
        let ds = dhs_sim::generate_mprbs(&net, &mprbs, samples, 3).unwrap();
        std::fs::write(&data, csvio::format_dataset(&ds)).unwrap();
    }
    let config = dir.join(format!("{kind}_{network}"));
    std::fs::write(
        &config,
        format!(
            "network = {:?}\n[model]\nkind = \"{kind}\"\n{body}\n\
             [split]\ntrain = 0.6\nval = 0.2\n\
             [train]\nepochs = 2\nwindow_len = 60\nwashout = 10\nbatch_size = 4\n",
            net_path.display().to_string()
        ),
    )
    .unwrap();
    (config, data)
}

fn args(
    config: &Path,
    data: &Path,
    out: &Path,
    init: Option<&Path>,
    epochs: Option<usize>,
) -> TrainArgs {
    TrainArgs {
        epochs,
        init_from: init.map(Path::to_path_buf),
        freeze_matched: init.is_some(),
        ..TrainArgs::for_test(config, data, out)
    }
}

#[test]
fn init_from_reproduces_adapts_and_refuses() {
    let tmp = tempfile::Builder::new().prefix("xtask-init-from-").tempdir().unwrap();
    let dir = tmp.path();
    let (config, data) = setup(dir, "aroma.toml", "pi_gru", "hidden = [3, 3, 3, 4, 6, 8]", 400);
    let old = dir.join("old");
    run(args(&config, &data, &old, None, None)).unwrap();
    // Zero epochs from the old model on the same network: the same tensors, byte for byte,
    // and the same metrics.
    let same = dir.join("same");
    run(args(&config, &data, &same, Some(&old), Some(0))).unwrap();
    let bytes = |d: &Path| std::fs::read(d.join("model.safetensors")).unwrap();
    assert_eq!(bytes(&old), bytes(&same));
    let test_fit = |d: &Path| evaluate::read_model(d).unwrap().trained_file().test.clone();
    assert_eq!(test_fit(&old), test_fit(&same));
    // A sixth load: five load sub-networks matched (frozen), load 9 fresh, the return reused.
    let (config6, data6) =
        setup(dir, "aroma_6loads.toml", "pi_gru", "hidden = [3, 3, 3, 4, 6, 3, 8]", 400);
    let new = dir.join("new");
    run(args(&config6, &data6, &new, Some(&old), None)).unwrap();
    let adapted = evaluate::read_model(&new).unwrap();
    let plan = adapted.trained_file().adaptation.clone().unwrap();
    assert_eq!(plan.counts(), [5, 1, 1], "{:?}", plan.lines());
    assert!(
        plan.subnets.iter().filter(|a| a.start == pi_rnn::SubnetStart::Matched).all(|a| a.frozen)
    );
    let old_model = evaluate::read_model(&old).unwrap();
    let tensor = |m: &pi_rnn::LoadedModel, name: &str| {
        let p = rnn_core::TrainableModel::params(m.normalised());
        p.get(p.id(name).unwrap()).to_vec()
    };
    assert_eq!(
        tensor(&adapted, "load4.gru.weight_hh_l0"),
        tensor(&old_model, "load4.gru.weight_hh_l0")
    );
    // A standard GRU has nothing to reuse.
    let (gconfig, _) = setup(dir, "aroma.toml", "gru", "hidden = 4", 400);
    let gru = dir.join("gru");
    run(args(&gconfig, &data, &gru, None, None)).unwrap();
    let err = run(args(&config6, &data6, &dir.join("x"), Some(&gru), None)).unwrap_err();
    let line = err.chain().map(|c| c.to_string()).collect::<Vec<_>>().join(": ");
    assert!(line.contains("--init-from: the model is a gru model"), "{line}");
}
