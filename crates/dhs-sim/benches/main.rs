//! Criterion benchmarks of the simulator: the AROMA MPRBS run (per-sample cost; the full
//! 15690-sample data set is timed by `cargo xtask generate-data`) and the scaling with the
//! network size on generated meshed networks (100 and 1000 loads), both from this crate's
//! hydraulically sized generator and from the dhs-graph generator, and the realistic districts
//! of `cargo xtask generate-network` (150 and 1000 loads, `docs/scale.md`).
//!
//! Run with `cargo bench -p dhs-sim --bench main -- --warm-up-time 1 --measurement-time 3`
//! (`... -- district` for the districts only).

use std::hint::black_box;

use criterion::{BatchSize, BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use dhs_graph::generate::DistrictConfig;
use dhs_graph::import::ImportOptions;
use dhs_graph::{Network, PipeWall};
use dhs_sim::{MprbsGenerator, SimConfig, Simulator, workload};

/// Samples per AROMA measurement: one day, and the whole 15690-sample data set.
const AROMA_SAMPLES: [usize; 2] = [288, 15690];
/// Loads of the generated networks.
const NETWORK_LOADS: [usize; 2] = [100, 1000];
/// Samples per generated-network measurement.
const GENERATED_SAMPLES: usize = 12;
/// Loads of the districts (`generate-network --loads N --loops 4 --seed 1`).
const DISTRICT_LOADS: [usize; 2] = [150, 1000];
/// Samples per district measurement.
const DISTRICT_SAMPLES: usize = 8;

fn describe(name: &str, net: &Network) {
    let sim = Simulator::new(net, SimConfig::default()).expect("valid");
    let steps = SimConfig::default().tau_s / SimConfig::default().internal_step_s;
    eprintln!(
        "{name}: {} pipes, {} cells, {} loops, {steps} internal steps per sample",
        net.pipes().len(),
        sim.n_cells(),
        sim.n_loops()
    );
}

/// AROMA as the paper's plant (`aroma_mprbs`) and with the heat capacity of its pipe walls
/// (`aroma_walls_mprbs`: the default `PipeWall`, the walls of `configs/aroma_walls.toml`).
fn aroma(c: &mut Criterion) {
    let walled = dhs_graph::aroma().with_pipe_wall(Some(PipeWall::default())).expect("valid");
    let plants = [("aroma_mprbs", dhs_graph::aroma()), ("aroma_walls_mprbs", walled)];
    for (name, net) in plants {
        describe(name, &net);
        let mut group = c.benchmark_group(name);
        group.sample_size(10);
        for n in AROMA_SAMPLES {
            group.throughput(Throughput::Elements(n as u64));
            group.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, &n| {
                b.iter(|| black_box(workload::simulate_samples(&net, n)));
            });
        }
        group.finish();
    }
}

fn generated(c: &mut Criterion) {
    let mut group = c.benchmark_group("generated_network");
    group.sample_size(10);
    for n_loads in NETWORK_LOADS {
        let net = workload::generated_network(n_loads, 1);
        describe(&format!("generated-{n_loads}"), &net);
        group.throughput(Throughput::Elements(GENERATED_SAMPLES as u64));
        group.bench_with_input(BenchmarkId::from_parameter(n_loads), &n_loads, |b, _| {
            b.iter(|| black_box(workload::simulate_samples(&net, GENERATED_SAMPLES)));
        });
    }
    group.finish();
}

/// The same scaling on networks of the dhs-graph generator (`scale_network`: 30 % loads, one
/// extra loop per 20 nodes, one bidirectional pipe per 50 nodes), sized for 100 and 1000
/// loads.
fn graph_generator(c: &mut Criterion) {
    let mut group = c.benchmark_group("graph_generator_network");
    group.sample_size(10);
    for n_loads in NETWORK_LOADS {
        let net = dhs_graph::generate::scale_network(n_loads * 10 / 3);
        describe(&format!("scale_network-{n_loads}-loads"), &net);
        group.throughput(Throughput::Elements(GENERATED_SAMPLES as u64));
        group.bench_with_input(BenchmarkId::from_parameter(n_loads), &n_loads, |b, _| {
            b.iter(|| black_box(workload::simulate_samples(&net, GENERATED_SAMPLES)));
        });
    }
    group.finish();
}

/// The plant on the districts of `cargo xtask generate-network --loads N --loops 4 --seed 1`
/// (`dhs_graph::generate::district`), the networks of `docs/scale.md`: `DISTRICT_SAMPLES`
/// MPRBS samples of the benchmark experiment ([`workload::bench_mprbs_config`]) from the
/// steady state, which is prepared outside the timing. The throughput is the simulated time
/// in seconds, so criterion's `elem/s` is the factor over real time.
fn district(c: &mut Criterion) {
    let mut group = c.benchmark_group("district");
    group.sample_size(10);
    for n_loads in DISTRICT_LOADS {
        let options =
            ImportOptions { name: format!("district-{n_loads}-loads-seed1"), ..Default::default() };
        let cfg = DistrictConfig { loads: n_loads, loops: 4, seed: 1, options };
        let net = dhs_graph::generate::district(&cfg).expect("valid district").network;
        describe(&format!("district-{n_loads}"), &net);
        let config = workload::bench_mprbs_config();
        let design: Vec<f64> = net.loads().map(|(_, s)| s.design_power_kw).collect();
        let mut generator = MprbsGenerator::new(&config, &design, 1).expect("valid config");
        let mut demand = vec![0.0; design.len()];
        let mut sim = Simulator::new(&net, config.sim).expect("valid config");
        let t0s = generator.next_sample(&mut demand);
        sim.init_steady(t0s, &demand).expect("valid input");
        let inputs: Vec<(f64, Vec<f64>)> = (0..DISTRICT_SAMPLES)
            .map(|_| (generator.next_sample(&mut demand), demand.clone()))
            .collect();
        let simulated_s = DISTRICT_SAMPLES as f64 * config.sim.tau_s;
        group.throughput(Throughput::Elements(simulated_s as u64));
        group.bench_with_input(BenchmarkId::from_parameter(n_loads), &n_loads, |b, _| {
            b.iter_batched(
                || sim.clone(),
                |mut sim| {
                    for (t0s, demand) in &inputs {
                        black_box(sim.step(*t0s, demand).expect("valid input").t0r_c);
                    }
                    sim
                },
                BatchSize::LargeInput,
            );
        });
    }
    group.finish();
}

criterion_group!(benches, aroma, generated, graph_generator, district);
criterion_main!(benches);
