//! Seeded random networks for tests and scale benchmarks.
//!
//! [`random_network`] grows a random tree from the station (node 0), adds extra pipes that
//! close loops, marks some pipes bidirectional and makes some nodes loads. The result is
//! always a valid [`Network`] and depends only on the [`GenConfig`] (ChaCha8 seeded with
//! `seed`):
//!
//! - node ids are `0..n_nodes`, the station is node 0; every node is reached from the station
//!   along the tree pipes, which point away from it;
//! - pipe lengths are uniform in 50-600 m (0.1 m resolution);
//! - a tree pipe's inner diameter grows with the number of nodes it feeds,
//!   `d = 0.025 m * size^0.4` clamped to 0.025-0.6 m (1 mm resolution), so diameters never
//!   increase away from the station; a loop pipe gets the smaller diameter of its ends;
//! - loop pipes point from the end nearer the station (fewer tree pipes) to the farther one,
//!   ties from the lower id to the higher;
//! - loads draw 50-500 kW at design (1 kW resolution) and track a 45 °C return set-point.
//!
//! [`district`] lays out a synthetic district as real ones look (trunk, streets, service
//! pipes, rings), sized by the rules of [`crate::import`].

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::{Fluid, Ground, Network, Node, Pipe};

mod district;
pub use district::{DistrictConfig, district};

/// What [`random_network`] builds. Counts that are too large are clamped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GenConfig {
    /// Number of nodes including the station (at least 1).
    pub n_nodes: usize,
    /// Number of loads, at most `n_nodes - 1`.
    pub n_loads: usize,
    /// Extra pipes added to the spanning tree, each closing a loop (needs `n_nodes >= 2`).
    pub n_extra_loops: usize,
    /// Number of pipes declared bidirectional, at most the number of pipes.
    pub n_bidirectional: usize,
    /// Seed of the ChaCha8 generator.
    pub seed: u64,
}

/// Builds a random valid network (see the module doc). Deterministic in `config`.
pub fn random_network(config: &GenConfig) -> Network {
    let n = config.n_nodes.max(1);
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);

    // Spanning tree: node k hangs off an earlier node; 30 % of the time off k - 1, which
    // makes chains, otherwise off a uniformly chosen one.
    let mut parent = vec![0usize; n];
    let mut depth = vec![0usize; n];
    for k in 1..n {
        parent[k] = if k > 1 && rng.random_bool(0.3) { k - 1 } else { rng.random_range(0..k) };
        depth[k] = depth[parent[k]] + 1;
    }
    // Nodes fed by the pipe parent[k] -> k: the subtree of k (children have larger indices).
    let mut subtree = vec![1usize; n];
    for k in (1..n).rev() {
        subtree[parent[k]] += subtree[k];
    }
    let mut node_diameter = vec![0.6; n];
    let mut pipes = Vec::with_capacity(n - 1 + config.n_extra_loops);
    for k in 1..n {
        let d = (0.025 * (subtree[k] as f64).powf(0.4)).clamp(0.025, 0.6);
        let d = (d * 1000.0).round() / 1000.0;
        node_diameter[k] = d;
        pipes.push(Pipe::new(parent[k] as u32, k as u32, random_length(&mut rng), d));
    }
    if n >= 2 {
        for _ in 0..config.n_extra_loops {
            let a = rng.random_range(0..n);
            let b = (a + rng.random_range(1..n)) % n;
            let (from, to) = if (depth[a], a) < (depth[b], b) { (a, b) } else { (b, a) };
            let d = node_diameter[from].min(node_diameter[to]);
            pipes.push(Pipe::new(from as u32, to as u32, random_length(&mut rng), d));
        }
    }
    let n_bidirectional = config.n_bidirectional.min(pipes.len());
    for pipe_idx in sample_distinct(&mut rng, 0, pipes.len(), n_bidirectional) {
        pipes[pipe_idx].bidirectional = true;
    }

    let n_loads = config.n_loads.min(n - 1);
    let mut is_load = vec![false; n];
    for k in sample_distinct(&mut rng, 1, n, n_loads) {
        is_load[k] = true;
    }
    let nodes = (0..n)
        .map(|k| {
            let id = k as u32;
            if k == 0 {
                Node::station(id)
            } else if is_load[k] {
                Node::load(id, rng.random_range(50..=500) as f64, 45.0)
            } else {
                Node::junction(id)
            }
        })
        .collect();
    let name = format!("random-{n}-seed{}", config.seed);
    Network::new(name, Fluid::default(), Ground::default(), nodes, pipes)
        .expect("the generator builds valid networks")
}

/// The network of the scale benchmarks and tests with `n_nodes` nodes: 30 % loads, one extra
/// loop per 20 nodes, one bidirectional pipe per 50 nodes, seed 1.
pub fn scale_network(n_nodes: usize) -> Network {
    random_network(&GenConfig {
        n_nodes,
        n_loads: (n_nodes * 3 / 10).max(1),
        n_extra_loops: n_nodes / 20,
        n_bidirectional: n_nodes / 50,
        seed: 1,
    })
}

fn random_length(rng: &mut ChaCha8Rng) -> f64 {
    (rng.random_range(50.0..600.0) * 10.0_f64).round() / 10.0
}

/// `count` distinct values of `lo..hi` (partial Fisher-Yates), ascending.
fn sample_distinct(rng: &mut ChaCha8Rng, lo: usize, hi: usize, count: usize) -> Vec<usize> {
    let mut pool: Vec<usize> = (lo..hi).collect();
    let count = count.min(pool.len());
    for i in 0..count {
        let j = rng.random_range(i..pool.len());
        pool.swap(i, j);
    }
    pool.truncate(count);
    pool.sort_unstable();
    pool
}

#[cfg(test)]
mod tests;
