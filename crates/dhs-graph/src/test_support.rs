//! Proptest strategies and helpers for tests of this crate and of downstream crates
//! (feature `test-support`).
//!
//! - [`gen_config`] / [`generated_network`]: networks of [`crate::generate::random_network`];
//! - [`arbitrary_network`]: small networks of arbitrary topology (pipes in any direction,
//!   cycles among junctions and loads, pipes into the station, parallel pipes, unreachable
//!   junctions, scattered ids), so that properties are not tied to the generator's shapes;
//! - [`toml_text`]: the `docs/formats.md` §2 text of nodes and pipes in a given order.

use std::collections::VecDeque;
use std::fmt::Write as _;

use proptest::prelude::*;

use crate::generate::{GenConfig, random_network};
use crate::{Fluid, Ground, Network, Node, NodeKind, Pipe, Substation};

/// Generator configurations with 1..=`max_nodes` nodes.
pub fn gen_config(max_nodes: usize) -> impl Strategy<Value = GenConfig> {
    (1..=max_nodes.max(1)).prop_flat_map(|n_nodes| {
        (0..n_nodes, 0..=n_nodes / 2 + 1, 0..=n_nodes / 3 + 1, any::<u64>()).prop_map(
            move |(n_loads, n_extra_loops, n_bidirectional, seed)| GenConfig {
                n_nodes,
                n_loads,
                n_extra_loops,
                n_bidirectional,
                seed,
            },
        )
    })
}

/// Networks of the random generator with 1..=`max_nodes` nodes.
pub fn generated_network(max_nodes: usize) -> impl Strategy<Value = Network> {
    gen_config(max_nodes).prop_map(|config| random_network(&config))
}

/// Valid networks of arbitrary topology with 2..=`max_nodes` nodes and up to `2 max_nodes`
/// pipes in random directions (20 % bidirectional). About half of the non-station nodes are
/// loads; a would-be load that no supply path reaches is made a junction.
pub fn arbitrary_network(max_nodes: usize) -> impl Strategy<Value = Network> {
    (2..=max_nodes.max(2)).prop_flat_map(|n| {
        let pipe = (0..n, 1..n, prop::bool::weighted(0.2), 50.0..600.0f64);
        (
            Just((0..n as u32).collect::<Vec<u32>>()).prop_shuffle(),
            0..n,
            prop::collection::vec(any::<bool>(), n),
            prop::collection::vec(pipe, 1..=2 * n),
        )
            .prop_map(move |(perm, station, load_flags, raw_pipes)| {
                build_arbitrary(n, &perm, station, &load_flags, &raw_pipes)
            })
    })
}

fn build_arbitrary(
    n: usize,
    perm: &[u32],
    station: usize,
    load_flags: &[bool],
    raw_pipes: &[(usize, usize, bool, f64)],
) -> Network {
    // Scattered, non-contiguous ids.
    let id = |k: usize| perm[k] * 3 + 2;
    let mut pipes = Vec::new();
    let mut out = vec![Vec::new(); n];
    for &(a, shift, bidirectional, length) in raw_pipes {
        let b = (a + shift) % n;
        let length = (length * 10.0).round() / 10.0;
        let mut pipe = Pipe::new(id(a), id(b), length, 0.1);
        pipe.bidirectional = bidirectional;
        pipes.push(pipe);
        out[a].push(b);
        if bidirectional {
            out[b].push(a);
        }
    }
    let mut seen = vec![false; n];
    seen[station] = true;
    let mut queue = VecDeque::from([station]);
    while let Some(a) = queue.pop_front() {
        for &b in &out[a] {
            if !seen[b] {
                seen[b] = true;
                queue.push_back(b);
            }
        }
    }
    let nodes = (0..n)
        .map(|k| {
            if k == station {
                Node::station(id(k))
            } else if load_flags[k] && seen[k] {
                Node::load(id(k), 100.0 + k as f64, 45.0)
            } else {
                Node::junction(id(k))
            }
        })
        .collect();
    Network::new("arbitrary", Fluid::default(), Ground::default(), nodes, pipes)
        .expect("the arbitrary network is valid by construction")
}

/// The `docs/formats.md` §2 TOML text of a network with these nodes and pipes, in the given order
/// (default fluid and ground).
pub fn toml_text(name: &str, nodes: &[Node], pipes: &[Pipe]) -> String {
    let mut s = String::new();
    // Writing to a String cannot fail.
    let _ = writeln!(s, "name = {name:?}");
    for node in nodes {
        let _ = writeln!(s, "\n[[node]]\nid = {}\nkind = \"{}\"", node.id, node.kind.as_str());
        if let Some(name) = &node.name {
            let _ = writeln!(s, "name = {name:?}");
        }
        if let NodeKind::Load(spec) = &node.kind {
            let _ = writeln!(s, "design_power_kw = {:?}", spec.design_power_kw);
            match spec.substation {
                Substation::ReturnControl { setpoint_c } => {
                    let _ = writeln!(s, "return_setpoint_c = {setpoint_c:?}");
                }
                Substation::FixedDeltaT { delta_t_k } => {
                    let _ =
                        writeln!(s, "substation = \"fixed_delta_t\"\ndelta_t_k = {delta_t_k:?}");
                }
                Substation::HeatExchanger { secondary_supply_c, secondary_return_c, ua_kw_k } => {
                    let _ = writeln!(
                        s,
                        "substation = \"heat_exchanger\"\nsecondary_supply_c = {secondary_supply_c:?}\nsecondary_return_c = {secondary_return_c:?}"
                    );
                    if let Some(ua) = ua_kw_k {
                        let _ = writeln!(s, "ua_kw_k = {ua:?}");
                    }
                }
            }
            if let Some(b) = spec.building {
                let _ = writeln!(s, "building_class = {:?}", b.profile);
                if let Some(a) = b.age_class {
                    let _ = writeln!(s, "building_age_class = {a}");
                }
            }
            if let Some(q) = spec.min_flow_kg_s {
                let _ = writeln!(s, "min_flow_kg_s = {q:?}");
            }
            if let Some(q) = spec.max_flow_kg_s {
                let _ = writeln!(s, "max_flow_kg_s = {q:?}");
            }
        }
    }
    for pipe in pipes {
        let _ = writeln!(
            s,
            "\n[[pipe]]\nfrom = {}\nto = {}\nlength_m = {:?}\ndiameter_m = {:?}\n\
             roughness_m = {:?}\nu_w_m2k = {:?}\nbidirectional = {}",
            pipe.from,
            pipe.to,
            pipe.length_m,
            pipe.diameter_m,
            pipe.roughness_m,
            pipe.u_w_m2k,
            pipe.bidirectional
        );
    }
    s
}
