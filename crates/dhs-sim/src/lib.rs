//! `dhs-sim`: the thermo-hydraulic plant simulator of a district heating network and the
//! multilevel pseudo-random (MPRBS) identification data set.
//!
//! DOC-PLACEHOLDER

mod config;
mod dataset;
mod error;
mod hydraulics;
mod mprbs;
mod sim;
pub mod workload;

pub use config::SimConfig;
pub use dataset::{Dataset, generate_mprbs, input_columns, output_columns, simulate_table};
pub use error::SimError;
pub use hydraulics::HydraulicStatus;
pub use mprbs::{MprbsConfig, MprbsGenerator, Multilevel};
pub use sim::{Outputs, Simulator, Snapshot};

#[cfg(test)]
mod tests;
