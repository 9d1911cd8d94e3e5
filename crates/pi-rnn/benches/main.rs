//! Criterion benchmark of one TBPTT training epoch of the AROMA PI-GRU, exactly the work of
//! `shared/anchors/torch_gru_epoch.py` (`pigru30`, `pigru54`): 36 windows of 300 steps,
//! washout 36, batches of 16, Adam, synthetic data of 15690 × 6 → 17.
//!
//! Run with `cargo bench -p pi-rnn --bench main -- --warm-up-time 1 --measurement-time 5` and
//! the anchor side by side; the standard GRU's epoch is in `rnn-core`'s bench.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use pi_rnn::aroma_epoch_bench;

/// (name, state sizes: loads 1-5, then return), the paper's AROMA lists.
const SIZES: [(&str, [usize; 6]); 2] =
    [("pi_gru_30", [3, 3, 3, 4, 8, 9]), ("pi_gru_54", [6, 6, 6, 8, 12, 16])];

fn epoch(c: &mut Criterion) {
    let aroma = include_str!("../../../configs/aroma.toml");
    let mut group = c.benchmark_group("pi_gru_epoch");
    group.sample_size(10);
    for (name, sizes) in SIZES {
        let mut bench = aroma_epoch_bench(aroma, &sizes, 15690).expect("AROMA PI-GRU");
        group.throughput(Throughput::Elements(bench.steps_per_epoch() as u64));
        group.bench_function(BenchmarkId::from_parameter(name), |b| {
            b.iter(|| black_box(bench.run_epoch()));
        });
    }
    group.finish();
}

criterion_group!(benches, epoch);
criterion_main!(benches);
