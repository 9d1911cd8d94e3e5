//! Criterion benchmark of one `cargo xtask train` epoch of the AROMA PI-GRU: the committed
//! configs `configs/train/pi_gru_30.toml` and `pi_gru_54.toml` (state sizes, split, windows of
//! 300, washout 36, batches of 4, Adam) on the identification data `datasets/aroma/mprbs.csv`,
//! normalised on the training block, seed 1, with the free-run validation of every epoch;
//! the time is the one `cargo xtask train` prints as s/epoch. The standard GRU's epoch is in
//! `rnn-core`'s bench; a PyTorch counterpart is `crates/rnn-core/examples/pytorch_gru_epoch.py`.
//!
//! Run with `cargo bench -p pi-rnn --bench main -- --warm-up-time 1 --measurement-time 5`.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use pi_rnn::bench_support::aroma_epoch_bench;
use pi_rnn::{ModelConfig, SplitConfig, Table};
use rnn_core::TrainConfig;

/// A file of the workspace the bench runs in (path relative to its root), read when the bench
/// starts: the benches measure the workspace's committed data set and training configs, which
/// are not part of this crate.
#[allow(clippy::disallowed_methods)] // the bench reads the workspace's files; the library does not
fn workspace_file(path: &str) -> String {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    std::fs::read_to_string(root.join(path)).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The data set `cargo xtask train` reads (3.2 MB).
const DATA: &str = "datasets/aroma/mprbs.csv";
const CONFIGS: [(&str, &str); 2] =
    [("pi_gru_30", "configs/train/pi_gru_30.toml"), ("pi_gru_54", "configs/train/pi_gru_54.toml")];

fn epoch(c: &mut Criterion) {
    let table = Table::from_csv_str(&workspace_file(DATA)).expect("the committed data set");
    let mut group = c.benchmark_group("pi_gru_epoch");
    group.sample_size(10);
    for (name, path) in CONFIGS {
        let v: toml::Table = toml::from_str(&workspace_file(path)).expect("training config");
        let model: ModelConfig = v["model"].clone().try_into().expect("[model]");
        let split: SplitConfig = v["split"].clone().try_into().expect("[split]");
        let train: TrainConfig = v["train"].clone().try_into().expect("[train]");
        let mut bench = aroma_epoch_bench(dhs_graph::AROMA_TOML, &model, &split, &train, &table, 1)
            .expect("AROMA PI-GRU");
        group.throughput(Throughput::Elements(bench.steps_per_epoch() as u64));
        group.bench_function(BenchmarkId::from_parameter(name), |b| {
            b.iter(|| black_box(bench.run_epoch().expect("epoch")));
        });
    }
    group.finish();
}

criterion_group!(benches, epoch);
criterion_main!(benches);
