//! Tests of the random network generator and of the bench body at its smallest size.

use crate::generate::{GenConfig, random_network, scale_network};
use crate::{NodeId, reduce};

fn config(n_nodes: usize, seed: u64) -> GenConfig {
    GenConfig { n_nodes, n_loads: n_nodes / 3, n_extra_loops: 5, n_bidirectional: 3, seed }
}

// Same configuration, same network; another seed, another network (with 60 nodes two seeds
// giving the same random tree is practically impossible).
#[test]
fn generator_is_seeded_and_deterministic() {
    assert_eq!(random_network(&config(60, 7)), random_network(&config(60, 7)));
    assert_ne!(random_network(&config(60, 7)).pipes(), random_network(&config(60, 8)).pipes());
}

// The counts are as asked: 59 tree pipes + 5 loop pipes, 3 bidirectional, 20 loads; lengths
// in 50-600 m; along every tree pipe parent -> child the diameter does not grow (the tree pipe
// into node k is pipe k - 1, its parent's tree pipe is the one into `from`).
#[test]
fn generated_networks_have_the_requested_shape() {
    for seed in 0..20 {
        let net = random_network(&config(60, seed));
        assert_eq!(net.nodes().len(), 60);
        assert_eq!(net.pipes().len(), 64);
        assert_eq!(net.load_ids().len(), 20);
        assert_eq!(net.pipes().iter().filter(|p| p.bidirectional).count(), 3);
        assert_eq!(net.station(), NodeId(0));
        for pipe in net.pipes() {
            assert!((50.0..=600.0).contains(&pipe.length_m), "length {}", pipe.length_m);
            assert!((0.025..=0.6).contains(&pipe.diameter_m));
        }
        for pipe in &net.pipes()[..59] {
            assert_eq!(pipe.to.0 as usize, net.pipes().iter().position(|p| p == pipe).unwrap() + 1);
            if pipe.from.0 > 0 {
                let upstream = &net.pipes()[pipe.from.0 as usize - 1];
                assert!(upstream.diameter_m >= pipe.diameter_m);
            }
        }
    }
}

// Degenerate sizes are clamped, not rejected: 1 node is a lone station; too many loads or
// bidirectional pipes are capped.
#[test]
fn generator_clamps_counts() {
    let lone = random_network(&GenConfig {
        n_nodes: 0,
        n_loads: 5,
        n_extra_loops: 3,
        n_bidirectional: 2,
        seed: 1,
    });
    assert_eq!(lone.nodes().len(), 1);
    assert!(lone.pipes().is_empty());
    let two = random_network(&GenConfig {
        n_nodes: 2,
        n_loads: 9,
        n_extra_loops: 2,
        n_bidirectional: 9,
        seed: 1,
    });
    assert_eq!(two.load_ids(), vec![NodeId(1)]);
    assert_eq!(two.pipes().len(), 3);
    assert!(two.pipes().iter().all(|p| p.bidirectional));
}

// The body of `benches/main.rs` (reduce a `scale_network`) at its smallest size, 10 nodes:
// 3 loads, so 4 significant nodes, all in the order, the station first.
#[test]
fn bench_body_runs_at_smallest_size() {
    let net = scale_network(10);
    let reduced = reduce(&net);
    assert_eq!(reduced.significant().len(), 4);
    assert_eq!(reduced.order().len(), 4);
    assert_eq!(reduced.order()[0], NodeId(0));
    for load in net.load_ids() {
        assert!(reduced.distance_m(load).is_some_and(|d| d >= 50.0));
    }
}
