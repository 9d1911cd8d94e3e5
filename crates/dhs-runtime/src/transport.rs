//! [`Transport`]: how the runtime reaches the plant (an OPC UA client, the in-memory
//! [`crate::PlantEmulator`], a user's own), and the values it carries.

use serde::Serialize;

/// The quality of a value as the control system reports it (OPC UA's status code classes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Quality {
    /// Good.
    Good,
    /// Uncertain: refused like bad data.
    Uncertain,
    /// Bad.
    Bad,
}

/// One measured value with its quality and the time the source took it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagValue {
    /// The value, in the unit of its signal (°C, kg/s, kW).
    pub value: f64,
    /// Its quality.
    pub quality: Quality,
    /// Source time stamp, s (the transport's clock, [`Transport::clock_s`]).
    pub source_time_s: f64,
}

/// The mode of the runtime, as written to the mode tag (its code) and logged (its name).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Observing the plant after a clean start (the observer's washout); the fallback
    /// set-point is written.
    Warmup,
    /// The NMPC's set-point.
    Nmpc,
    /// A fault: the last good set-point held (at most `modes.hold_cycles` cycles).
    Hold,
    /// The fallback: the heating curve, or the site's fixed set-point.
    Fallback,
}

impl Mode {
    /// The code written to the mode tag: 0 warm-up, 1 NMPC, 2 hold, 3 fallback.
    pub fn code(self) -> u32 {
        match self {
            Mode::Warmup => 0,
            Mode::Nmpc => 1,
            Mode::Hold => 2,
            Mode::Fallback => 3,
        }
    }

    /// The mode of a code ([`Mode::code`]), `None` for another number.
    pub fn from_code(code: u32) -> Option<Mode> {
        [Mode::Warmup, Mode::Nmpc, Mode::Hold, Mode::Fallback]
            .into_iter()
            .find(|m| m.code() == code)
    }

    /// `warmup`, `nmpc`, `hold` or `fallback`.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Warmup => "warmup",
            Mode::Nmpc => "nmpc",
            Mode::Hold => "hold",
            Mode::Fallback => "fallback",
        }
    }
}

/// What the runtime writes at the end of a cycle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct Command {
    /// The cycle this command belongs to (also the heartbeat's value).
    pub cycle: u64,
    /// The station supply-temperature set-point, °C.
    pub setpoint_c: f64,
    /// The mode.
    pub mode: Mode,
}

/// A transport failure: the cycle goes on without data (or without writing) and the runtime
/// reconnects before its next read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct TransportError(pub String);

/// The runtime's view of the control system.
pub trait Transport {
    /// The control system's clock, s: the time the cycle's stale checks compare source time
    /// stamps with.
    fn clock_s(&mut self) -> f64;

    /// The current value of each node id of `node_ids` (`None`: the tag is missing).
    fn read(&mut self, node_ids: &[String]) -> Result<Vec<Option<TagValue>>, TransportError>;

    /// Writes the set-point, the heartbeat (the cycle number) and the mode code to the tags
    /// `setpoint`, `heartbeat` and `mode`. Writing the same command twice is harmless: a
    /// set-point is a value, and the heartbeat names the cycle.
    fn write(&mut self, tags: &WriteTags, command: &Command) -> Result<(), TransportError>;

    /// Re-establishes a lost connection (the transport's own back-off and time-out).
    fn reconnect(&mut self) -> Result<(), TransportError> {
        Ok(())
    }
}

/// The node ids the runtime writes.
#[derive(Debug, Clone, PartialEq, Eq, serde::Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct WriteTags {
    /// The station supply-temperature set-point, °C.
    pub setpoint: String,
    /// The heartbeat: the cycle number, new every cycle.
    pub heartbeat: String,
    /// The mode code ([`Mode::code`]).
    pub mode: String,
}
