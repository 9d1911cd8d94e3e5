//! `dhs-graph`: the description of a district heating network and the graphs derived from it.
//!
//! This is the bottom layer of the workspace. It knows the network's topology and pipe data,
//! validates a description, and derives what the paper (Boca de Giuli, La Bella, Scattolini)
//! builds on.
//!
//! # Entry types
//!
//! - [`Network`]: a validated description, built from TOML text ([`Network::from_toml_str`],
//!   `docs/formats.md` §2) or in code ([`Network::new`]); errors are [`GraphError`]s naming the entry.
//! - [`OrientedGraph`]: the oriented supply graph G = (N, E) and its inlet sets.
//! - [`reduce`] → [`ReducedGraph`]: the reduced graph on the significant nodes, the PI-RNN's
//!   evaluation order, its delayed edges and the distances from the station (m).
//! - [`import`]: networks from a DHNx CSV folder or a GeoJSON FeatureCollection, with the
//!   assumed values (lengths, orientation, diameters, heat transfer) stated;
//! - [`export`]: a network and a state of it as GeoJSON for GIS viewers;
//! - [`generate`]: seeded random networks for tests and scale benchmarks;
//! - [`aroma`] / [`AROMA_TOML`]: the paper's AROMA network, bundled with the crate;
//!   `test_support` (feature `test-support`): proptest strategies.
//!
//! Library code does no file I/O: callers read the file and pass its text.
//!
//! # Equations
//!
//! Oriented graph (`sec:dhs`): one supply edge (from, to) per pipe in its declared direction,
//! both (from, to) and (to, from) for a `bidirectional` pipe. The return network is the
//! mirror, so the inlet sets of node i are
//!
//! ```text
//! I_s(i) = { j in N | (j, i) in E },      I_r(i) = { j in N | (i, j) in E }.
//! ```
//!
//! Reduced graph (`eq:reducededge`) on the significant nodes Ñ = {station} ∪ loads:
//!
//! ```text
//! Ẽ = { (i, j) in Ñ x Ñ, i != j | there is a path b_1 = i -> b_2 -> ... -> b_n = j in E
//!                                   with b_k not in Ñ for k = 2 .. n-1 }.
//! ```
//!
//! Evaluation order: significant nodes are ranked by (shortest supply-path distance from the
//! station, id). The delayed edges are the back edges of a depth-first search of the reduced
//! graph from the station that visits successors in ascending rank; they are empty iff the
//! reduced graph is acyclic. The order is the topological order of the remaining edges that
//! takes the lowest-ranked ready node first; the station is first. Details: [`ReducedGraph`].
//!
//! # Example
//!
//! ```
//! use dhs_graph::{Network, NodeId, OrientedGraph, reduce};
//! // station 0 -> junction 2 -> loads 1 and 3; load 1 -> load 3.
//! let net = Network::from_toml_str(r#"
//!     name = "tiny"
//!     [[node]]
//!     id = 0
//!     kind = "station"
//!     [[node]]
//!     id = 1
//!     kind = "load"
//!     design_power_kw = 100.0
//!     return_setpoint_c = 45.0
//!     [[node]]
//!     id = 2
//!     kind = "junction"
//!     [[node]]
//!     id = 3
//!     kind = "load"
//!     design_power_kw = 50.0
//!     return_setpoint_c = 45.0
//!     [[pipe]]
//!     from = 0
//!     to = 2
//!     length_m = 100.0
//!     diameter_m = 0.1
//!     [[pipe]]
//!     from = 2
//!     to = 1
//!     length_m = 50.0
//!     diameter_m = 0.08
//!     [[pipe]]
//!     from = 2
//!     to = 3
//!     length_m = 300.0
//!     diameter_m = 0.08
//!     [[pipe]]
//!     from = 1
//!     to = 3
//!     length_m = 80.0
//!     diameter_m = 0.05
//! "#).unwrap();
//! let oriented = OrientedGraph::new(&net);
//! assert_eq!(oriented.supply_inlets(NodeId(3)), &[NodeId(1), NodeId(2)]);
//! assert_eq!(oriented.return_inlets(NodeId(2)), &[NodeId(1), NodeId(3)]);
//!
//! let reduced = reduce(&net);
//! let e = |i, j| (NodeId(i), NodeId(j));
//! assert_eq!(reduced.edges(), &[e(0, 1), e(0, 3), e(1, 3)]);
//! assert!(reduced.delayed_edges().is_empty());
//! assert_eq!(reduced.order(), &[NodeId(0), NodeId(1), NodeId(3)]);
//! assert_eq!(reduced.predecessors(NodeId(3)), &[NodeId(0), NodeId(1)]);
//! // 0 -> 2 -> 1 -> 3 is 230 m, shorter than 0 -> 2 -> 3 (400 m).
//! assert_eq!(reduced.distance_m(NodeId(3)), Some(230.0));
//! ```

mod aroma;
mod catalogue;
mod error;
pub mod export;
pub mod generate;
pub mod import;
pub mod limits;
mod network;
mod oriented;
mod reduced;
#[cfg(any(test, feature = "test-support"))]
pub mod test_support;

pub use aroma::{AROMA_TOML, aroma};
pub use error::GraphError;
pub use network::{
    Fluid, Ground, LoadBuilding, LoadSpec, Network, Node, NodeId, NodeKind, Pipe, PipeId, PipeWall,
    Position, Substation,
};
pub use oriented::{Edge, OrientedGraph};
pub use reduced::{ReducedGraph, reduce};
