//! The oriented graph G = (N, E) of the supply network and the inlet sets of `sec:dhs`.
//!
//! Every pipe gives one supply edge in its declared `from -> to` direction; a `bidirectional`
//! pipe gives both directions. The return network is the mirror image of the supply network
//! (every return pipe runs `to -> from`), so it needs no edges of its own: its inlet sets are
//! read off the same edge set,
//!
//! ```text
//! I_s(i) = { j in N | (j, i) in E }     (supply water enters i from j)
//! I_r(i) = { j in N | (i, j) in E }     (return water enters i from j)
//! ```

use crate::{Network, NodeId, PipeId};

/// One supply-direction edge of the oriented graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Edge {
    /// Upstream node (supply direction).
    pub from: NodeId,
    /// Downstream node (supply direction).
    pub to: NodeId,
    /// The pipe this edge runs along.
    pub pipe: PipeId,
    /// `true` for the second edge of a bidirectional pipe, which runs against the pipe's
    /// declared `from -> to` direction.
    pub reversed: bool,
}

/// The oriented supply graph of a [`Network`] with its inlet sets.
///
/// Node-indexed data is aligned with [`Network::nodes`] (dense index, ascending id).
#[derive(Debug, Clone, PartialEq)]
pub struct OrientedGraph {
    node_ids: Vec<NodeId>,
    edges: Vec<Edge>,
    supply_inlets: Vec<Vec<NodeId>>,
    return_inlets: Vec<Vec<NodeId>>,
    /// Dense adjacency: `out[a]` = dense indices of the heads of the edges leaving node `a`,
    /// with the edge's pipe, sorted by (head id, pipe).
    out: Vec<Vec<(usize, PipeId)>>,
}

impl OrientedGraph {
    /// Builds the oriented graph of a network: `n_pipes + n_bidirectional` edges.
    pub fn new(net: &Network) -> OrientedGraph {
        let n = net.nodes().len();
        let node_ids: Vec<NodeId> = net.nodes().iter().map(|node| node.id).collect();
        let mut edges = Vec::with_capacity(net.pipes().len() * 2);
        for (pipe_idx, pipe) in net.pipes().iter().enumerate() {
            let pipe_id = PipeId(pipe_idx as u32);
            edges.push(Edge { from: pipe.from, to: pipe.to, pipe: pipe_id, reversed: false });
            if pipe.bidirectional {
                edges.push(Edge { from: pipe.to, to: pipe.from, pipe: pipe_id, reversed: true });
            }
        }
        edges.sort();
        let index =
            |id: NodeId| net.node_index(id).expect("a valid network's pipes join known nodes");
        let mut out = vec![Vec::new(); n];
        let mut supply_inlets = vec![Vec::new(); n];
        let mut return_inlets = vec![Vec::new(); n];
        // `edges` is sorted by (from, to), so every list below is built in ascending order.
        for edge in &edges {
            let (a, b) = (index(edge.from), index(edge.to));
            out[a].push((b, edge.pipe));
            supply_inlets[b].push(edge.from);
            return_inlets[a].push(edge.to);
        }
        for list in supply_inlets.iter_mut().chain(return_inlets.iter_mut()) {
            list.sort();
            list.dedup();
        }
        OrientedGraph { node_ids, edges, supply_inlets, return_inlets, out }
    }

    /// All supply-direction edges, sorted lexicographically by (from, to, pipe, reversed).
    /// Parallel pipes give one edge each.
    pub fn edges(&self) -> &[Edge] {
        &self.edges
    }

    /// The supply inlet set I_s(i) = { j | (j, i) in E }, ascending; empty for an unknown id.
    pub fn supply_inlets(&self, id: NodeId) -> &[NodeId] {
        self.dense(id).map_or(&[], |idx| &self.supply_inlets[idx])
    }

    /// The return inlet set I_r(i) = { j | (i, j) in E }, ascending; empty for an unknown id.
    pub fn return_inlets(&self, id: NodeId) -> &[NodeId] {
        self.dense(id).map_or(&[], |idx| &self.return_inlets[idx])
    }

    /// Dense index of a node id (position in [`Network::nodes`]).
    fn dense(&self, id: NodeId) -> Option<usize> {
        self.node_ids.binary_search(&id).ok()
    }

    /// Dense out-adjacency, for the reduction and the distances.
    pub(crate) fn out(&self) -> &[Vec<(usize, PipeId)>] {
        &self.out
    }
}
