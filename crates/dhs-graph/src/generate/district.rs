//! Synthetic districts laid out like real ones ([`district`]): a trunk main from the station,
//! street branches off it, a short service pipe to every building, and optional loops that
//! join the ends of neighbouring branches. Positions are planar (metres), so the network
//! exports to GeoJSON; diameters, heat transfer, orientation and bidirectional loop pipes
//! come from [`crate::import`]'s rules (design flows on the EN 253 series), so a generated
//! district is sized as an imported one would be.
//!
//! Layout (ChaCha8 seeded with `seed`, deterministic in the [`DistrictConfig`]):
//!
//! - the trunk runs along +x from the station at the origin, one junction every 120-250 m;
//! - from every trunk junction one street branch goes north and one south (+y / −y), with a
//!   junction every 30-70 m;
//! - every branch junction serves one building through a 8-25 m service pipe; buildings draw
//!   a log-normal design power (median 40 kW, σ = 0.7 of the log, clipped to 8-600 kW, 0.1 kW
//!   resolution), about the spread of a residential and commercial district;
//! - buildings are dealt to branches in turn until `loads` are placed;
//! - each of the `loops` extra pipes joins the last junctions of two neighbouring branches on
//!   the same side of the trunk (the first pairs first), closing a ring.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, LogNormal};

use crate::import::{ImportError, ImportOptions, Imported, Kind, RawNode, RawPipe, build};

/// What [`district`] builds.
#[derive(Debug, Clone, PartialEq)]
pub struct DistrictConfig {
    /// Number of buildings (loads), in [1, [`crate::limits::MAX_GENERATED_LOADS`]].
    pub loads: usize,
    /// Ring closures between neighbouring branches (at most the number of neighbouring pairs).
    pub loops: usize,
    /// Seed of the ChaCha8 generator.
    pub seed: u64,
    /// Sizing and naming (the name, design ΔT, limits, return set-point).
    pub options: ImportOptions,
}

/// Buildings per branch (the streets are this long on average).
const PER_BRANCH: usize = 12;

/// A synthetic district (module doc), with its TOML text.
pub fn district(cfg: &DistrictConfig) -> Result<Imported, ImportError> {
    if cfg.loads == 0 || cfg.loads > crate::limits::MAX_GENERATED_LOADS {
        return Err(ImportError::Source {
            place: "district".into(),
            reason: format!(
                "{} loads: must be in [1, {}] (about 0.9 kB of network description and 17 kB \
                 of memory per load while it is built)",
                cfg.loads,
                crate::limits::MAX_GENERATED_LOADS
            ),
        });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let power = LogNormal::new(40f64.ln(), 0.7).expect("valid parameters");
    let n_branches = cfg.loads.div_ceil(PER_BRANCH).max(1);
    let n_trunk = n_branches.div_ceil(2);
    let mut nodes = vec![RawNode {
        key: "station".into(),
        place: String::new(),
        kind: Kind::Station,
        pos: Some([0.0, 0.0]),
        power_kw: None,
        load_fields: Vec::new(),
    }];
    let mut pipes = Vec::new();
    let pipe = |a: usize, b: usize, place: String, nodes: &[RawNode]| {
        let (p, q) = (nodes[a].pos.expect("placed"), nodes[b].pos.expect("placed"));
        let len = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
        RawPipe {
            place,
            a,
            b,
            length_m: None,
            geometry_m: Some(((len * 10.0).round() / 10.0, "street layout of the generator")),
            diameter_m: None,
            loss_w_mk: None,
            roughness_m: None,
        }
    };
    // Trunk.
    let mut trunk = Vec::with_capacity(n_trunk);
    let mut x = 0.0;
    let mut prev = 0;
    for t in 0..n_trunk {
        x += (rng.random_range(1200.0..2500.0f64)).round() / 10.0;
        nodes.push(RawNode {
            key: format!("trunk-{t}"),
            place: String::new(),
            kind: Kind::Junction,
            pos: Some([x, 0.0]),
            power_kw: None,
            load_fields: Vec::new(),
        });
        let v = nodes.len() - 1;
        pipes.push(pipe(prev, v, format!("trunk pipe {t}"), &nodes));
        trunk.push(v);
        prev = v;
    }
    // Branches: 2 per trunk junction (north, south), filled in turn.
    let branches: Vec<(usize, f64)> =
        trunk.iter().flat_map(|&t| [(t, 1.0), (t, -1.0)]).take(n_branches).collect();
    let mut counts = vec![0usize; branches.len()];
    for i in 0..cfg.loads {
        counts[i % branches.len()] += 1;
    }
    let mut branch_ends = Vec::with_capacity(branches.len());
    for (b, (&(root, side), &count)) in branches.iter().zip(&counts).enumerate() {
        let base = nodes[root].pos.expect("placed");
        let mut y = 0.0;
        let mut prev = root;
        for k in 0..count {
            y += (rng.random_range(300.0..700.0f64)).round() / 10.0;
            nodes.push(RawNode {
                key: format!("street-{b}-{k}"),
                place: String::new(),
                kind: Kind::Junction,
                pos: Some([base[0], side * y]),
                power_kw: None,
                load_fields: Vec::new(),
            });
            let j = nodes.len() - 1;
            pipes.push(pipe(prev, j, format!("street {b} pipe {k}"), &nodes));
            let service = (rng.random_range(80.0..250.0f64)).round() / 10.0;
            let kw = (power.sample(&mut rng).clamp(8.0, 600.0) * 10.0).round() / 10.0;
            let east = if k % 2 == 0 { 1.0 } else { -1.0 };
            nodes.push(RawNode {
                key: format!("building-{b}-{k}"),
                place: String::new(),
                kind: Kind::Load,
                pos: Some([base[0] + east * service, side * y]),
                power_kw: Some(kw),
                load_fields: Vec::new(),
            });
            let h = nodes.len() - 1;
            pipes.push(pipe(j, h, format!("service {b}-{k}"), &nodes));
            prev = j;
        }
        branch_ends.push((side, prev));
    }
    // Loops between neighbouring branches on the same side.
    let mut on_trunk = vec![false; nodes.len()];
    for &t in &trunk {
        on_trunk[t] = true;
    }
    let mut pairs = Vec::new();
    for side in [1.0, -1.0] {
        let ends: Vec<usize> = branch_ends
            .iter()
            .filter(|(s, e)| *s == side && nodes[*e].kind == Kind::Junction && *e != 0)
            .map(|(_, e)| *e)
            .collect();
        for w in ends.windows(2) {
            if !on_trunk[w[0]] && !on_trunk[w[1]] {
                pairs.push((w[0], w[1]));
            }
        }
    }
    for (i, &(a, b)) in pairs.iter().take(cfg.loops).enumerate() {
        pipes.push(pipe(a, b, format!("loop {i}"), &nodes));
    }
    if cfg.loops > pairs.len() {
        return Err(ImportError::Source {
            place: "district".into(),
            reason: format!(
                "{} loops asked, the layout has {} pairs of neighbouring streets to join",
                cfg.loops,
                pairs.len()
            ),
        });
    }
    build(nodes, pipes, &cfg.options, "the district generator", false)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{NodeKind, OrientedGraph, reduce};

    fn cfg(loads: usize, loops: usize, seed: u64) -> DistrictConfig {
        DistrictConfig { loads, loops, seed, options: ImportOptions::default() }
    }

    /// The asked number of loads and loops (bidirectional pipes exactly on the rings), tree
    /// pipes that never grow away from the station, and a deterministic result per seed.
    #[test]
    fn districts_have_the_asked_structure() {
        let d = district(&cfg(150, 3, 7)).unwrap();
        let net = &d.network;
        assert_eq!(net.load_ids().len(), 150);
        // nodes: station + trunk + 150 street junctions + 150 buildings
        let n_branches = 150usize.div_ceil(PER_BRANCH);
        assert_eq!(net.nodes().len(), 1 + n_branches.div_ceil(2) + 300);
        assert_eq!(net.pipes().len(), net.nodes().len() - 1 + 3);
        let bidir = net.pipes().iter().filter(|p| p.bidirectional).count();
        assert!(bidir >= 3 * 3, "each ring has at least three pipes: {bidir}");
        assert!(net.nodes().iter().all(|n| n.position.is_some()));
        let powers: Vec<f64> = net.loads().map(|(_, s)| s.design_power_kw).collect();
        assert!(powers.iter().all(|p| (8.0..=600.0).contains(p)));
        let median = {
            let mut p = powers.clone();
            p.sort_by(f64::total_cmp);
            p[75]
        };
        assert!((25.0..65.0).contains(&median), "{median}");
        // A service pipe is never larger than the street pipe feeding its junction.
        for p in
            net.pipes().iter().filter(|p| matches!(net.node(p.to).unwrap().kind, NodeKind::Load(_)))
        {
            let feed = net.pipes().iter().find(|q| q.to == p.from && !q.bidirectional);
            if let Some(q) = feed {
                assert!(p.diameter_m <= q.diameter_m + 1e-12);
            }
        }
        assert_eq!(district(&cfg(150, 3, 7)).unwrap().toml(), d.toml());
        assert_ne!(district(&cfg(150, 3, 8)).unwrap().toml(), d.toml());
        // every load reachable, the reduced graph is built
        let _ = OrientedGraph::new(net);
        assert_eq!(reduce(net).order().len(), 151);
        assert!(district(&cfg(5, 9, 1)).is_err());
    }
}
