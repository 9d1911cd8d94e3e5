//! `nmpc`: economic NMPC (placeholder doc, replaced below).

mod blocking;
mod condense;
mod config;
mod controller;
mod error;
mod problem;
mod qp;
mod sqp;

#[cfg(test)]
mod tests;

#[cfg(any(test, feature = "test-support"))]
pub mod test_support;

pub use config::{NmpcConfig, SignalMap, SqpSettings};
pub use controller::{Controller, Fallback, SolveReport};
pub use error::NmpcError;
pub use problem::{ObjectiveParts, SolveInput};
pub use sqp::{KktResidual, PhaseTimings, SolveStatus};
