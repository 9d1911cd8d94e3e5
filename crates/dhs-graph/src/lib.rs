//! `dhs-graph`: the description of a district heating network and the graphs derived from it.
//!
//! This is the bottom layer of the workspace. It knows the network's topology and pipe data,
//! validates a description, and derives what the paper (Boca de Giuli, La Bella, Scattolini)
//! builds on:
//!
//! - the oriented graph G = (N, E): one supply edge per pipe in its declared `from -> to`
//!   direction, both directions for a `bidirectional` pipe; the return network is its mirror;
//! - the inlet sets I_s(i) = { j | (j, i) in E } and I_r(i) = { j | (i, j) in E };
//! - the reduced graph of `eq:reducededge` on the significant nodes (station and loads).
//!
//! The entry type is [`Network`], built from TOML text ([`Network::from_toml_str`], CONTRACT §2)
//! or in code ([`Network::new`]). Library code does no file I/O: callers read the file.
//!
//! ```
//! use dhs_graph::Network;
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
//!     [[pipe]]
//!     from = 0
//!     to = 1
//!     length_m = 100.0
//!     diameter_m = 0.05
//! "#).unwrap();
//! assert_eq!(net.load_ids().len(), 1);
//! ```

mod error;
mod network;

pub use error::GraphError;
pub use network::{Fluid, Ground, LoadSpec, Network, Node, NodeId, NodeKind, Pipe, PipeId};
