//! The error type of `dhs-sim`: invalid configurations and invalid plant inputs.

use dhs_graph::NodeId;

/// Why a simulator could not be built or a step could not be taken.
///
/// Outcomes such as "the loop Newton solver hit its iteration limit" are not errors: they are
/// reported in [`crate::Outputs::hydraulic_status`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// A configuration field is out of its range.
    #[error("config field `{field}` = {value:?} is invalid: {expected}")]
    InvalidConfig {
        /// The field name (as in the TOML schema).
        field: &'static str,
        /// The value given.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// `input_interpolation = "linear"` where the inputs come one sample at a time and are
    /// held (the MPRBS generator, the closed loop).
    #[error(
        "`input_interpolation = \"linear\"` is not supported by {context}: its inputs are held over every sample"
    )]
    HeldInputsOnly {
        /// What holds its inputs.
        context: &'static str,
    },
    /// The network has no load, so there is nothing to simulate.
    #[error("network has no load")]
    NoLoads,
    /// The number of demands given differs from the number of loads.
    #[error("expected {expected} load demands (one per load, ascending id), got {got}")]
    DemandCount {
        /// Number of loads of the network.
        expected: usize,
        /// Number of demands given.
        got: usize,
    },
    /// A load demand is NaN, infinite, negative or above `limits::MAX_DEMAND_KW`.
    #[error("demand of load {load} = {value:?} kW is invalid: must be in [0, 1e7] kW")]
    InvalidDemand {
        /// The load.
        load: NodeId,
        /// The value given.
        value: f64,
    },
    /// The supply temperature is not a water temperature (`dhs_graph::limits`).
    #[error(
        "supply temperature T0s = {value:?} C is invalid: must be a water temperature in [0, 200] C"
    )]
    InvalidSupplyTemperature {
        /// The value given.
        value: f64,
    },
    /// A ground temperature is outside `dhs_graph::limits::GROUND_C`.
    #[error("ground temperature {value:?} C is invalid: must be in [-50, 60] C")]
    InvalidGroundTemperature {
        /// The value given.
        value: f64,
    },
    /// A sample duration is not positive and finite.
    #[error("sample duration {value} s is invalid: must be finite and > 0")]
    InvalidDuration {
        /// The value given.
        value: f64,
    },
    /// The time of an input row is not larger than the previous row's.
    #[error("row {row}: time_s is not larger than the previous row's")]
    NonIncreasingTime {
        /// The row (0-based data row).
        row: usize,
    },
    /// An input row is invalid.
    #[error("row {row}: {source}")]
    Row {
        /// The row (0-based data row).
        row: usize,
        /// What is wrong with it.
        source: Box<SimError>,
    },
    /// A load's parameters do not give a working substation with this configuration.
    #[error("load {load}: {reason}")]
    InvalidLoad {
        /// The load.
        load: NodeId,
        /// What is wrong.
        reason: String,
    },
    /// A size that determines memory or time is above its limit (`dhs_sim::limits`).
    #[error("{what}: {needed:.4e} needed, the limit is {limit:.4e} ({hint})")]
    TooLarge {
        /// What is counted.
        what: &'static str,
        /// How many the input would need.
        needed: f64,
        /// The limit.
        limit: f64,
        /// How the count arises and what lowers it.
        hint: &'static str,
    },
    /// A snapshot does not belong to this simulator (different sizes).
    #[error("snapshot does not match this simulator ({what})")]
    SnapshotMismatch {
        /// Which part differs.
        what: &'static str,
    },
}
