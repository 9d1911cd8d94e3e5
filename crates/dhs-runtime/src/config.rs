//! [`RuntimeConfig`]: the runtime TOML (`docs/runtime.md`): the endpoint and its security
//! mode, the tag map (a node id for every measurement the model needs and for the three tags
//! the runtime writes), the sensor checks' ranges and the degraded modes. Unknown fields are
//! errors.

use std::collections::BTreeMap;

use dhs_signals::Signal;
use serde::{Deserialize, Serialize};

use crate::error::{RuntimeError, field_err};
use crate::transport::WriteTags;

/// The outdoor-temperature tag's signal name (the heating curve's input).
pub const T_OUT: &str = "T_out";

/// The largest `checks.setpoint_window_cycles`: a week of 300 s samples.
pub const MAX_SETPOINT_WINDOW: usize = 2016;

/// The runtime TOML.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RuntimeConfig {
    /// The control system's endpoint.
    pub opcua: Endpoint,
    /// Node id of every measurement, by signal name (`T0r`, `q0`, `Ts_<id>`, `P_<id>`,
    /// `T_out`, and any other model output: `Tc_<id>`, `qc_<id>`, `P0`, `P_loss`).
    pub tags: BTreeMap<String, String>,
    /// The tags the runtime writes.
    pub write: WriteTags,
    /// The sensor checks.
    #[serde(default)]
    pub checks: Checks,
    /// The degraded modes.
    pub modes: Modes,
    /// The state file's recency.
    #[serde(default)]
    pub state: StateConfig,
    /// The files a serving process reads and writes (`cargo xtask serve --config` alone);
    /// each optional, the command line's flags override them.
    #[serde(default, skip_serializing_if = "Files::is_empty")]
    pub files: Files,
}

/// The `[files]` table: paths relative to the runtime TOML's directory (the command line
/// resolves them; the library reads no file).
#[derive(Debug, Clone, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Files {
    /// The network description (TOML).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub network: Option<String>,
    /// The scenario TOML.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scenario: Option<String>,
    /// The model directory (`model.json` + `model.safetensors`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    /// The output directory: the state file, the log and the certificates (`pki/`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub out: Option<String>,
    /// The state file (default `<out>/state.json`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state: Option<String>,
    /// The JSON-lines log, appended (default `<out>/log.jsonl`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub log: Option<String>,
}

impl Files {
    /// No file named.
    pub fn is_empty(&self) -> bool {
        *self == Files::default()
    }
}

/// Where the control system is and how the session is secured.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Endpoint {
    /// `opc.tcp://host:port/path`.
    pub endpoint: String,
    /// The message security mode.
    pub security_mode: SecurityMode,
    /// Node id of the control system's clock (a `DateTime` variable): the time the stale
    /// checks and the state's age are measured against, and the cycles' schedule. Default
    /// `i=2258`, the server's `Server_ServerStatus_CurrentTime`.
    #[serde(default = "default_clock")]
    pub clock: String,
    /// Time-out of one request (connect, read, write), s. Default 2.
    #[serde(default = "default_timeout")]
    pub timeout_s: f64,
    /// The first wait before a reconnect after a lost connection, s; doubled after every
    /// failed attempt up to `reconnect_max_s`. Default 1.
    #[serde(default = "default_reconnect_initial")]
    pub reconnect_initial_s: f64,
    /// The longest wait between two reconnect attempts, s. Default 30.
    #[serde(default = "default_reconnect_max")]
    pub reconnect_max_s: f64,
}

fn default_clock() -> String {
    "i=2258".to_string()
}

fn default_timeout() -> f64 {
    2.0
}

fn default_reconnect_initial() -> f64 {
    1.0
}

fn default_reconnect_max() -> f64 {
    30.0
}

/// OPC UA message security modes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SecurityMode {
    /// No signing or encryption (a closed plant network only).
    None,
    /// Signed messages.
    Sign,
    /// Signed and encrypted messages.
    SignAndEncrypt,
}

/// The valid range of one kind of signal and the largest change between two cycles.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Range {
    /// Smallest valid value.
    pub min: f64,
    /// Largest valid value.
    pub max: f64,
    /// Largest valid change from the last good value of the previous cycle (`None`: not
    /// checked).
    #[serde(default)]
    pub max_jump: Option<f64>,
}

/// The sensor checks of every cycle.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Checks {
    /// A value whose source time stamp is older than this, s, is stale. Default 900 (three
    /// cycles of 300 s).
    pub stale_s: f64,
    /// A measured plant output (temperature or flow) that keeps exactly the same value for
    /// this many cycles after the set-point in effect moved by at least `stuck_min_move_k`
    /// is stuck until its value changes (0: not checked); it must exceed the network's
    /// longest transport delay in cycles. Default 6. Demands and the outdoor temperature are
    /// not checked (the source often holds them constant).
    pub stuck_cycles: usize,
    /// Least movement of the set-point that a measured output must answer, K. Default 0.5.
    pub stuck_min_move_k: f64,
    /// A measured temperature (`T0r`, `Ts_<id>`, `Tc_<id>`) more than this above every
    /// set-point in effect over the last `setpoint_window_cycles` samples is refused
    /// (`above_setpoint`): without a heat source in the network no water is warmer than the
    /// station sent it, so such a reading is a sensor's error (a calibration offset, a
    /// frozen value above a lowered set-point), K, >= 0. Default 2.
    pub above_setpoint_k: f64,
    /// The samples whose set-points bound the temperatures, in cycles (0: `above_setpoint`
    /// off); it must exceed the time a set-point takes to pass through the network to the
    /// farthest load and back (transport delay and mixing, longest at low flow). Checked once
    /// this many set-points are known; at most [`MAX_SETPOINT_WINDOW`] (the state file keeps
    /// them). Default 0.
    pub setpoint_window_cycles: usize,
    /// Temperatures (`T0r`, `Ts_<id>`, `Tc_<id>`), °C. Default [0, 150], jump 15 K.
    pub temperature_c: Range,
    /// Flows (`q0`, `qc_<id>`), kg/s. Default [0, 10 000], jump not checked.
    pub flow_kg_s: Range,
    /// Powers (`P_<id>`, `P0`, `P_loss`), kW. Default [0, 1 000 000], jump not checked.
    pub power_kw: Range,
    /// The outdoor temperature, °C. Default [−50, 50], jump 10 K.
    pub t_out_c: Range,
}

impl Default for Checks {
    fn default() -> Checks {
        Checks {
            stale_s: 900.0,
            stuck_cycles: 6,
            stuck_min_move_k: 0.5,
            above_setpoint_k: 2.0,
            setpoint_window_cycles: 0,
            temperature_c: Range { min: 0.0, max: 150.0, max_jump: Some(15.0) },
            flow_kg_s: Range { min: 0.0, max: 10_000.0, max_jump: None },
            power_kw: Range { min: 0.0, max: 1.0e6, max_jump: None },
            t_out_c: Range { min: -50.0, max: 50.0, max_jump: Some(10.0) },
        }
    }
}

/// What the runtime falls back to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FallbackKind {
    /// The scenario's `[heating_curve]` on the `T_out` tag (the fixed set-point while `T_out`
    /// is not good).
    HeatingCurve,
    /// The site's fixed set-point `modes.fallback_t0s_c`.
    Fixed,
}

/// The degraded modes and their hysteresis.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Modes {
    /// Cycles the last good set-point is held after the NMPC's last one, before the fallback.
    /// Default 2.
    #[serde(default = "default_hold")]
    pub hold_cycles: usize,
    /// Consecutive cycles of good data before the NMPC decides again after a data fault.
    /// Default 3.
    #[serde(default = "default_recover")]
    pub recover_cycles: usize,
    /// The fallback.
    pub fallback: FallbackKind,
    /// The site's fixed fallback set-point, °C (also the warm-up's with the fixed fallback,
    /// and the heating curve's stand-in while `T_out` is not good).
    pub fallback_t0s_c: f64,
}

fn default_hold() -> usize {
    2
}

fn default_recover() -> usize {
    3
}

/// When a state file is recent enough to resume from.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct StateConfig {
    /// Largest age of a state file to resume from, s (against the transport's clock).
    /// Default 900.
    pub max_age_s: f64,
}

impl Default for StateConfig {
    fn default() -> StateConfig {
        StateConfig { max_age_s: 900.0 }
    }
}

/// The kind of a measured signal, for its range.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    Temperature,
    Flow,
    Power,
    Outdoor,
}

/// The kind of a measurement tag's signal, `None` for a name that is not one.
pub(crate) fn kind_of(name: &str) -> Option<Kind> {
    if name == T_OUT {
        return Some(Kind::Outdoor);
    }
    Some(match Signal::parse(name)? {
        Signal::T0r | Signal::Ts(_) | Signal::Tc(_) => Kind::Temperature,
        Signal::Q0 | Signal::Qc(_) => Kind::Flow,
        Signal::P(_) | Signal::P0 | Signal::PLoss => Kind::Power,
        Signal::Time | Signal::T0s | Signal::Ptot(_) => return None,
    })
}

impl RuntimeConfig {
    /// Parses and validates the runtime TOML (on its own; [`RuntimeConfig::required_tags`]
    /// checks it against a model).
    pub fn from_toml_str(text: &str) -> Result<RuntimeConfig, RuntimeError> {
        let c: RuntimeConfig = toml::from_str(text).map_err(|e| RuntimeError::Toml {
            line: e.span().map(|s| text[..s.start.min(text.len())].lines().count().max(1)),
            message: e.message().to_string(),
        })?;
        c.validate()?;
        Ok(c)
    }

    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), RuntimeError> {
        if !self.opcua.endpoint.starts_with("opc.tcp://") {
            return Err(field_err("opcua.endpoint", "must start with `opc.tcp://`"));
        }
        let o = &self.opcua;
        for (field, v) in [
            ("opcua.timeout_s", o.timeout_s),
            ("opcua.reconnect_initial_s", o.reconnect_initial_s),
            ("opcua.reconnect_max_s", o.reconnect_max_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(field_err(field, "must be a positive number of seconds"));
            }
        }
        if o.reconnect_max_s < o.reconnect_initial_s {
            return Err(field_err("opcua.reconnect_max_s", "must be >= reconnect_initial_s"));
        }
        if o.clock.trim().is_empty() {
            return Err(field_err("opcua.clock", "empty node id"));
        }
        for (name, node) in &self.tags {
            if kind_of(name).is_none() {
                return Err(field_err(
                    &format!("tags.{name}"),
                    "not a measured signal (T0r, q0, P0, P_loss, Ts_<id>, Tc_<id>, qc_<id>, \
                     P_<id>, T_out)",
                ));
            }
            if node.trim().is_empty() {
                return Err(field_err(&format!("tags.{name}"), "empty node id"));
            }
        }
        for (field, node) in [
            ("write.setpoint", &self.write.setpoint),
            ("write.heartbeat", &self.write.heartbeat),
            ("write.mode", &self.write.mode),
        ] {
            if node.trim().is_empty() {
                return Err(field_err(field, "empty node id"));
            }
        }
        let c = &self.checks;
        if !(c.stale_s.is_finite() && c.stale_s > 0.0) {
            return Err(field_err("checks.stale_s", "must be a positive number of seconds"));
        }
        if !(c.stuck_min_move_k.is_finite() && c.stuck_min_move_k >= 0.0) {
            return Err(field_err("checks.stuck_min_move_k", "must be >= 0"));
        }
        if !(c.above_setpoint_k.is_finite() && c.above_setpoint_k >= 0.0) {
            return Err(field_err("checks.above_setpoint_k", "must be >= 0"));
        }
        if c.setpoint_window_cycles > MAX_SETPOINT_WINDOW {
            return Err(field_err(
                "checks.setpoint_window_cycles",
                format!("must be at most {MAX_SETPOINT_WINDOW}"),
            ));
        }
        for (field, r) in [
            ("checks.temperature_c", c.temperature_c),
            ("checks.flow_kg_s", c.flow_kg_s),
            ("checks.power_kw", c.power_kw),
            ("checks.t_out_c", c.t_out_c),
        ] {
            if !(r.min.is_finite() && r.max.is_finite() && r.min < r.max) {
                return Err(field_err(field, format!("needs finite min < max, got {r:?}")));
            }
            if r.max_jump.is_some_and(|j| !(j.is_finite() && j > 0.0)) {
                return Err(field_err(&format!("{field}.max_jump"), "must be positive"));
            }
        }
        let m = &self.modes;
        if !(m.fallback_t0s_c.is_finite() && (0.0..=200.0).contains(&m.fallback_t0s_c)) {
            return Err(field_err("modes.fallback_t0s_c", "must be in [0, 200] C"));
        }
        if m.recover_cycles == 0 {
            return Err(field_err("modes.recover_cycles", "must be at least 1"));
        }
        let f = &self.files;
        for (field, v) in [
            ("files.network", &f.network),
            ("files.scenario", &f.scenario),
            ("files.model", &f.model),
            ("files.out", &f.out),
            ("files.state", &f.state),
            ("files.log", &f.log),
        ] {
            if v.as_ref().is_some_and(|p| p.trim().is_empty()) {
                return Err(field_err(field, "empty path"));
            }
        }
        if !(self.state.max_age_s.is_finite() && self.state.max_age_s > 0.0) {
            return Err(field_err("state.max_age_s", "must be a positive number of seconds"));
        }
        Ok(())
    }

    /// The measurement tags the NMPC needs, in the order the runtime reads them: every model
    /// output, then the demand `P_<id>` of every load (`load_ids` ascending), then `T_out`
    /// when the fallback is the heating curve. A missing one is an error naming it (a
    /// model/measurement mismatch: the runtime does not start).
    pub fn required_tags(
        &self,
        model_outputs: &[String],
        load_ids: &[u32],
    ) -> Result<Vec<String>, RuntimeError> {
        let mut names: Vec<String> = model_outputs.to_vec();
        names.extend(load_ids.iter().map(|&id| Signal::P(id).to_string()));
        if self.modes.fallback == FallbackKind::HeatingCurve {
            names.push(T_OUT.to_string());
        }
        for n in &names {
            if kind_of(n).is_none() {
                return Err(field_err(
                    "tags",
                    format!("the model's output `{n}` is not measurable"),
                ));
            }
            if !self.tags.contains_key(n) {
                return Err(field_err(
                    &format!("tags.{n}"),
                    "missing: the model (or the heating-curve fallback) needs this measurement",
                ));
            }
        }
        Ok(names)
    }
}
