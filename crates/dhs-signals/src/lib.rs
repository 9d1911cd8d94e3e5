//! `dhs-signals`: the names of the signals of a district heating network, as they appear in the
//! time-series CSV (`docs/formats.md` §4) and in `model.json` (`docs/formats.md` §5), in one place.
//!
//! | signal | name | unit |
//! |---|---|---|
//! | [`Signal::Time`] | `time_s` | s |
//! | [`Signal::T0s`] | `T0s` (station supply temperature) | °C |
//! | [`Signal::P`] | `P_<id>` (heat demand of load id) | kW |
//! | [`Signal::Ptot`] | `Ptot_<id>` (sum of the other loads' demands) | kW |
//! | [`Signal::T0r`] | `T0r` (station return temperature) | °C |
//! | [`Signal::Q0`] | `q0` (station mass flow) | kg/s |
//! | [`Signal::P0`] | `P0` (station heat power) | kW |
//! | [`Signal::PLoss`] | `P_loss` (total heat loss to the ground) | kW |
//! | [`Signal::Ts`] | `Ts_<id>` (supply temperature at load id) | °C |
//! | [`Signal::Tc`] | `Tc_<id>` (return temperature of load id) | °C |
//! | [`Signal::Qc`] | `qc_<id>` (mass flow of load id) | kg/s |
//!
//! Load ids are the `u32` of `dhs_graph::NodeId`. A name with an id is the prefix followed
//! by the id in decimal without sign or leading zeros, so formatting and [`Signal::parse`]
//! are inverse to each other. `P_loss` is its own signal, not a demand.
//!
//! The column lists ([`plant_input_columns`], [`plant_output_columns`], [`model_inputs`],
//! [`model_outputs`]) take the load ids of a network and list them ascending.
//!
//! ```
//! use dhs_signals::{Signal, model_outputs};
//!
//! assert_eq!(Signal::Ts(3).to_string(), "Ts_3");
//! assert_eq!(Signal::parse("P_loss"), Some(Signal::PLoss));
//! assert_eq!(Signal::parse("P_12"), Some(Signal::P(12)));
//! assert_eq!("qc_2".parse::<Signal>(), Ok(Signal::Qc(2)));
//! assert_eq!(model_outputs(&[2, 1])[..5], ["T0r", "q0", "Ts_1", "Tc_1", "qc_1"]);
//! ```
//!
//! The exogenous signals that drive a network over a heating season live here too, parsed
//! from text (no file I/O): [`weather`] (the hourly weather CSV, `docs/formats.md` §14),
//! [`ground`] (the ground temperature over the year by Kusuda–Achenbach) and [`demand`] (the
//! heat demand of buildings from the outdoor temperature by the BDEW standard load profiles).

pub mod demand;
pub mod ground;
pub mod history;
pub mod weather;

use std::fmt;
use std::str::FromStr;

/// One named signal of a district heating network (see the crate documentation for names
/// and units).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Signal {
    /// `time_s`: sample time stamp, s.
    Time,
    /// `T0s`: station supply temperature, °C.
    T0s,
    /// `P_<id>`: heat demand of a load, kW.
    P(u32),
    /// `Ptot_<id>`: sum of the demands of every other load, kW.
    Ptot(u32),
    /// `T0r`: station return temperature, °C.
    T0r,
    /// `q0`: station mass flow, kg/s.
    Q0,
    /// `P0`: station heat power, kW.
    P0,
    /// `P_loss`: total heat loss to the ground, kW.
    PLoss,
    /// `Ts_<id>`: supply temperature at a load, °C.
    Ts(u32),
    /// `Tc_<id>`: return temperature of a load, °C.
    Tc(u32),
    /// `qc_<id>`: mass flow of a load, kg/s.
    Qc(u32),
}

/// A name that is not a signal of [`Signal`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "`{name}` is not a signal name (time_s, T0s, P_<id>, Ptot_<id>, T0r, q0, P0, P_loss, Ts_<id>, Tc_<id>, qc_<id>)"
)]
pub struct UnknownSignal {
    /// The name as given.
    pub name: String,
}

/// A load id in canonical decimal: digits only, no leading zero (except `0` itself).
fn parse_id(s: &str) -> Option<u32> {
    let canonical =
        !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit()) && (s == "0" || !s.starts_with('0'));
    if canonical { s.parse().ok() } else { None }
}

impl Signal {
    /// The signal of a name, `None` if it names none (the inverse of `Display`).
    pub fn parse(name: &str) -> Option<Signal> {
        let fixed = match name {
            "time_s" => Some(Signal::Time),
            "T0s" => Some(Signal::T0s),
            "T0r" => Some(Signal::T0r),
            "q0" => Some(Signal::Q0),
            "P0" => Some(Signal::P0),
            "P_loss" => Some(Signal::PLoss),
            _ => None,
        };
        if fixed.is_some() {
            return fixed;
        }
        let (prefix, id) = name.split_once('_')?;
        let id = parse_id(id)?;
        match prefix {
            "P" => Some(Signal::P(id)),
            "Ptot" => Some(Signal::Ptot(id)),
            "Ts" => Some(Signal::Ts(id)),
            "Tc" => Some(Signal::Tc(id)),
            "qc" => Some(Signal::Qc(id)),
            _ => None,
        }
    }

    /// The load id of a per-load signal (`P`, `Ptot`, `Ts`, `Tc`, `qc`), else `None`.
    pub fn load_id(self) -> Option<u32> {
        match self {
            Signal::P(id) | Signal::Ptot(id) | Signal::Ts(id) | Signal::Tc(id) | Signal::Qc(id) => {
                Some(id)
            }
            _ => None,
        }
    }

    /// The load id if `name` is a demand `P_<id>` (not `P_loss`, not `P0`).
    pub fn demand_id(name: &str) -> Option<u32> {
        match Signal::parse(name) {
            Some(Signal::P(id)) => Some(id),
            _ => None,
        }
    }

    /// The outputs of one load: `[Ts_<id>, Tc_<id>, qc_<id>]`.
    pub fn load_outputs(id: u32) -> [Signal; 3] {
        [Signal::Ts(id), Signal::Tc(id), Signal::Qc(id)]
    }
}

impl fmt::Display for Signal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Signal::Time => f.write_str("time_s"),
            Signal::T0s => f.write_str("T0s"),
            Signal::P(id) => write!(f, "P_{id}"),
            Signal::Ptot(id) => write!(f, "Ptot_{id}"),
            Signal::T0r => f.write_str("T0r"),
            Signal::Q0 => f.write_str("q0"),
            Signal::P0 => f.write_str("P0"),
            Signal::PLoss => f.write_str("P_loss"),
            Signal::Ts(id) => write!(f, "Ts_{id}"),
            Signal::Tc(id) => write!(f, "Tc_{id}"),
            Signal::Qc(id) => write!(f, "qc_{id}"),
        }
    }
}

impl FromStr for Signal {
    type Err = UnknownSignal;

    fn from_str(s: &str) -> Result<Signal, UnknownSignal> {
        Signal::parse(s).ok_or_else(|| UnknownSignal { name: s.to_string() })
    }
}

/// The ids ascending, without duplicates.
fn ascending(load_ids: &[u32]) -> Vec<u32> {
    let mut ids = load_ids.to_vec();
    ids.sort_unstable();
    ids.dedup();
    ids
}

fn names(signals: impl IntoIterator<Item = Signal>) -> Vec<String> {
    signals.into_iter().map(|s| s.to_string()).collect()
}

/// The plant's input columns (`docs/formats.md` §4): `time_s, T0s, P_<id>` for each load ascending.
pub fn plant_input_columns(load_ids: &[u32]) -> Vec<String> {
    let ids = ascending(load_ids);
    names([Signal::Time, Signal::T0s].into_iter().chain(ids.iter().map(|&id| Signal::P(id))))
}

/// The columns written by a plant simulation (`docs/formats.md` §4): the input columns, then
/// `T0r, q0, P0, P_loss`, then `Ts_<id>, Tc_<id>, qc_<id>` for each load ascending.
pub fn plant_output_columns(load_ids: &[u32]) -> Vec<String> {
    let ids = ascending(load_ids);
    let mut cols = plant_input_columns(&ids);
    cols.extend(names([Signal::T0r, Signal::Q0, Signal::P0, Signal::PLoss]));
    cols.extend(names(ids.iter().flat_map(|&id| Signal::load_outputs(id))));
    cols
}

/// The model inputs (`docs/formats.md` §5): `T0s, P_<id>` for each load ascending.
pub fn model_inputs(load_ids: &[u32]) -> Vec<String> {
    let ids = ascending(load_ids);
    names(std::iter::once(Signal::T0s).chain(ids.iter().map(|&id| Signal::P(id))))
}

/// The model outputs (`docs/formats.md` §5): `T0r, q0`, then `Ts_<id>, Tc_<id>, qc_<id>` for each load
/// ascending.
pub fn model_outputs(load_ids: &[u32]) -> Vec<String> {
    let ids = ascending(load_ids);
    let mut out = names([Signal::T0r, Signal::Q0]);
    out.extend(names(ids.iter().flat_map(|&id| Signal::load_outputs(id))));
    out
}

/// The load ids of the demand columns `P_<id>` among `columns`, ascending, without duplicates.
pub fn demand_ids<S: AsRef<str>>(columns: &[S]) -> Vec<u32> {
    let ids: Vec<u32> = columns.iter().filter_map(|c| Signal::demand_id(c.as_ref())).collect();
    ascending(&ids)
}

#[cfg(test)]
mod tests;
