//! The workload of `benches/main.rs` (feature `bench`): one training epoch of a training
//! config on a data table, as a plain function so that a unit test runs it at its smallest
//! size.

use crate::{Identification, IdentifyConfig, Model, ModelConfig, PiRnnError, SplitConfig, Table};

/// The training-epoch benchmark (`benches/main.rs`) of a training config on a data table:
/// the model of `model` on the network of `network_toml`, the contiguous split of `split`,
/// normalisation on the training block and model seed `seed`, as `cargo xtask train --seed`
/// prepares them, then [`rnn_core::bench_support::EpochBench`] with `train` (whose seed
/// becomes `seed`). A plain function so that a unit test runs it at its smallest size.
pub fn aroma_epoch_bench(
    network_toml: &str,
    model: &ModelConfig,
    split: &SplitConfig,
    train: &rnn_core::TrainConfig,
    table: &Table,
    seed: u64,
) -> Result<rnn_core::bench_support::EpochBench<Model>, PiRnnError> {
    let net = dhs_graph::Network::from_toml_str(network_toml)
        .map_err(|e| crate::error::config_err("network", e.to_string()))?;
    let cfg = IdentifyConfig {
        model: model.clone(),
        split: *split,
        train: rnn_core::TrainConfig { seed, ..train.clone() },
    };
    // The preparation of `identify` (loads, sample time, split, statistics, normalised blocks).
    let id = Identification::prepare(&net, table, &cfg)?;
    let [(train_u, train_y), (val_u, val_y), _] = id.normalised_blocks().clone();
    let file = id.file();
    let (n_u, n_y) = (file.inputs.len(), file.outputs.len());
    let data = rnn_core::bench_support::EpochData { n_u, n_y, train_u, train_y, val_u, val_y };
    Ok(rnn_core::bench_support::EpochBench::with_model(
        Model::new(file, seed)?,
        data,
        id.train_config().clone(),
    )?)
}
