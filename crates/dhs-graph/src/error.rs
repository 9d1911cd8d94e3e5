//! The error type of `dhs-graph`: every way a network description can be wrong.

use crate::NodeId;

/// A network description that cannot be accepted.
///
/// Every variant names the offending entry: a node by its `id`, a pipe by its
/// index among the `[[pipe]]` entries (0-based, in file order) and its end nodes.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GraphError {
    /// The TOML text does not parse, has an unknown field or a value of the wrong type.
    #[error("{message}")]
    Toml {
        /// The parser's message, with line and column.
        message: String,
    },
    /// Two `[[node]]` entries share an id.
    #[error("node {id}: duplicate node id")]
    DuplicateNodeId {
        /// The repeated id.
        id: NodeId,
    },
    /// A node's `kind` is not one of `station`, `load`, `junction`.
    #[error("node {id}: unknown kind `{kind}` (expected station, load or junction)")]
    UnknownKind {
        /// The node.
        id: NodeId,
        /// The kind given.
        kind: String,
    },
    /// No node has `kind = "station"`.
    #[error("network has no station node (exactly one node must have kind = \"station\")")]
    NoStation,
    /// More than one node has `kind = "station"`.
    #[error("node {second}: second station (node {first} is already the station)")]
    MultipleStations {
        /// The first station found (lowest id).
        first: NodeId,
        /// Another station.
        second: NodeId,
    },
    /// A pipe names a node id that no `[[node]]` entry defines.
    #[error("pipe {pipe}: field `{field}` names unknown node {id}")]
    UnknownNode {
        /// Index of the pipe among the `[[pipe]]` entries (0-based).
        pipe: usize,
        /// `"from"` or `"to"`.
        field: &'static str,
        /// The unknown id.
        id: NodeId,
    },
    /// A pipe starts and ends at the same node.
    #[error("pipe {pipe} ({node} -> {node}): a pipe must join two different nodes")]
    SelfLoop {
        /// Index of the pipe (0-based).
        pipe: usize,
        /// The node at both ends.
        node: NodeId,
    },
    /// A node lacks a field it needs (a load's data, the other half of a position).
    #[error("node {id}: needs field `{field}`")]
    MissingField {
        /// The load.
        id: NodeId,
        /// The missing field.
        field: &'static str,
    },
    /// A field was given on a node kind that does not take it.
    #[error("node {id}: field `{field}` is only allowed on loads, not on a {kind}")]
    FieldNotAllowed {
        /// The node.
        id: NodeId,
        /// Its kind (`station` or `junction`).
        kind: &'static str,
        /// The field.
        field: &'static str,
    },
    /// A numeric field is out of its range (non-positive length, NaN, ...).
    #[error("{entry}: field `{field}` = {value:?} is invalid: {expected}")]
    InvalidValue {
        /// The entry, e.g. `node 3`, `pipe 2 (1 -> 3)`, `[fluid]`.
        entry: String,
        /// The field name as in the TOML schema.
        field: &'static str,
        /// The value given.
        value: f64,
        /// What was expected, e.g. `must be > 0`.
        expected: &'static str,
    },
    /// A load names a substation type that does not exist.
    #[error(
        "node {id}: unknown substation `{substation}` (expected return_control, fixed_delta_t or heat_exchanger)"
    )]
    UnknownSubstation {
        /// The load.
        id: NodeId,
        /// The value given.
        substation: String,
    },
    /// A `building_class` that is not a BDEW profile type.
    #[error(
        "node {id}: unknown building_class `{class}` (expected one of EFH, MFH, GHD, GMF, GKO, GBD, GHA, GBH, GGA, GBA, GWA, GGB, GMK, GPD)"
    )]
    UnknownBuildingClass {
        /// The load.
        id: NodeId,
        /// The value given.
        class: String,
    },
    /// A load field that its substation type does not take.
    #[error("node {id}: field `{field}` does not apply to substation = \"{substation}\"")]
    SubstationField {
        /// The load.
        id: NodeId,
        /// The field.
        field: &'static str,
        /// The load's substation type, as in the TOML.
        substation: &'static str,
    },
    /// Two fields that are alternatives to each other were both given.
    #[error("{entry}: give `{field}` or `{other}`, not both")]
    ConflictingFields {
        /// The entry, e.g. `pipe 2 (1 -> 3)`.
        entry: String,
        /// The first field.
        field: &'static str,
        /// The field it excludes.
        other: &'static str,
    },
    /// A load cannot be reached from the station along supply-direction pipes.
    #[error("node {id}: load is not reachable from the station along supply pipes")]
    UnreachableLoad {
        /// The load.
        id: NodeId,
    },
}
