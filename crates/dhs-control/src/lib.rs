//! `dhs-control`: closed-loop days of a district heating plant (the paper's "Control results",
//! `sec:results`): the `dhs-sim` plant, an identified model, a state observer and the economic
//! NMPC of `nmpc` (or the rule-based policy), with the day's indexes computed on the plant.
//!
//! It sits above `dhs-sim`, `nmpc` and `pi-rnn`: the controller never sees the simulator; this
//! crate wires them. Like every library crate of the workspace it does no file I/O: scenarios
//! and day profiles are parsed from text, models loaded from bytes, and results returned as
//! values ([`DaySummary`], [`trajectory_csv`]) for the caller to write.
//!
//! # Entry points
//!
//! - [`Scenario::from_toml_str`]: a scenario TOML (`configs/control/aroma_day.toml`), validated.
//! - [`DayProfile::from_csv_str`]: the day's hourly price and per-load demand fractions, one
//!   value per sample.
//! - [`ControlModel`]: a model in physical units with its signal names
//!   ([`ControlModel::from_model_files`] for a model directory's two files).
//! - [`run_day`]: the pre-run and the test day, one typed [`StepRecord`] per sample, the
//!   [`DayMetrics`] and the model's prediction error along the applied trajectory.
//! - [`StepPolicy`]: a supervisory policy driven one sample at a time (`decide` with the
//!   forecasts over its horizon, `observe` with the measurements), implemented by the rule
//!   ([`RulePolicy`]), the NMPC with its observer and back-off ([`NmpcController`], whose
//!   whole state is a serialisable [`ControllerState`]) and by a user's own policy;
//!   [`run_day_with`] runs a day with any of them, and [`run_day`] is that loop for the
//!   built-in [`Policy`].
//! - [`forecaster`]: the day-ahead demand forecaster fitted on an hourly history
//!   ([`forecaster::DayAheadForecaster`], [`forecaster::backtest`]) and its forecasts over
//!   the NMPC's horizon ([`forecaster::ModelDemandForecast`]).
//! - [`DaySummary::new`] and [`trajectory_csv`]: the `summary.json` and `trajectory.csv` of
//!   `docs/formats.md` §6.
//!
//! # Example
//!
//! `examples/quickstart.rs` goes from `configs/aroma.toml` to a closed-loop NMPC on the plant:
//! a short MPRBS data set, a small PI-GRU identified on it, a few hours of control.
//!
//! ```
//! use dhs_control::{DayProfile, Policy, Scenario, run_day};
//!
//! let net = dhs_graph::Network::from_toml_str(r#"
//!     name = "one-load"
//!     [[node]]
//!     id = 0
//!     kind = "station"
//!     [[node]]
//!     id = 1
//!     kind = "load"
//!     design_power_kw = 100.0
//!     return_setpoint_c = 45.0
//!     [[pipe]]
//!     from = 0
//!     to = 1
//!     length_m = 300.0
//!     diameter_m = 0.08
//! "#).unwrap();
//! let sc = Scenario::from_toml_str(r#"
//!     day = "day.csv"
//!     steps = 12
//!     tau_s = 300.0
//!     seed = 1
//!     [prerun]
//!     steps = 12
//!     t0s_c = 75.0
//!     [forecast]
//!     kind = "perfect"
//!     [observer]
//!     kind = "open_loop"
//!     [rule]
//!     t0s_c = 75.0
//!     [nmpc]
//!     horizon_steps = 12
//!     block_steps = 3
//!     day_first_step = 4
//!     day_last_step = 8
//!     steps_per_day = 12
//! "#)?;
//! let day = DayProfile::new(vec![50.0; 12], vec![70.0; 12], 1)?;
//! let run = run_day(&net, &sc, &day, Policy::Rule, &mut |_, _| {})?;
//! // The plant conserves energy: heat = delivered + ground loss + change of stored heat.
//! assert!(run.metrics.energy_residual_mwh.abs() < 1e-9);
//! assert!(run.records.iter().all(|r| r.t0s_c == 75.0));
//! # Ok::<(), dhs_control::ControlError>(())
//! ```

mod error;
mod excitation;
mod forecast;
pub mod forecaster;
mod heating_curve;
mod margins;
pub mod metrics;
mod noise;
mod prediction;
mod profile;
mod runner;
mod scenario;
mod step;
mod summary;
mod wiring;

#[cfg(test)]
mod tests;

pub use error::ControlError;
pub use excitation::{PrbsConfig, PrbsExcitation};
pub use forecast::DemandForecast;
pub use heating_curve::{
    HeatingCurve, HeatingCurveConfig, MAX_SHIFT_K, Tuning, TuningTarget, TuningTrial, tune_shift,
};
pub use margins::{MarginSummary, ts_margins};
pub use metrics::{DayMetrics, MetricParams, StepSample, day_metrics};
pub use prediction::{
    HorizonError, PredictionError, PredictionLog, PredictionSummary, REPORTED_STEPS,
    prediction_error,
};
pub use profile::{DayProfile, T_GROUND_RANGE_C, T_OUT_RANGE_C};
pub use runner::{
    ControlModel, DayRun, Policy, StepRecord, StepStatus, run_day, run_day_with, ts_backoff,
};
pub use scenario::{
    Backoff, ForecastConfig, ForecastKind, MeasurementNoise, ObserverConfig, ObserverKind, Prerun,
    RuleConfig, Scenario, days_between, month_day,
};
pub use step::{
    ControllerState, Decision, NmpcController, Observation, RulePolicy, StepInput, StepPolicy,
};
pub use summary::{CostSplit, DayRow, DaySummary, trajectory_csv};
pub use wiring::ModelWiring;
