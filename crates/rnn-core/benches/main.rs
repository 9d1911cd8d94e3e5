//! Criterion benches of `rnn-core`: one training epoch of the anchor's work
//! (`shared/anchors/torch_gru_epoch.py`), one GRU step and its Jacobians at n_x = 30 and 54,
//! and the tiny-matmul kernel choice (hand loop vs faer).
//!
//! Run with `cargo bench -p rnn-core --bench main -- --warm-up-time 1 --measurement-time 3`.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use rnn_core::bench_support::{EpochBench, Kernel, StepBench, matmul_nt};

fn epoch(c: &mut Criterion) {
    let mut g = c.benchmark_group("epoch");
    g.sample_size(10);
    for (name, hidden) in [("gru54", 9), ("gru30", 5)] {
        let mut b = EpochBench::new(15690, hidden);
        g.throughput(Throughput::Elements(b.steps_per_epoch() as u64));
        g.bench_function(name, |bench| bench.iter(|| black_box(b.run_epoch())));
    }
    g.finish();
}

/// Parallelism choice on 2 cores: two independent trainings (seeds) on two threads, one
/// epoch each, against the single-thread epoch above (perfect scaling = same time).
fn epoch_two_seeds(c: &mut Criterion) {
    let mut g = c.benchmark_group("epoch_2seeds_2threads");
    g.sample_size(10);
    let mut a = EpochBench::new(15690, 9);
    let mut b = EpochBench::new(15690, 9);
    g.throughput(Throughput::Elements(2 * a.steps_per_epoch() as u64));
    g.bench_function("gru54", |bench| {
        bench.iter(|| {
            std::thread::scope(|s| {
                let ha = s.spawn(|| a.run_epoch());
                let lb = b.run_epoch();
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
