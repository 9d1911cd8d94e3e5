//! The reduced graph of `eq:reducededge`, the PI-RNN's evaluation order and the distances
//! from the station.
//!
//! The rules are documented on [`ReducedGraph`].

use std::cmp::{Ordering, Reverse};
use std::collections::BinaryHeap;

use crate::{Network, NodeId, OrientedGraph};

/// The reduced graph of a [`Network`] on its significant nodes, with the PI-RNN's evaluation
/// order, the delayed edges and the distances from the station.
///
/// # Reduced edges
///
/// The significant nodes are the station and the loads. A reduced edge (i, j), i != j, exists
/// iff the oriented supply graph has a directed path i = b_1 -> b_2 -> ... -> b_n = j whose
/// intermediate nodes b_2 .. b_{n-1} are all junctions. It is found by one graph search from
/// each significant node i that expands junctions only: every significant node met is a head
/// j of an edge (i, j) and is not expanded further. The cost is the sum, over significant
/// nodes, of the junction regions they feed: O(n_sig (n + m)) at worst, O(n + m) per node in
/// networks whose junction regions are small.
///
/// # Distances
///
/// `distance_m(i)` is the length of the shortest directed supply path from the station to i
/// (Dijkstra on pipe lengths over the oriented graph, both directions of a bidirectional pipe).
/// Junctions that no supply path reaches have no distance.
///
/// # Evaluation order and delayed edges
///
/// Significant nodes are ranked by (distance from the station, id): the station has rank 0.
/// The delayed edges are the back edges of a depth-first search of the reduced graph that
/// starts at the station and visits the successors of each node in ascending rank: an edge
/// (i, j) is delayed iff j is on the search stack (an ancestor of i in the DFS tree) when
/// the edge is examined. Removing the back edges of a DFS leaves an acyclic graph, and a DFS
/// of an acyclic graph has no back edges, so a DAG (such as AROMA) gets no delayed edges. Every delayed edge (i, j) closes a cycle: j reaches i
/// along undelayed edges (the DFS tree path). Edges into the station, possible when a pipe
/// points at it, are always delayed.
///
/// The evaluation order is the topological order of the undelayed edges that, among the
/// nodes whose undelayed predecessors are all evaluated, always takes the one of lowest rank
/// next (Kahn's algorithm with a priority queue). The station comes first. Both the order
/// and the delayed edges depend only on the topology, lengths and ids, not on the order in
/// which nodes and pipes were declared.
#[derive(Debug, Clone, PartialEq)]
pub struct ReducedGraph {
    station: NodeId,
    significant: Vec<NodeId>,
    edges: Vec<(NodeId, NodeId)>,
    predecessors: Vec<Vec<NodeId>>,
    successors: Vec<Vec<NodeId>>,
    order: Vec<NodeId>,
    delayed: Vec<(NodeId, NodeId)>,
    node_ids: Vec<NodeId>,
    distances_m: Vec<Option<f64>>,
}

/// Builds the reduced graph of a network (`eq:reducededge`), its evaluation order, its
/// delayed edges and the distances from the station.
///
/// ```
/// # let net = dhs_graph::generate::scale_network(30);
/// let reduced = dhs_graph::reduce(&net);
/// assert_eq!(reduced.order()[0], net.station());
/// ```
pub fn reduce(net: &Network) -> ReducedGraph {
    ReducedGraph::new(net)
}

impl ReducedGraph {
    /// Same as [`reduce`].
    pub fn new(net: &Network) -> ReducedGraph {
        let oriented = OrientedGraph::new(net);
        Self::from_oriented(net, &oriented)
    }

    /// Builds the reduced graph from an already built oriented graph of the same network.
    pub fn from_oriented(net: &Network, oriented: &OrientedGraph) -> ReducedGraph {
        let nodes = net.nodes();
        let n = nodes.len();
        let out = oriented.out();
        let node_ids: Vec<NodeId> = nodes.iter().map(|node| node.id).collect();

        // Dense index of each significant node, and its position among them.
        let sig_dense: Vec<usize> = (0..n).filter(|&a| nodes[a].is_significant()).collect();
        let mut sig_pos = vec![usize::MAX; n];
        for (pos, &a) in sig_dense.iter().enumerate() {
            sig_pos[a] = pos;
        }
        let n_sig = sig_dense.len();
        let significant: Vec<NodeId> = sig_dense.iter().map(|&a| node_ids[a]).collect();

        // eq:reducededge: one search per significant node, expanding junctions only.
        let mut succ_pos: Vec<Vec<usize>> = vec![Vec::new(); n_sig];
        let mut stamp = vec![usize::MAX; n];
        let mut stack = Vec::new();
        for (pos, &start) in sig_dense.iter().enumerate() {
            stamp[start] = pos;
            stack.push(start);
            while let Some(a) = stack.pop() {
                for &(b, _) in &out[a] {
                    if stamp[b] == pos {
                        continue;
                    }
                    stamp[b] = pos;
                    if sig_pos[b] == usize::MAX {
                        stack.push(b);
                    } else {
                        succ_pos[pos].push(sig_pos[b]);
                    }
                }
            }
            succ_pos[pos].sort_unstable();
        }

        let distances_m = shortest_distances(net, oriented);

        // Rank: (distance from the station, id); unreachable nodes (none in a valid network)
        // last.
        let mut by_rank: Vec<usize> = (0..n_sig).collect();
        by_rank.sort_by(|&p, &q| {
            cmp_distance(distances_m[sig_dense[p]], distances_m[sig_dense[q]])
                .then(significant[p].cmp(&significant[q]))
        });
        let mut rank = vec![0; n_sig];
        for (r, &pos) in by_rank.iter().enumerate() {
            rank[pos] = r;
        }

        let delayed_pos = dfs_back_edges(&succ_pos, &rank, &by_rank);
        let order_pos = kahn_order(&succ_pos, &delayed_pos, &rank);

        let edges: Vec<(NodeId, NodeId)> = succ_pos
            .iter()
            .enumerate()
            .flat_map(|(p, list)| list.iter().map(move |&q| (p, q)))
            .map(|(p, q)| (significant[p], significant[q]))
            .collect();
        let mut predecessors = vec![Vec::new(); n_sig];
        for (p, list) in succ_pos.iter().enumerate() {
            for &q in list {
                predecessors[q].push(significant[p]);
            }
        }
        let successors =
            succ_pos.iter().map(|list| list.iter().map(|&q| significant[q]).collect()).collect();
        let mut delayed: Vec<(NodeId, NodeId)> =
            delayed_pos.iter().map(|&(p, q)| (significant[p], significant[q])).collect();
        delayed.sort_unstable();
        let order = order_pos.iter().map(|&p| significant[p]).collect();

        ReducedGraph {
            station: net.station(),
            significant,
            edges,
            predecessors,
            successors,
            order,
            delayed,
            node_ids,
            distances_m,
        }
    }

    /// The station's id.
    pub fn station(&self) -> NodeId {
        self.station
    }

    /// The significant nodes (station and loads), ascending by id.
    pub fn significant(&self) -> &[NodeId] {
        &self.significant
    }

    /// The reduced edges (i, j) of `eq:reducededge`, sorted lexicographically.
    pub fn edges(&self) -> &[(NodeId, NodeId)] {
        &self.edges
    }

    /// The heads j of the reduced edges (i, j) leaving `id` (including delayed ones),
    /// ascending; empty for a junction or an unknown id.
    pub fn successors(&self, id: NodeId) -> &[NodeId] {
        self.sig(id).map_or(&[], |p| &self.successors[p])
    }

    /// The tails i of the reduced edges (i, j = `id`) (including delayed ones), ascending: the
    /// significant nodes whose supply temperature feeds node `id` directly. Empty for a
    /// junction or an unknown id.
    pub fn predecessors(&self, id: NodeId) -> &[NodeId] {
        self.sig(id).map_or(&[], |p| &self.predecessors[p])
    }

    /// The evaluation order of the significant nodes: the station first, then every node after
    /// all its undelayed predecessors (see the module doc for the tie-breaking rule).
    pub fn order(&self) -> &[NodeId] {
        &self.order
    }

    /// The reduced edges evaluated with a one-step delay, sorted lexicographically; empty
    /// iff the reduced graph is acyclic.
    pub fn delayed_edges(&self) -> &[(NodeId, NodeId)] {
        &self.delayed
    }

    /// Whether the reduced edge (from, to) is delayed.
    pub fn is_delayed(&self, from: NodeId, to: NodeId) -> bool {
        self.delayed.binary_search(&(from, to)).is_ok()
    }

    /// Shortest supply-path distance from the station, m; `None` for a node no supply path
    /// reaches (only junctions can be such) or an unknown id.
    pub fn distance_m(&self, id: NodeId) -> Option<f64> {
        self.node_ids.binary_search(&id).ok().and_then(|idx| self.distances_m[idx])
    }

    /// The distances of every node, ascending by id (see [`ReducedGraph::distance_m`]).
    pub fn distances_m(&self) -> impl Iterator<Item = (NodeId, Option<f64>)> + '_ {
        self.node_ids.iter().copied().zip(self.distances_m.iter().copied())
    }

    fn sig(&self, id: NodeId) -> Option<usize> {
        self.significant.binary_search(&id).ok()
    }
}

fn cmp_distance(a: Option<f64>, b: Option<f64>) -> Ordering {
    match (a, b) {
        (Some(x), Some(y)) => x.total_cmp(&y),
        (Some(_), None) => Ordering::Less,
        (None, Some(_)) => Ordering::Greater,
        (None, None) => Ordering::Equal,
    }
}

/// A non-negative finite distance ordered by `total_cmp`, for the Dijkstra heap.
#[derive(Clone, Copy, PartialEq)]
struct Dist(f64);

impl Eq for Dist {}

impl PartialOrd for Dist {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Dist {
    fn cmp(&self, other: &Self) -> Ordering {
        self.0.total_cmp(&other.0)
    }
}

/// Dijkstra from the station along supply edges; aligned with `net.nodes()`.
fn shortest_distances(net: &Network, oriented: &OrientedGraph) -> Vec<Option<f64>> {
    let out = oriented.out();
    let n = out.len();
    let mut dist: Vec<Option<f64>> = vec![None; n];
    let mut done = vec![false; n];
    let start = net.node_index(net.station()).expect("the station is a node");
    dist[start] = Some(0.0);
    let mut heap = BinaryHeap::from([Reverse((Dist(0.0), start))]);
    while let Some(Reverse((Dist(d), a))) = heap.pop() {
        if done[a] {
            continue;
        }
        done[a] = true;
        for &(b, pipe) in &out[a] {
            let candidate = d + net.pipe(pipe).length_m;
            if dist[b].is_none_or(|old| candidate < old) {
                dist[b] = Some(candidate);
                heap.push(Reverse((Dist(candidate), b)));
            }
        }
    }
    dist
}

/// The back edges of an iterative DFS over `succ` (positions), started at rank 0 and then at
/// any node still unvisited in rank order, visiting successors in ascending rank.
fn dfs_back_edges(succ: &[Vec<usize>], rank: &[usize], by_rank: &[usize]) -> Vec<(usize, usize)> {
    const NEW: u8 = 0;
    const ON_STACK: u8 = 1;
    const DONE: u8 = 2;
    let sorted: Vec<Vec<usize>> = succ
        .iter()
        .map(|list| {
            let mut list = list.clone();
            list.sort_by_key(|&q| rank[q]);
            list
        })
        .collect();
    let mut state = vec![NEW; succ.len()];
    let mut back = Vec::new();
    // (node, index of the next successor to examine)
    let mut stack: Vec<(usize, usize)> = Vec::new();
    for &root in by_rank {
        if state[root] != NEW {
            continue;
        }
        state[root] = ON_STACK;
        stack.push((root, 0));
        while let Some(top) = stack.last_mut() {
            let (p, next) = *top;
            if let Some(&q) = sorted[p].get(next) {
                top.1 += 1;
                match state[q] {
                    NEW => {
                        state[q] = ON_STACK;
                        stack.push((q, 0));
                    }
                    ON_STACK => back.push((p, q)),
                    _ => {}
                }
            } else {
                state[p] = DONE;
                stack.pop();
            }
        }
    }
    back
}

/// Kahn's algorithm on the undelayed edges, lowest rank first among the ready nodes.
fn kahn_order(succ: &[Vec<usize>], delayed: &[(usize, usize)], rank: &[usize]) -> Vec<usize> {
    let n = succ.len();
    let mut delayed = delayed.to_vec();
    delayed.sort_unstable();
    let is_delayed = |p: usize, q: usize| delayed.binary_search(&(p, q)).is_ok();
    let mut indegree = vec![0usize; n];
    for (p, list) in succ.iter().enumerate() {
        for &q in list {
            if !is_delayed(p, q) {
                indegree[q] += 1;
            }
        }
    }
    let mut ready: BinaryHeap<Reverse<(usize, usize)>> =
        (0..n).filter(|&p| indegree[p] == 0).map(|p| Reverse((rank[p], p))).collect();
    let mut order = Vec::with_capacity(n);
    while let Some(Reverse((_, p))) = ready.pop() {
        order.push(p);
        for &q in &succ[p] {
            if !is_delayed(p, q) {
                indegree[q] -= 1;
                if indegree[q] == 0 {
                    ready.push(Reverse((rank[q], q)));
                }
            }
        }
    }
    debug_assert_eq!(order.len(), n, "the undelayed edges of a DFS are acyclic");
    order
}

#[cfg(test)]
mod tests;
