//! Criterion benches of `rnn-core`: one epoch of `cargo xtask train` for the standard GRU
//! of `configs/train/gru_54.toml` and `gru_30.toml` on the AROMA identification data
//! `datasets/aroma/mprbs.csv` (same split, normalisation, windows, batches, washout, seed and
//! validation run as the trainer), the same for two seeds on two threads, one GRU step and
//! its Jacobians at n_x = 30 and 54, and the tiny-matmul kernel choice (hand loop vs faer).
//! A PyTorch counterpart of the epoch is `crates/rnn-core/examples/pytorch_gru_epoch.py`.
//!
//! Run with `cargo bench -p rnn-core --bench main -- --warm-up-time 1 --measurement-time 5`.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use rnn_core::bench_support::{EpochBench, EpochData, Kernel, StepBench, matmul_nt};
use rnn_core::{Normalization, TrainConfig};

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

/// A committed training config and its standard-GRU width.
struct Config {
    train: TrainConfig,
    hidden: usize,
    layers: Option<usize>,
    split: (f64, f64),
}

fn config(text: &str) -> Config {
    let v: toml::Table = toml::from_str(text).expect("training config");
    let train = v["train"].clone().try_into().expect("[train]");
    let model = &v["model"];
    let int = |x: &toml::Value| usize::try_from(x.as_integer().expect("integer")).expect(">= 0");
    let hidden = int(&model["hidden"]);
    let layers = model.get("layers").map(int);
    let split =
        (v["split"]["train"].as_float().expect("f"), v["split"]["val"].as_float().expect("f"));
    assert!(v["split"].get("samples").is_none(), "the benches use every row");
    Config { train, hidden, layers, split }
}

/// The normalised training and validation blocks of `DATA` for the standard model's signals
/// (inputs `T0s, P_<id>`; outputs `T0r, q0, Ts_<id>, Tc_<id>, qc_<id>`), split and
/// normalised as `cargo xtask train` does (contiguous blocks, training-block statistics).
fn aroma_data(split: (f64, f64)) -> (EpochData, usize) {
    let text = workspace_file(DATA);
    let mut reader = csv::ReaderBuilder::new().trim(csv::Trim::All).from_reader(text.as_bytes());
    let header: Vec<String> =
        reader.headers().expect("header").iter().map(str::to_string).collect();
    let rows: Vec<Vec<f64>> = reader
        .records()
        .map(|r| r.expect("row").iter().map(|f| f.parse().expect("number")).collect())
        .collect();
    let mut loads: Vec<u32> =
        header.iter().filter_map(|c| c.strip_prefix("P_")?.parse().ok()).collect();
    loads.sort_unstable();
    let mut inputs = vec!["T0s".to_string()];
    inputs.extend(loads.iter().map(|i| format!("P_{i}")));
    let mut outputs = vec!["T0r".to_string(), "q0".to_string()];
    for i in &loads {
        outputs.extend(["Ts", "Tc", "qc"].map(|s| format!("{s}_{i}")));
    }
    let col = |name: &String| header.iter().position(|c| c == name).expect("column");
    let select = |names: &[String], r: std::ops::Range<usize>| -> Vec<f64> {
        let cols: Vec<usize> = names.iter().map(col).collect();
        rows[r].iter().flat_map(|row| cols.iter().map(|&c| row[c])).collect()
    };
    let n = rows.len();
    let a = (split.0 * n as f64).round() as usize;
    let b = a + (split.1 * n as f64).round() as usize;
    let norm = |names: &[String], train: Vec<f64>, val: Vec<f64>| {
        let nm = Normalization::from_data(&train, names.len()).expect("statistics");
        let (mut t, mut v) = (train, val);
        nm.normalize_in_place(&mut t);
        nm.normalize_in_place(&mut v);
        (t, v)
    };
    let (train_u, val_u) = norm(&inputs, select(&inputs, 0..a), select(&inputs, a..b));
    let (train_y, val_y) = norm(&outputs, select(&outputs, 0..a), select(&outputs, a..b));
    let data = EpochData { n_u: inputs.len(), n_y: outputs.len(), train_u, train_y, val_u, val_y };
    (data, loads.len())
}

/// The epoch bench of a committed config, seed 1 (the default of `cargo xtask train`).
fn gru_bench(config_path: &str, seed: u64) -> EpochBench {
    let cfg = config(&workspace_file(config_path));
    let (data, n_loads) = aroma_data(cfg.split);
    let layers = cfg.layers.unwrap_or(n_loads + 1);
    EpochBench::new(data, cfg.hidden, layers, cfg.train, seed).expect("AROMA GRU epoch bench")
}

const GRU_54: &str = "configs/train/gru_54.toml";
const GRU_30: &str = "configs/train/gru_30.toml";

fn epoch(c: &mut Criterion) {
    let mut g = c.benchmark_group("epoch");
    g.sample_size(10);
    for (name, path) in [("gru54", GRU_54), ("gru30", GRU_30)] {
        let mut b = gru_bench(path, 1);
        g.throughput(Throughput::Elements(b.steps_per_epoch() as u64));
        g.bench_function(name, |bench| bench.iter(|| black_box(b.run_epoch().expect("epoch"))));
    }
    g.finish();
}

/// Parallelism choice on 2 cores: two independent trainings (seeds) on two threads, one
/// epoch each, against the single-thread epoch above (perfect scaling = same time).
fn epoch_two_seeds(c: &mut Criterion) {
    let mut g = c.benchmark_group("epoch_2seeds_2threads");
    g.sample_size(10);
    let mut a = gru_bench(GRU_54, 1);
    let mut b = gru_bench(GRU_54, 2);
    g.throughput(Throughput::Elements(2 * a.steps_per_epoch() as u64));
    g.bench_function("gru54", |bench| {
        bench.iter(|| {
            std::thread::scope(|s| {
                let ha = s.spawn(|| a.run_epoch().expect("epoch").0);
                let lb = b.run_epoch().expect("epoch").0;
                black_box(ha.join().expect("thread") + lb)
            })
        })
    });
    g.finish();
}

fn step(c: &mut Criterion) {
    let mut g = c.benchmark_group("gru_step");
    for hidden in [5, 9] {
        let mut b = StepBench::new(hidden);
        let n_x = b.n_x();
        g.bench_with_input(BenchmarkId::new("step", n_x), &n_x, |bench, _| {
            bench.iter(|| black_box(b.step()))
        });
        g.bench_with_input(BenchmarkId::new("step_jacobians", n_x), &n_x, |bench, _| {
            bench.iter(|| black_box(b.step_jacobians()))
        });
    }
    g.finish();
}

fn matmul(c: &mut Criterion) {
    let mut g = c.benchmark_group("matmul_nt");
    // (batch, gate rows, inner): GRU input/hidden products of the 54- and 30-state models,
    // the head, and two larger shapes around the faer threshold.
    for (m, n, k) in
        [(16, 27, 9), (16, 15, 5), (16, 17, 9), (16, 27, 6), (64, 64, 32), (128, 128, 64)]
    {
        let a: Vec<f64> = (0..m * k).map(|i| (i as f64 * 0.37).sin()).collect();
        let b: Vec<f64> = (0..n * k).map(|i| (i as f64 * 0.11).cos()).collect();
        let mut out = vec![0.0; m * n];
        let mut tbuf = Vec::new();
        for (label, kernel) in
            [("blocked", Kernel::Blocked), ("dot", Kernel::Dot), ("faer", Kernel::Faer)]
        {
            g.bench_function(BenchmarkId::new(label, format!("{m}x{n}x{k}")), |bench| {
                bench.iter(|| {
                    matmul_nt(&mut out, &a, &b, m, n, k, kernel, &mut tbuf);
                    black_box(out[0])
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, epoch, epoch_two_seeds, step, matmul);
criterion_main!(benches);
