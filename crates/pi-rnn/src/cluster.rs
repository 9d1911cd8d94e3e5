//! Load clustering for PI models with many loads (`remark:loadcluster`): which loads share a
//! sub-network, and the order in which the cluster sub-networks run.
//!
//! # The clustering ([`cluster_loads`])
//!
//! Agglomerative merging over the reduced graph, from what the operator knows: the reduced
//! graph (which load feeds which, which loads share an inlet), the supply-path distance d_i
//! of each load from the station and its design power P_i (`design_power_kw`).
//!
//! 1. Every load starts as its own cluster.
//! 2. Two loads are *neighbours* if a reduced edge joins them (one feeds the other), or if
//!    they share a reduced-graph predecessor p (the station or a load) and are consecutive
//!    among p's load successors sorted by (distance, id). Their *link length* is the
//!    supply-path length between them, from the station distances: |d_b − d_a| for an edge,
//!    |d_a − d_p| + |d_b − d_p| for siblings (d = 0 at the station; exact on a tree). Two
//!    clusters are neighbours if some of their loads are; their link length l_AB is the
//!    shortest one between them.
//! 3. While there are more than K clusters, the pair of neighbouring clusters A, B of
//!    least cost
//!
//!    ```text
//!    cost(A, B) = (P_A + P_B) / P_bar + l_AB / l_bar,
//!    P_bar = Σ_i P_i / K,   l_bar = mean link length of the neighbouring load pairs
//!    ```
//!
//!    (the second term is 0 if every link length is 0) is merged, P_C being the cluster's
//!    total design power. Ties go to the pair whose lower cluster has the lowest load id,
//!    then to the other cluster's lowest load id. The power term keeps the clusters near an
//!    equal share P_bar of the design power; the length term merges loads that are close
//!    along the supply pipes first (one branch, or neighbours on one street), which see the
//!    same temperature waves with similar transport delays.
//!
//! The result depends only on the topology, lengths, design powers and ids. Every load's
//! supply path ends at the station, whose load successors are neighbours in a chain, so the
//! neighbour graph is connected and any K from 1 to the number of loads is reached. For the
//! hidden-size rule (`remark:loadorder`) a cluster's distance is the design-power weighted
//! mean of its loads' distances.
//!
//! # The order of the cluster sub-networks ([`cluster_order`])
//!
//! The reduced graph's undelayed edges between loads of different clusters are contracted
//! to cluster edges; Kahn's algorithm on them takes, among the clusters whose predecessors
//! are all placed, the one whose first load comes first in the reduced graph's evaluation
//! order. If none is free (the contraction closed a cycle), the remaining cluster whose
//! first load comes first is placed anyway. An inlet whose feeding load lies in a cluster
//! placed later is a delayed input (its previous-step value), as the reduced graph's
//! delayed edges are for single loads. With one load per cluster this is the reduced
//! graph's own order and delayed edges.

use std::collections::{BTreeMap, BTreeSet};

use dhs_graph::{Network, NodeId, ReducedGraph};

use crate::error::{PiRnnError, config_err};

#[cfg(test)]
mod tests;

/// Groups the loads of `net` into `k` clusters by the agglomerative merging of the module
/// doc. Returns the clusters ascending by their lowest load id, each with its load ids
/// ascending. Errors (field `clusters`) when `k` is 0 or exceeds the number of loads.
pub fn cluster_loads(
    net: &Network,
    reduced: &ReducedGraph,
    k: usize,
) -> Result<Vec<Vec<NodeId>>, PiRnnError> {
    let specs: Vec<(NodeId, f64)> = net.loads().map(|(id, s)| (id, s.design_power_kw)).collect();
    let n = specs.len();
    if k == 0 {
        return Err(config_err("clusters", "must be positive"));
    }
    if k > n {
        return Err(config_err("clusters", format!("{k} clusters, the network has {n} loads")));
    }
    let ids: Vec<NodeId> = specs.iter().map(|s| s.0).collect();
    let index = |id: NodeId| ids.binary_search(&id).ok();
    let dist: Vec<f64> = ids.iter().map(|&id| reduced.distance_m(id).unwrap_or(0.0)).collect();
    let power: Vec<f64> = specs.iter().map(|s| s.1).collect();

    // Neighbouring load pairs (index a < index b) with their link lengths.
    let mut pairs: BTreeMap<(usize, usize), f64> = BTreeMap::new();
    let mut add = |a: usize, b: usize, len: f64| {
        if a != b {
            let e = pairs.entry((a.min(b), a.max(b))).or_insert(len);
            *e = e.min(len);
        }
    };
    for (b, &id) in ids.iter().enumerate() {
        for &p in reduced.predecessors(id) {
            if let Some(a) = index(p) {
                add(a, b, (dist[b] - dist[a]).abs());
            }
        }
    }
    for &p in reduced.significant() {
        let d_p = index(p).map_or(0.0, |a| dist[a]);
        let mut succ: Vec<usize> = reduced.successors(p).iter().filter_map(|&s| index(s)).collect();
        succ.sort_by(|&a, &b| dist[a].total_cmp(&dist[b]).then(ids[a].cmp(&ids[b])));
        for w in succ.windows(2) {
            add(w[0], w[1], (dist[w[0]] - d_p).abs() + (dist[w[1]] - d_p).abs());
        }
    }

    let p_bar = power.iter().sum::<f64>() / k as f64;
    let l_bar = pairs.values().sum::<f64>() / pairs.len().max(1) as f64;
    // Cluster of each load: the index of its lowest load (the cluster's representative).
    let mut owner: Vec<usize> = (0..n).collect();
    let mut members: Vec<Vec<usize>> = (0..n).map(|a| vec![a]).collect();
    let mut c_power = power.clone();
    let mut links: BTreeMap<(usize, usize), f64> = BTreeMap::new();
    for _ in k..n {
        links.clear();
        for (&(a, b), &len) in &pairs {
            let (ca, cb) = (owner[a].min(owner[b]), owner[a].max(owner[b]));
            if ca != cb {
                let e = links.entry((ca, cb)).or_insert(len);
                *e = e.min(len);
            }
        }
        let mut best: Option<(f64, usize, usize)> = None;
        for (&(ca, cb), &len) in &links {
            let reach = if l_bar > 0.0 { len / l_bar } else { 0.0 };
            let cost = (c_power[ca] + c_power[cb]) / p_bar + reach;
            // `links` is in (ca, cb) order, so the first of equal costs wins the tie.
            if best.is_none_or(|(c, _, _)| cost < c) {
                best = Some((cost, ca, cb));
            }
        }
        let Some((_, ca, cb)) = best else {
            return Err(config_err("clusters", "the reduced graph does not connect the loads"));
        };
        let moved = std::mem::take(&mut members[cb]);
        for &m in &moved {
            owner[m] = ca;
        }
        members[ca].extend(moved);
        members[ca].sort_unstable();
        c_power[ca] += c_power[cb];
    }
    Ok(members
        .into_iter()
        .filter(|m| !m.is_empty())
        .map(|m| m.into_iter().map(|a| ids[a]).collect())
        .collect())
}

/// The design-power weighted mean supply distance of the loads `members` (d_i itself for
/// one load).
fn weighted_distance(members: &[usize], power: &[f64], dist: &[f64]) -> f64 {
    if let [a] = members {
        return dist[*a];
    }
    let p: f64 = members.iter().map(|&a| power[a]).sum();
    members.iter().map(|&a| power[a] * dist[a]).sum::<f64>() / p
}

/// The design-power weighted mean supply distance of each cluster, m (the distance of the
/// hidden-size rule for a cluster sub-network).
pub(crate) fn cluster_distances(
    net: &Network,
    reduced: &ReducedGraph,
    clusters: &[Vec<NodeId>],
) -> Vec<f64> {
    let power: BTreeMap<NodeId, f64> = net.loads().map(|(id, s)| (id, s.design_power_kw)).collect();
    clusters
        .iter()
        .map(|c| {
            let p: Vec<f64> = c.iter().map(|id| power.get(id).copied().unwrap_or(0.0)).collect();
            let d: Vec<f64> = c.iter().map(|&id| reduced.distance_m(id).unwrap_or(0.0)).collect();
            let all: Vec<usize> = (0..c.len()).collect();
            weighted_distance(&all, &p, &d)
        })
        .collect()
}

/// The evaluation order of the cluster sub-networks (indexes into `clusters`) by the rule of
/// the module doc. Every load of the order must be in exactly one cluster.
pub(crate) fn cluster_order(
    reduced: &ReducedGraph,
    clusters: &[Vec<NodeId>],
) -> Result<Vec<usize>, PiRnnError> {
    let owner: BTreeMap<NodeId, usize> =
        clusters.iter().enumerate().flat_map(|(c, m)| m.iter().map(move |&id| (id, c))).collect();
    let pos: BTreeMap<NodeId, usize> =
        reduced.order().iter().enumerate().map(|(i, &id)| (id, i)).collect();
    let mut key = Vec::with_capacity(clusters.len());
    for m in clusters {
        let first = m.iter().filter_map(|id| pos.get(id).copied()).min();
        key.push(first.ok_or_else(|| config_err("network", "a cluster is not in the order"))?);
    }
    let mut edges: BTreeSet<(usize, usize)> = BTreeSet::new();
    for (c, m) in clusters.iter().enumerate() {
        for &id in m {
            for &p in reduced.predecessors(id) {
                match owner.get(&p) {
                    Some(&cp) if cp != c && !reduced.is_delayed(p, id) => {
                        edges.insert((cp, c));
                    }
                    _ => {}
                }
            }
        }
    }
    let mut indegree = vec![0usize; clusters.len()];
    for &(_, to) in &edges {
        indegree[to] += 1;
    }
    let mut placed = vec![false; clusters.len()];
    let mut free: BTreeSet<(usize, usize)> =
        (0..clusters.len()).filter(|&c| indegree[c] == 0).map(|c| (key[c], c)).collect();
    let mut order = Vec::with_capacity(clusters.len());
    while order.len() < clusters.len() {
        let c = match free.pop_first() {
            Some((_, c)) => c,
            // A cycle of clusters: the remaining cluster that comes first.
            None => (0..clusters.len())
                .filter(|&c| !placed[c])
                .min_by_key(|&c| key[c])
                .expect("a cluster remains"),
        };
        placed[c] = true;
        order.push(c);
        for &(_, to) in edges.range((c, 0)..(c + 1, 0)) {
            indegree[to] -= 1;
            if indegree[to] == 0 && !placed[to] {
                free.insert((key[to], to));
            }
        }
    }
    Ok(order)
}
