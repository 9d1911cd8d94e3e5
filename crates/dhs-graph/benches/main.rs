//! Criterion benchmarks of `dhs-graph`: the reduction (`eq:reducededge`, evaluation order,
//! distances) on generated networks of 10 to 10,000 nodes.
//!
//! The bench body is [`reduction`], a plain function of the network size; the unit test
//! `generate::tests::bench_body_runs_at_smallest_size` runs the same body at the smallest
//! size through `dhs_graph::generate::scale_network` and `dhs_graph::reduce`.

use criterion::{BatchSize, BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use dhs_graph::generate::scale_network;
use dhs_graph::{Network, ReducedGraph, reduce};

/// Node counts of the scale networks.
const SIZES: [usize; 4] = [10, 100, 1_000, 10_000];

/// The measured work: reduce one network.
fn reduction(net: &Network) -> ReducedGraph {
    reduce(net)
}

fn bench_reduce(c: &mut Criterion) {
    let mut group = c.benchmark_group("reduce");
    for n_nodes in SIZES {
        group.throughput(Throughput::Elements(n_nodes as u64));
        group.bench_with_input(BenchmarkId::from_parameter(n_nodes), &n_nodes, |b, &n| {
            b.iter_batched(|| scale_network(n), |net| reduction(&net), BatchSize::LargeInput);
        });
    }
    group.finish();
}

criterion_group!(benches, bench_reduce);
criterion_main!(benches);
