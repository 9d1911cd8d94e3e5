//! The sensor checks of one tag in one cycle ([`Check`]) and the history they need between
//! cycles (the last value, how long it has not changed), which the state file keeps.

use serde::{Deserialize, Serialize};

use crate::config::{Checks, Kind};
use crate::transport::{Quality, TagValue};

/// The outcome of a tag's checks in a cycle: the first that failed, in this order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Check {
    /// Every check passed.
    Ok,
    /// No reading: the connection failed.
    Connection,
    /// The transport has no value for the tag.
    Missing,
    /// Quality bad.
    Bad,
    /// Quality uncertain.
    Uncertain,
    /// NaN or infinite.
    NotFinite,
    /// Outside the kind's `[min, max]`.
    OutOfRange,
    /// The source time stamp is older than `checks.stale_s`.
    Stale,
    /// Changed by more than the kind's `max_jump` since the previous cycle's value, when that
    /// one passed its checks (a step is refused once, a spike only on its way up).
    Jump,
    /// A temperature more than `checks.above_setpoint_k` above every set-point in effect
    /// over the last `checks.setpoint_window_cycles` samples.
    AboveSetpoint,
    /// Exactly unchanged for `checks.stuck_cycles` cycles after the set-point moved by
    /// `checks.stuck_min_move_k` (and stuck until the value changes).
    Stuck,
}

impl Check {
    /// `ok`, `missing`, `stale`, ... (the log's spelling).
    pub fn name(self) -> &'static str {
        match self {
            Check::Ok => "ok",
            Check::Connection => "connection",
            Check::Missing => "missing",
            Check::Bad => "bad",
            Check::Uncertain => "uncertain",
            Check::NotFinite => "not_finite",
            Check::OutOfRange => "out_of_range",
            Check::Stale => "stale",
            Check::Jump => "jump",
            Check::AboveSetpoint => "above_setpoint",
            Check::Stuck => "stuck",
        }
    }
}

/// What the checks of a tag remember between cycles.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct TagHistory {
    /// The previous cycle's finite value.
    pub last: Option<f64>,
    /// Consecutive cycles the value was exactly the previous one.
    pub unchanged: usize,
    /// Found stuck, until the value changes.
    pub stuck: bool,
    /// The previous cycle's value if it passed every check.
    pub last_ok: Option<f64>,
    /// The set-point in effect when the value last changed, °C.
    pub run_setpoint_c: Option<f64>,
    /// The first cycle since then at which the set-point in effect differed from
    /// `run_setpoint_c` by at least `stuck_min_move_k`.
    pub moved_at: Option<u64>,
}

/// Checks one reading of a tag of kind `kind` in cycle `cycle` at clock time `now_s`;
/// `setpoint_c` is the set-point in effect over the sample the reading ends, `supply_max_c`
/// the largest over the window of `checks.setpoint_window_cycles` (`None`: not yet known).
/// Updates the history.
pub(crate) fn check(
    v: Option<&TagValue>,
    kind: Kind,
    (cycle, now_s): (u64, f64),
    (setpoint_c, supply_max_c): (Option<f64>, Option<f64>),
    cfg: &Checks,
    h: &mut TagHistory,
) -> Check {
    let previous_ok = h.last_ok.take();
    let Some(v) = v else {
        return Check::Missing;
    };
    let x = v.value;
    let previous = h.last;
    if x.is_finite() {
        h.unchanged = if previous == Some(x) { h.unchanged + 1 } else { 0 };
        h.stuck &= h.unchanged > 0;
        h.last = Some(x);
        if h.unchanged == 0 {
            h.run_setpoint_c = setpoint_c;
            h.moved_at = None;
        } else if h.moved_at.is_none()
            && let (Some(a), Some(b)) = (h.run_setpoint_c, setpoint_c)
            && (a - b).abs() >= cfg.stuck_min_move_k
        {
            h.moved_at = Some(cycle);
        }
    }
    match v.quality {
        Quality::Good => {}
        Quality::Bad => return Check::Bad,
        Quality::Uncertain => return Check::Uncertain,
    }
    if !x.is_finite() {
        return Check::NotFinite;
    }
    let range = match kind {
        Kind::Temperature => cfg.temperature_c,
        Kind::Flow => cfg.flow_kg_s,
        Kind::Power => cfg.power_kw,
        Kind::Outdoor => cfg.t_out_c,
    };
    if !(range.min..=range.max).contains(&x) {
        return Check::OutOfRange;
    }
    let age = now_s - v.source_time_s;
    if age.is_nan() || age > cfg.stale_s {
        return Check::Stale;
    }
    if let (Some(j), Some(p)) = (range.max_jump, previous_ok)
        && (x - p).abs() > j
    {
        return Check::Jump;
    }
    if kind == Kind::Temperature && supply_max_c.is_some_and(|m| x > m + cfg.above_setpoint_k) {
        return Check::AboveSetpoint;
    }
    let stuck_kind = matches!(kind, Kind::Temperature | Kind::Flow);
    let n = cfg.stuck_cycles as u64;
    if stuck_kind && n > 0 && h.moved_at.is_some_and(|m| cycle >= m + n) {
        h.stuck = true;
    }
    if h.stuck {
        return Check::Stuck;
    }
    h.last_ok = Some(x);
    Check::Ok
}
