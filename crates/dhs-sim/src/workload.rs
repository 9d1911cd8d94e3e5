//! Deterministic workloads shared by the benchmarks and the tests: a generated network family
//! for scaling measurements and the benchmark bodies (plain functions with a size parameter).
//!
//! The generator here is a stand-in until the `dhs-graph` network generator is available.

use dhs_graph::{Fluid, Ground, LoadSpec, Network, Node, NodeId, NodeKind, Pipe, Substation};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::{MprbsConfig, MprbsGenerator, Simulator};

/// A random meshed network with `n_loads` loads (every non-station node is a load): a random
/// tree (node i hangs on a uniformly drawn earlier node), pipes 50-200 m sized for 1 m/s at
/// the design flow of their subtree, plus `n_loads / 25` bidirectional loop pipes of DN50.
/// Design powers 50-300 kW, T_c* = 45 C, valves at the design flow for 30 K.
pub fn generated_network(n_loads: usize, seed: u64) -> Network {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let fluid = Fluid::default();
    let c_w = fluid.specific_heat_j_kgk;
    let n = n_loads + 1;
    let mut parent = vec![0usize; n];
    let mut power = vec![0.0; n];
    let mut nodes = vec![Node::station(0)];
    for i in 1..n {
        parent[i] = rng.random_range(0..i);
        power[i] = rng.random_range(50.0..300.0);
        let design_flow = power[i] * 1e3 / (c_w * 30.0);
        nodes.push(Node {
            id: NodeId(i as u32),
            kind: NodeKind::Load(LoadSpec {
                design_power_kw: power[i],
                max_flow_kg_s: Some(design_flow),
                min_flow_kg_s: None,
                substation: Substation::ReturnControl { setpoint_c: 45.0 },
                building: None,
            }),
            name: None,
            position: None,
        });
    }
    let mut subtree_flow: Vec<f64> = power.iter().map(|p| p * 1e3 / (c_w * 30.0)).collect();
    for i in (1..n).rev() {
        let f = subtree_flow[i];
        subtree_flow[parent[i]] += f;
    }
    let mut pipes = Vec::with_capacity(n + n / 25);
    for i in 1..n {
        let d = (4.0 * subtree_flow[i] / (fluid.density_kg_m3 * std::f64::consts::PI)).sqrt();
        pipes.push(Pipe::new(
            parent[i] as u32,
            i as u32,
            rng.random_range(50.0..200.0),
            d.max(0.03),
        ));
    }
    for _ in 0..n_loads / 25 {
        let a = rng.random_range(1..n);
        let mut b = rng.random_range(1..n);
        if b == a {
            b = if a + 1 < n { a + 1 } else { 1 };
        }
        if a != b {
            pipes.push(
                Pipe::new(a as u32, b as u32, rng.random_range(50.0..200.0), 0.05).bidirectional(),
            );
        }
    }
    Network::new(format!("generated-{n_loads}"), fluid, Ground::default(), nodes, pipes)
        .expect("the generated network is valid")
}

/// The MPRBS experiment used by the benchmarks: the paper's ([`MprbsConfig::aroma`]) without
/// the warm-up.
pub fn bench_mprbs_config() -> MprbsConfig {
    MprbsConfig { warmup_samples: 0, ..MprbsConfig::aroma() }
}

/// Benchmark body: simulates `n_samples` MPRBS samples on `network` from the steady state
/// and returns a checksum (the sum of all station return temperatures).
pub fn simulate_samples(network: &Network, n_samples: usize) -> f64 {
    let config = bench_mprbs_config();
    let mut sim = Simulator::new(network, config.sim).expect("valid config");
    let design: Vec<f64> = network.loads().map(|(_, s)| s.design_power_kw).collect();
    let mut generator = MprbsGenerator::new(&config, &design, 1).expect("valid config");
    let mut demand = vec![0.0; design.len()];
    let t0s = generator.next_sample(&mut demand);
    let mut checksum = sim.init_steady(t0s, &demand).expect("valid input").t0r_c;
    for _ in 0..n_samples {
        let t0s = generator.next_sample(&mut demand);
        checksum += sim.step(t0s, &demand).expect("valid input").t0r_c;
    }
    checksum
}
