//! The graph algorithms of the import: the shortest-path tree that orients the pipes from the
//! station and the bridges that tell tree pipes from ring pipes.

/// Shortest distances from `source` and the tree edge into each node: Dijkstra with a binary
/// heap, O((n + m) log n). Nodes are settled in the order of (distance, index), so ties
/// resolve to the lower index.
pub(super) fn dijkstra(
    adj: &[Vec<(usize, usize)>],
    lengths: &[(f64, Option<String>)],
    source: usize,
) -> (Vec<f64>, Vec<Option<usize>>) {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    /// A heap entry ordered by distance, then index (lengths are finite and positive).
    #[derive(PartialEq)]
    struct Key(f64, usize);
    impl Eq for Key {}
    impl PartialOrd for Key {
        fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
            Some(self.cmp(other))
        }
    }
    impl Ord for Key {
        fn cmp(&self, other: &Self) -> std::cmp::Ordering {
            self.0.total_cmp(&other.0).then(self.1.cmp(&other.1))
        }
    }
    let n = adj.len();
    let mut dist = vec![f64::INFINITY; n];
    let mut parent = vec![None; n];
    let mut done = vec![false; n];
    dist[source] = 0.0;
    let mut heap = BinaryHeap::from([Reverse(Key(0.0, source))]);
    while let Some(Reverse(Key(d_u, u))) = heap.pop() {
        if done[u] || d_u > dist[u] {
            continue;
        }
        done[u] = true;
        for &(w, e) in &adj[u] {
            let d = dist[u] + lengths[e].0;
            if d < dist[w] {
                dist[w] = d;
                parent[w] = Some(e);
                heap.push(Reverse(Key(d, w)));
            }
        }
    }
    (dist, parent)
}

/// Which edges are bridges of the undirected multigraph (iterative Tarjan from `root`; the
/// graph is connected).
pub(super) fn bridges(adj: &[Vec<(usize, usize)>], n_edges: usize, root: usize) -> Vec<bool> {
    let n = adj.len();
    let mut disc = vec![usize::MAX; n];
    let mut low = vec![0usize; n];
    let mut bridge = vec![false; n_edges];
    let mut time = 0;
    // (node, edge it was entered by, next neighbour index)
    let mut stack = vec![(root, usize::MAX, 0usize)];
    disc[root] = time;
    low[root] = time;
    while let Some(&mut (u, via, ref mut next)) = stack.last_mut() {
        if *next < adj[u].len() {
            let (w, e) = adj[u][*next];
            *next += 1;
            if e == via {
                continue;
            }
            if disc[w] == usize::MAX {
                time += 1;
                disc[w] = time;
                low[w] = time;
                stack.push((w, e, 0));
            } else {
                low[u] = low[u].min(disc[w]);
            }
        } else {
            stack.pop();
            if let Some(&(p, _, _)) = stack.last() {
                low[p] = low[p].min(low[u]);
                if low[u] > disc[p] {
                    bridge[via] = true;
                }
            }
        }
    }
    bridge
}
