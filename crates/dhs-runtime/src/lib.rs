//! The supervisory controller beside a SCADA (`docs/runtime.md`): a [`Runtime`] that, once
//! per sample time, reads every measurement the model needs through a [`Transport`], checks
//! each value (quality, NaN, range, stale time stamp, rate of change, stuck, missing), updates
//! the NMPC's observer with good data only, solves within the deadline
//! `[nmpc.sqp] time_budget_s` (below the sample time), writes the station's supply-temperature
//! set-point with a heartbeat and its mode, and saves its whole state through a
//! [`StateStore`] every cycle, so that a restart continues the day.
//!
//! Modes ([`Mode`]): `warmup` after a clean start (the observer's washout over
//! `prerun.steps` good samples, the fallback set-point written), `nmpc`, `hold` (a fault: the
//! NMPC's last set-point for at most `modes.hold_cycles` cycles) and `fallback` (the heating
//! curve, or the site's fixed set-point). After a data fault the NMPC decides again once the
//! data have been good for `modes.recover_cycles` consecutive cycles; after a failed solve,
//! at the next cycle with good data.
//!
//! The library does no file I/O: the state goes through the injected [`StateStore`]
//! ([`MemoryStore`] here; the command line's store writes a file atomically), the log line
//! is returned ([`CycleRecord::to_json_line`]). [`PlantEmulator`] is the `dhs-sim` plant behind
//! the same tag map, an in-memory [`Transport`] with fault injection; [`http`] serves
//! `/health` and `/metrics` on `std::net`. With the feature `opcua`, [`OpcUaClient`] is the
//! OPC UA transport and [`OpcUaServer`] serves the emulator over OPC UA.

mod checks;
mod config;
mod emulator;
mod error;
pub mod http;
mod runtime;
mod transport;
#[cfg(feature = "opcua")]
mod ua;

#[cfg(test)]
mod tests;

pub use checks::Check;
pub use config::{
    Checks, Endpoint, FallbackKind, Files, MAX_SETPOINT_WINDOW, Modes, Range, RuntimeConfig,
    SecurityMode, StateConfig, T_OUT,
};
pub use emulator::{FaultFile, FaultKind, FaultSpec, PlantEmulator, PlantSample};
pub use error::RuntimeError;
pub use runtime::{
    CycleRecord, Health, MemoryStore, Runtime, RuntimeState, STATE_FORMAT, Start, StateStore,
};
pub use transport::{Command, Mode, Quality, TagValue, Transport, TransportError, WriteTags};
#[cfg(feature = "opcua")]
pub use ua::{NAMESPACE_URI, OpcUaClient, OpcUaServer, PlantRecord, ServeOptions};
