//! Tests of the oriented graph, the reduced graph, the evaluation order and the distances:
//! AROMA, hand-made topologies with derivations, and property tests against brute force.

use proptest::prelude::*;

use crate::test_support::{arbitrary_network, generated_network, toml_text};
use crate::{Fluid, Ground, Network, Node, NodeId, OrientedGraph, Pipe, ReducedGraph, reduce};

fn e(i: u32, j: u32) -> (NodeId, NodeId) {
    (NodeId(i), NodeId(j))
}

fn ids(list: &[u32]) -> Vec<NodeId> {
    list.iter().map(|&i| NodeId(i)).collect()
}

/// Builds a network from `(id, kind)` with kind 's', 'l' or 'j', and pipes
/// `(from, to, length_m, bidirectional)`.
fn net(nodes: &[(u32, char)], pipes: &[(u32, u32, f64, bool)]) -> Network {
    let nodes = nodes
        .iter()
        .map(|&(id, kind)| match kind {
            's' => Node::station(id),
            'l' => Node::load(id, 100.0, 45.0),
            'j' => Node::junction(id),
            _ => unreachable!("test kind {kind}"),
        })
        .collect();
    let pipes = pipes
        .iter()
        .map(|&(from, to, length, bidirectional)| {
            let mut pipe = Pipe::new(from, to, length, 0.1);
            pipe.bidirectional = bidirectional;
            pipe
        })
        .collect();
    Network::new("test", Fluid::default(), Ground::default(), nodes, pipes).expect("valid test net")
}

/// Checks the reduced edges, the delayed edges and the evaluation order.
#[track_caller]
fn check(reduced: &ReducedGraph, edges: &[(u32, u32)], delayed: &[(u32, u32)], order: &[u32]) {
    let edges: Vec<_> = edges.iter().map(|&(i, j)| e(i, j)).collect();
    let delayed: Vec<_> = delayed.iter().map(|&(i, j)| e(i, j)).collect();
    assert_eq!(reduced.edges(), edges.as_slice(), "reduced edges");
    assert_eq!(reduced.delayed_edges(), delayed.as_slice(), "delayed edges");
    assert_eq!(reduced.order(), ids(order).as_slice(), "evaluation order");
}

#[track_caller]
fn check_distance(reduced: &ReducedGraph, id: u32, expected_m: f64) {
    let got = reduced.distance_m(NodeId(id)).expect("node has a distance");
    assert!((got - expected_m).abs() <= 1e-9 * expected_m.max(1.0), "node {id}: {got} m");
}

// AROMA (configs/aroma.toml). Pipes, supply direction:
//   p0 0->6 500, p1 6->1 282.8, p2 6->2 282.8, p3 1->3 500, p4 3->7 282.8, p5 2->8 500,
//   p6 7->5 400, p7 8->4 600, p8 7<->8 282.8 (bidirectional: edges 7->8 and 8->7).
// Oriented edges E: (0,6) (1,3) (2,8) (3,7) (6,1) (6,2) (7,5) (7,8) (8,4) (8,7).
// I_s(i) = tails of edges into i:  0 {}, 1 {6}, 2 {6}, 3 {1}, 4 {8}, 5 {7}, 6 {0}, 7 {3,8},
//   8 {2,7}.
// I_r(i) = heads of edges out of i: 0 {6}, 1 {3}, 2 {8}, 3 {7}, 4 {}, 5 {}, 6 {1,2},
//   7 {5,8}, 8 {4,7}.
// Distances (shortest supply path): 6 = 500; 1 = 2 = 500 + 282.8 = 782.8; 3 = 782.8 + 500 =
//   1282.8; 8 = min(782.8 + 500, via 7: 1565.6 + 282.8) = 1282.8; 7 = min(1282.8 + 282.8,
//   via 8: 1282.8 + 282.8) = 1565.6; 5 = 1565.6 + 400 = 1965.6; 4 = 1282.8 + 600 = 1882.8.
// Reduced edges, searching from each significant node through junctions only:
//   0 -> 6 -> {1, 2}; 1 -> 3; 2 -> 8 -> {4, 7 -> 5}; 3 -> 7 -> {5, 8 -> 4}; 4, 5: none.
//   => (0,1) (0,2) (1,3) (2,4) (2,5) (3,4) (3,5), as the paper. It is a DAG: no delays.
// Order: ranks by distance are 0, 1, 2 (782.8, ids 1 < 2), 3, 4 (1882.8), 5 (1965.6);
//   Kahn: 0; then 1, 2 ready -> 1; 3 ready -> 2 (lower rank); 3; 4; 5.
#[test]
fn aroma_matches_the_paper_and_the_hand_derivation() {
    let net = crate::aroma();
    let oriented = OrientedGraph::new(&net);
    let edges: Vec<_> = oriented.edges().iter().map(|edge| (edge.from, edge.to)).collect();
    let expected = [(0, 6), (1, 3), (2, 8), (3, 7), (6, 1), (6, 2), (7, 5), (7, 8), (8, 4), (8, 7)];
    assert_eq!(edges, expected.map(|(i, j)| e(i, j)));
    let supply: [&[u32]; 9] = [&[], &[6], &[6], &[1], &[8], &[7], &[0], &[3, 8], &[2, 7]];
    let ret: [&[u32]; 9] = [&[6], &[3], &[8], &[7], &[], &[], &[1, 2], &[5, 8], &[4, 7]];
    for id in 0..9 {
        assert_eq!(oriented.supply_inlets(NodeId(id)), ids(supply[id as usize]), "I_s({id})");
        assert_eq!(oriented.return_inlets(NodeId(id)), ids(ret[id as usize]), "I_r({id})");
    }

    let reduced = reduce(&net);
    assert_eq!(reduced.significant(), ids(&[0, 1, 2, 3, 4, 5]));
    check(
        &reduced,
        &[(0, 1), (0, 2), (1, 3), (2, 4), (2, 5), (3, 4), (3, 5)],
        &[],
        &[0, 1, 2, 3, 4, 5],
    );
    assert_eq!(reduced.predecessors(NodeId(4)), ids(&[2, 3]));
    assert_eq!(reduced.predecessors(NodeId(1)), ids(&[0]));
    assert_eq!(reduced.successors(NodeId(2)), ids(&[4, 5]));
    let distances = [
        (0, 0.0),
        (1, 782.8),
        (2, 782.8),
        (3, 1282.8),
        (4, 1882.8),
        (5, 1965.6),
        (6, 500.0),
        (7, 1565.6),
        (8, 1282.8),
    ];
    for (id, d) in distances {
        check_distance(&reduced, id, d);
    }
}

// Chain S0 -> J1 -> L2 -> J3 -> L4 (100 m each): the junctions vanish, L2 separates 0 from 4:
// edges (0,2) (2,4); distances 1: 100, 2: 200, 3: 300, 4: 400.
#[test]
fn chain() {
    let net = net(
        &[(0, 's'), (1, 'j'), (2, 'l'), (3, 'j'), (4, 'l')],
        &[(0, 1, 100.0, false), (1, 2, 100.0, false), (2, 3, 100.0, false), (3, 4, 100.0, false)],
    );
    let reduced = reduce(&net);
    check(&reduced, &[(0, 2), (2, 4)], &[], &[0, 2, 4]);
    check_distance(&reduced, 3, 300.0);
    check_distance(&reduced, 4, 400.0);
}

// Tree: S0 -> J1 -> {L2 (50 m), J3 (10 m)}, J3 -> {L4, L5}, L2 -> L6; 0 -> 1 is 100 m, the
// others 100 m unless stated. From 0 the junctions 1 and 3 lead to 2, 4 and 5; from 2 only 6.
// Edges (0,2) (0,4) (0,5) (2,6). Distances: 2: 150, 4 = 5: 210, 6: 250.
// Order: ranks 0, 2 (150), 4, 5 (210), 6 (250); 6 waits for 2 only -> 0 2 4 5 6.
#[test]
fn tree() {
    let net = net(
        &[(0, 's'), (1, 'j'), (2, 'l'), (3, 'j'), (4, 'l'), (5, 'l'), (6, 'l')],
        &[
            (0, 1, 100.0, false),
            (1, 2, 50.0, false),
            (1, 3, 10.0, false),
            (3, 4, 100.0, false),
            (3, 5, 100.0, false),
            (2, 6, 100.0, false),
        ],
    );
    let reduced = reduce(&net);
    check(&reduced, &[(0, 2), (0, 4), (0, 5), (2, 6)], &[], &[0, 2, 4, 5, 6]);
    check_distance(&reduced, 5, 210.0);
    check_distance(&reduced, 6, 250.0);
    assert_eq!(reduced.predecessors(NodeId(6)), ids(&[2]));
}

// A loop closed by a bidirectional pipe between junctions (AROMA's pattern):
// S0 -> J1 -> {L2, L3}; L2 -> J4; L3 -> J5; J4 <-> J5; J4 -> L6; J5 -> L7 (all 100 m).
// From 2: J4 -> 6 and J4 -> J5 -> 7; from 3: J5 -> 7 and J5 -> J4 -> 6. No junction path
// leads back into 2 or 3 (their only inlet is J1, fed only by 0): a DAG.
// Edges (0,2) (0,3) (2,6) (2,7) (3,6) (3,7), no delays; order 0 2 3 6 7.
#[test]
fn loop_through_a_bidirectional_pipe() {
    let net = net(
        &[(0, 's'), (1, 'j'), (2, 'l'), (3, 'l'), (4, 'j'), (5, 'j'), (6, 'l'), (7, 'l')],
        &[
            (0, 1, 100.0, false),
            (1, 2, 100.0, false),
            (1, 3, 100.0, false),
            (2, 4, 100.0, false),
            (3, 5, 100.0, false),
            (4, 5, 100.0, true),
            (4, 6, 100.0, false),
            (5, 7, 100.0, false),
        ],
    );
    let reduced = reduce(&net);
    check(&reduced, &[(0, 2), (0, 3), (2, 6), (2, 7), (3, 6), (3, 7)], &[], &[0, 2, 3, 6, 7]);
    assert_eq!(OrientedGraph::new(&net).supply_inlets(NodeId(4)), ids(&[2, 5]));
}

// Loads in series S0 -> L1 -> L2 -> L3 (100 m each) plus a bypass S0 -> J4 (150 m) -> L3
// (100 m). L1 is significant, so 0 does not reach 2 directly; the bypass gives (0,3).
// Edges (0,1) (0,3) (1,2) (2,3). Distances 1: 100, 2: 200, 3: min(300, 250) = 250.
#[test]
fn loads_in_series() {
    let net = net(
        &[(0, 's'), (1, 'l'), (2, 'l'), (3, 'l'), (4, 'j')],
        &[
            (0, 1, 100.0, false),
            (1, 2, 100.0, false),
            (2, 3, 100.0, false),
            (0, 4, 150.0, false),
            (4, 3, 100.0, false),
        ],
    );
    let reduced = reduce(&net);
    check(&reduced, &[(0, 1), (0, 3), (1, 2), (2, 3)], &[], &[0, 1, 2, 3]);
    check_distance(&reduced, 3, 250.0);
}

// Long junction chains: S0 -> J1 -> ... -> J50 -> L51 -> J52 -> ... -> J60 -> L61, 10 m each.
// Only the significant ends remain: (0,51) (51,61); distance of 51 = 51 x 10 m = 510 m, of 61
// = 610 m.
#[test]
fn long_junction_chains() {
    let mut nodes = vec![(0, 's')];
    nodes.extend((1..=61).map(|id| (id, if id == 51 || id == 61 { 'l' } else { 'j' })));
    let pipes: Vec<_> = (0..61).map(|i| (i, i + 1, 10.0, false)).collect();
    let reduced = reduce(&net(&nodes, &pipes));
    check(&reduced, &[(0, 51), (51, 61)], &[], &[0, 51, 61]);
    check_distance(&reduced, 61, 610.0);
}

// Cycle between loads: S0 -> J1 (100 m) -> L2 (a m), J1 -> L3 (b m), L2 <-> L3 (50 m, bidirectional).
// Edges (0,2) (0,3) (2,3) (3,2): a cycle 2 <-> 3.
// a = 100, b = 300: distances 2: 200, 3: min(400, 250) = 250, ranks 0, 2, 3. The DFS from 0
// visits 2 first (lower rank), then 3 from 2 (tree edge 2 -> 3); at 3, the edge 3 -> 2 points
// at a node on the stack: delayed (3,2). Order 0 2 3.
// a = 300, b = 100: distances 3: 200, 2: 250; the DFS visits 3 first; delayed (2,3); order
// 0 3 2. The rule follows the distance, not the id.
#[test]
fn cycle_between_loads_delays_the_edge_back_towards_the_station() {
    let nodes = [(0, 's'), (1, 'j'), (2, 'l'), (3, 'l')];
    let near_two = net(
        &nodes,
        &[(0, 1, 100.0, false), (1, 2, 100.0, false), (1, 3, 300.0, false), (2, 3, 50.0, true)],
    );
    let reduced = reduce(&near_two);
    check(&reduced, &[(0, 2), (0, 3), (2, 3), (3, 2)], &[(3, 2)], &[0, 2, 3]);
    assert!(reduced.is_delayed(NodeId(3), NodeId(2)));
    assert!(!reduced.is_delayed(NodeId(2), NodeId(3)));
    assert_eq!(reduced.predecessors(NodeId(2)), ids(&[0, 3]));

    let near_three = net(
        &nodes,
        &[(0, 1, 100.0, false), (1, 2, 300.0, false), (1, 3, 100.0, false), (2, 3, 50.0, true)],
    );
    check(&reduce(&near_three), &[(0, 2), (0, 3), (2, 3), (3, 2)], &[(2, 3)], &[0, 3, 2]);
}

// A three-load cycle S0 -> L1 -> L2 -> L3 -> J4 -> L1 (100 m each): edges (0,1) (1,2) (2,3)
// (3,1). DFS 0 -> 1 -> 2 -> 3, then 3 -> 1 hits the stack: delayed (3,1). Order 0 1 2 3.
// A pipe into the station: S0 -> L5 (1000 m) -> J6 -> S0 gives (0,5) and (5,0); the station
// is always on the DFS stack, so (5,0) is delayed. Ranks: 1 (100), 2, 3, 5 (1000).
#[test]
fn longer_cycles_and_edges_into_the_station() {
    let net = net(
        &[(0, 's'), (1, 'l'), (2, 'l'), (3, 'l'), (4, 'j'), (5, 'l'), (6, 'j')],
        &[
            (0, 1, 100.0, false),
            (1, 2, 100.0, false),
            (2, 3, 100.0, false),
            (3, 4, 100.0, false),
            (4, 1, 100.0, false),
            (0, 5, 1000.0, false),
            (5, 6, 100.0, false),
            (6, 0, 100.0, false),
        ],
    );
    check(
        &reduce(&net),
        &[(0, 1), (0, 5), (1, 2), (2, 3), (3, 1), (5, 0)],
        &[(3, 1), (5, 0)],
        &[0, 1, 2, 3, 5],
    );
}

// Parallel pipes S0 => L1 (two pipes) give two oriented edges but one reduced edge; a path
// L1 -> J2 -> L1 back to itself gives no self edge (i != j in eq:reducededge). Distance of 1:
// the shorter parallel pipe, 80 m.
#[test]
fn parallel_pipes_and_no_self_edges() {
    let net = net(
        &[(0, 's'), (1, 'l'), (2, 'j')],
        &[(0, 1, 100.0, false), (0, 1, 80.0, false), (1, 2, 10.0, false), (2, 1, 10.0, false)],
    );
    assert_eq!(OrientedGraph::new(&net).edges().len(), 4);
    let reduced = reduce(&net);
    check(&reduced, &[(0, 1)], &[], &[0, 1]);
    check_distance(&reduced, 1, 80.0);
}

// A junction that no supply pipe reaches (0 -> L1 and J2 -> L1) has no distance.
#[test]
fn unreachable_junction_has_no_distance() {
    let net = net(&[(0, 's'), (1, 'l'), (2, 'j')], &[(0, 1, 100.0, false), (2, 1, 100.0, false)]);
    let reduced = reduce(&net);
    assert_eq!(reduced.distance_m(NodeId(2)), None);
    assert_eq!(reduced.distance_m(NodeId(9)), None);
    check_distance(&reduced, 1, 100.0);
}

// ---------------------------------------------------------------------------------------------
// Brute force, computed from `net.pipes()` directly (no OrientedGraph, no search code shared).

/// Directed adjacency matrix of the supply edges, over dense node indices.
fn adjacency(net: &Network) -> Vec<Vec<bool>> {
    let n = net.nodes().len();
    let idx = |id| net.nodes().iter().position(|node| node.id == id).unwrap();
    let mut adj = vec![vec![false; n]; n];
    for pipe in net.pipes() {
        adj[idx(pipe.from)][idx(pipe.to)] = true;
        if pipe.bidirectional {
            adj[idx(pipe.to)][idx(pipe.from)] = true;
        }
    }
    adj
}

/// Floyd-Warshall closure restricted to junction intermediates: `r[a][b]` iff a path a -> b
/// exists whose intermediate nodes are all junctions. eq:reducededge is then
/// { (i, j) significant, i != j, r[i][j] }.
fn brute_reduced_edges(net: &Network) -> Vec<(NodeId, NodeId)> {
    let nodes = net.nodes();
    let mut r = adjacency(net);
    let n = nodes.len();
    for k in (0..n).filter(|&k| !nodes[k].is_significant()) {
        let row_k = r[k].clone();
        for row_a in r.iter_mut().filter(|row| row[k]) {
            for (ab, &kb) in row_a.iter_mut().zip(&row_k) {
                *ab |= kb;
            }
        }
    }
    let mut edges = Vec::new();
    for a in 0..n {
        for b in 0..n {
            if a != b && nodes[a].is_significant() && nodes[b].is_significant() && r[a][b] {
                edges.push((nodes[a].id, nodes[b].id));
            }
        }
    }
    edges
}

/// A simple path from i to j through junctions only, by exhaustive depth-first enumeration.
fn witness(net: &Network, adj: &[Vec<bool>], i: usize, j: usize) -> Option<Vec<usize>> {
    fn extend(
        net: &Network,
        adj: &[Vec<bool>],
        path: &mut Vec<usize>,
        j: usize,
    ) -> Option<Vec<usize>> {
        let a = *path.last().unwrap();
        for b in 0..adj.len() {
            if !adj[a][b] {
                continue;
            }
            if b == j {
                let mut found = path.clone();
                found.push(b);
                return Some(found);
            }
            if !net.nodes()[b].is_significant() && !path.contains(&b) {
                path.push(b);
                if let Some(found) = extend(net, adj, path, j) {
                    return Some(found);
                }
                path.pop();
            }
        }
        None
    }
    extend(net, adj, &mut vec![i], j)
}

/// Bellman-Ford distances from the station over the pipes.
fn brute_distances(net: &Network) -> Vec<Option<f64>> {
    let nodes = net.nodes();
    let idx = |id| nodes.iter().position(|node: &Node| node.id == id).unwrap();
    let mut dist = vec![f64::INFINITY; nodes.len()];
    dist[idx(net.station())] = 0.0;
    for _ in 0..nodes.len() {
        for pipe in net.pipes() {
            let (a, b) = (idx(pipe.from), idx(pipe.to));
            dist[b] = dist[b].min(dist[a] + pipe.length_m);
            if pipe.bidirectional {
                dist[a] = dist[a].min(dist[b] + pipe.length_m);
            }
        }
    }
    dist.into_iter().map(|d| d.is_finite().then_some(d)).collect()
}

/// Whether `to` is reachable from `from` along `edges`.
fn reaches(edges: &[(NodeId, NodeId)], from: NodeId, to: NodeId) -> bool {
    let mut seen = vec![from];
    let mut stack = vec![from];
    while let Some(a) = stack.pop() {
        if a == to {
            return true;
        }
        for &(x, y) in edges {
            if x == a && !seen.contains(&y) {
                seen.push(y);
                stack.push(y);
            }
        }
    }
    false
}

/// Every property of the reduction against brute force.
fn check_properties(net: &Network) -> Result<(), TestCaseError> {
    let reduced = reduce(net);
    let nodes = net.nodes();
    let station = net.station();

    // eq:reducededge, both directions: every reduced edge is a brute-force edge and back.
    let expected = brute_reduced_edges(net);
    prop_assert_eq!(reduced.edges(), expected.as_slice());
    let adj = adjacency(net);
    let idx = |id| nodes.iter().position(|node: &Node| node.id == id).unwrap();
    for &(i, j) in reduced.edges() {
        let path = witness(net, &adj, idx(i), idx(j));
        prop_assert!(path.is_some(), "no witness path for ({}, {})", i, j);
        let path = path.unwrap();
        for pair in path.windows(2) {
            prop_assert!(adj[pair[0]][pair[1]]);
        }
        for &k in &path[1..path.len() - 1] {
            prop_assert!(!nodes[k].is_significant());
        }
    }

    // Significant nodes: the station and every load; every load is reached in the reduced
    // graph from the station.
    let mut significant: Vec<NodeId> = net.load_ids();
    significant.push(station);
    significant.sort();
    prop_assert_eq!(reduced.significant(), significant.as_slice());
    for load in net.load_ids() {
        prop_assert!(reaches(reduced.edges(), station, load), "load {} not reached", load);
    }
    for &id in reduced.significant() {
        let preds: Vec<NodeId> =
            reduced.edges().iter().filter(|(_, j)| *j == id).map(|(i, _)| *i).collect();
        prop_assert_eq!(reduced.predecessors(id), preds.as_slice());
    }

    // Order: a permutation of the significant nodes, station first, every undelayed edge
    // forward.
    let order = reduced.order();
    prop_assert_eq!(order[0], station);
    let mut sorted = order.to_vec();
    sorted.sort();
    prop_assert_eq!(&sorted, &significant);
    let pos = |id| order.iter().position(|&x| x == id).unwrap();
    let undelayed: Vec<_> =
        reduced.edges().iter().copied().filter(|&(i, j)| !reduced.is_delayed(i, j)).collect();
    for &(i, j) in &undelayed {
        prop_assert!(pos(i) < pos(j), "undelayed edge ({}, {}) goes backwards", i, j);
    }
    // Delayed edges are reduced edges that close a cycle of undelayed edges; none in a DAG.
    for &(i, j) in reduced.delayed_edges() {
        prop_assert!(reduced.edges().contains(&(i, j)));
        prop_assert!(reaches(&undelayed, j, i), "delayed ({}, {}) closes no cycle", i, j);
    }
    let cyclic = reduced.edges().iter().any(|&(i, j)| reaches(reduced.edges(), j, i));
    prop_assert_eq!(cyclic, !reduced.delayed_edges().is_empty());

    // Reducing twice changes nothing: the network of the significant nodes with one pipe per
    // reduced edge has no junctions, so its reduced edges are its pipes, the same edges.
    let again = Network::new(
        "reduced",
        Fluid::default(),
        Ground::default(),
        nodes.iter().filter(|node| node.is_significant()).cloned().collect(),
        reduced.edges().iter().map(|&(i, j)| Pipe::new(i.0, j.0, 100.0, 0.1)).collect(),
    )
    .map_err(|e| TestCaseError::fail(e.to_string()))?;
    let twice = reduce(&again);
    prop_assert_eq!(twice.edges(), reduced.edges());

    // Distances against Bellman-Ford.
    for (node, brute) in nodes.iter().zip(brute_distances(net)) {
        let got = reduced.distance_m(node.id);
        match (got, brute) {
            (Some(x), Some(y)) => prop_assert!((x - y).abs() <= 1e-9 * y.max(1.0)),
            (x, y) => prop_assert_eq!(x, y),
        }
    }
    Ok(())
}

/// A permutation of 0..n from a seed (LCG-driven Fisher-Yates; deterministic).
fn permutation(n: usize, mut seed: u64) -> Vec<usize> {
    let mut perm: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        perm.swap(i, (seed >> 33) as usize % (i + 1));
    }
    perm
}

/// Same network, nodes and pipes declared in another order, in code and in TOML.
fn check_order_independence(net: &Network, seed: u64) -> Result<(), TestCaseError> {
    let nodes: Vec<Node> =
        permutation(net.nodes().len(), seed).into_iter().map(|k| net.nodes()[k].clone()).collect();
    let pipes: Vec<Pipe> =
        permutation(net.pipes().len(), seed ^ 0x5eed).into_iter().map(|k| net.pipes()[k]).collect();
    let reduced = reduce(net);
    prop_assert_eq!(&reduce(net), &reduced, "not deterministic");

    let text = toml_text(net.name(), &nodes, &pipes);
    let from_toml =
        Network::from_toml_str(&text).map_err(|e| TestCaseError::fail(e.to_string()))?;
    prop_assert_eq!(&reduce(&from_toml), &reduced, "TOML order changed the result");
    let in_code = Network::new(net.name(), *net.fluid(), *net.ground(), nodes, pipes)
        .map_err(|e| TestCaseError::fail(e.to_string()))?;
    prop_assert_eq!(&reduce(&in_code), &reduced, "declaration order changed the result");

    let pairs = |g: &OrientedGraph| -> Vec<(NodeId, NodeId)> {
        g.edges().iter().map(|edge| (edge.from, edge.to)).collect()
    };
    let oriented = OrientedGraph::new(net);
    let shuffled = OrientedGraph::new(&in_code);
    prop_assert_eq!(pairs(&shuffled), pairs(&oriented));
    for node in net.nodes() {
        prop_assert_eq!(shuffled.supply_inlets(node.id), oriented.supply_inlets(node.id));
        prop_assert_eq!(shuffled.return_inlets(node.id), oriented.return_inlets(node.id));
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn arbitrary_topologies_match_brute_force(net in arbitrary_network(9), seed in any::<u64>()) {
        check_properties(&net)?;
        check_order_independence(&net, seed)?;
    }

    #[test]
    fn generated_networks_match_brute_force(net in generated_network(40), seed in any::<u64>()) {
        check_properties(&net)?;
        check_order_independence(&net, seed)?;
    }
}
