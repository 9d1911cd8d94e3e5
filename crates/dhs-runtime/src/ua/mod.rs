//! The OPC UA transport (feature `opcua`, on `async-opcua` and tokio): [`OpcUaClient`], the
//! runtime's [`crate::Transport`] to a control system's OPC UA server, and [`OpcUaServer`],
//! the [`crate::PlantEmulator`] served over OPC UA with the same tag map, faster than real
//! time, with its faults (`docs/runtime.md`, "OPC UA").
//!
//! Values: every measurement is a `Double` in its signal's unit; the status code's class is
//! the [`crate::Quality`] (good, uncertain, bad), `BadNodeIdUnknown` a missing tag; the
//! source time stamp (or, without one, the server's) is the [`crate::TagValue`]'s time,
//! in seconds since 1970-01-01 UTC like the clock tag's `DateTime`. The runtime writes the
//! set-point as `Double`, the mode code and the heartbeat as `UInt32`, the heartbeat last.

mod client;
mod server;

pub use client::OpcUaClient;
pub use server::{NAMESPACE_URI, OpcUaServer, PlantRecord, ServeOptions};

use opcua::types::{DateTime, NodeId};

/// 100 ns ticks from 1601-01-01 (OPC UA's epoch) to 1970-01-01.
const UNIX_EPOCH_TICKS: i64 = 116_444_736_000_000_000;

/// A `DateTime` as seconds since 1970-01-01 UTC (NaN for the null time).
fn to_unix_s(t: &DateTime) -> f64 {
    if t.is_null() {
        return f64::NAN;
    }
    (t.checked_ticks() - UNIX_EPOCH_TICKS) as f64 * 1e-7
}

/// Seconds since 1970-01-01 UTC as a `DateTime` (to 100 ns).
fn from_unix_s(s: f64) -> DateTime {
    DateTime::from(UNIX_EPOCH_TICKS + (s * 1e7).round() as i64)
}

/// Parses a node id of the tag map (`ns=2;s=Plant.T0r`, `i=2258`).
fn parse_node(field: &str, text: &str) -> Result<NodeId, String> {
    text.parse::<NodeId>().map_err(|_| format!("{field}: `{text}` is not an OPC UA node id"))
}

#[cfg(test)]
mod tests;
