//! [`Scenario`]: a closed-loop day as configured in a scenario TOML (for instance
//! `configs/control/aroma_day.toml`, documented in `docs/formats.md`), parsed from text.
//!
//! The `[nmpc]` table holds [`nmpc::NmpcConfig`]'s fields and, beside them, the paper's
//! day/night schedule of the load supply-temperature lower bound ([`nmpc::DayNightBound`]:
//! `ts_min_day_c`, `ts_min_night_c`, `day_first_step`, `day_last_step`, `steps_per_day`).
//! The controller takes that bound as an input of every solve; the scenario owns the clock.

use dhs_sim::SimConfig;
use nmpc::{AdaptiveConfig, DayNightBound, DisturbanceConfig, EkfConfig, NmpcConfig};
use serde::{Deserialize, Serialize};

use crate::error::{ControlError, field_err};
use crate::forecaster::{MAX_HORIZON_H, MIN_FIT_HOURS, WeatherErrorModel};
use crate::heating_curve::HeatingCurveConfig;

/// A closed-loop scenario: the day, the pre-run, the forecast, the observer, both policies and
/// the plant's numerical parameters. Build it with [`Scenario::from_toml_str`] or in code
/// (then call [`Scenario::validate`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Path of the day profile CSV as written in the file (relative to the scenario file; the
    /// caller reads it).
    pub day: String,
    /// Closed-loop samples of the test day.
    pub steps: usize,
    /// Calendar day (`MM-DD`) of the profile's first day, for `control --start`; `None` when
    /// the profile is not tied to dates.
    pub start: Option<String>,
    /// Day of the profile the test starts on (0: its first); the pre-run runs over the
    /// samples before it.
    pub first_day: usize,
    /// Sample time, s (plant, model and controller).
    pub tau_s: f64,
    /// Seed of every random choice (the forecast error, the measurement noise).
    pub seed: u64,
    /// The rule-based operation before the test day.
    pub prerun: Prerun,
    /// Demand forecast handed to the NMPC.
    pub forecast: ForecastConfig,
    /// State observer of the NMPC.
    pub observer: ObserverConfig,
    /// Tightening of the NMPC's bounds (none by default).
    pub backoff: Backoff,
    /// Noise on the plant's measured outputs handed to the observer (none by default).
    pub noise: MeasurementNoise,
    /// The rule-based policy.
    pub rule: RuleConfig,
    /// The heating-curve policy (`[heating_curve]`, optional).
    pub heating_curve: Option<HeatingCurveConfig>,
    /// The NMPC problem and solver.
    pub nmpc: NmpcConfig,
    /// Schedule of the lower bound of every load supply temperature, per sample of the day; the
    /// NMPC gets it over its horizon and the plant's violation is measured against it.
    pub ts_min: DayNightBound,
    /// Plant simulator parameters (defaults: [`SimConfig::default`]).
    pub sim: SimConfig,
}

/// The pre-run: rule-based operation before the test day.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Prerun {
    /// Samples of the pre-run (0: the test day starts from the steady state of its first
    /// sample).
    pub steps: usize,
    /// Constant T0s of the pre-run, °C.
    pub t0s_c: f64,
}

/// Kind of demand forecast.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ForecastKind {
    /// The true demands.
    Perfect,
    /// True demand times `1 + e`, `e ~ N(0, relative_std²)`, drawn independently for every
    /// solve, horizon step and load.
    Multiplicative,
    /// The day-ahead forecaster ([`crate::forecaster`]) fitted on the profile's first
    /// `fit_days` days, driven by the profile's outdoor temperature plus the seeded
    /// weather-forecast error ([`crate::forecaster::ModelDemandForecast`]).
    Model,
}

/// The demand forecast. The fields after `relative_std` belong to `kind = "model"` and are
/// errors with the other kinds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForecastConfig {
    /// Perfect, multiplicative error or the forecaster.
    pub kind: ForecastKind,
    /// Standard deviation of the relative error (multiplicative only), in [0, 1).
    #[serde(default)]
    pub relative_std: f64,
    /// The forecaster's history: the profile's days `0 .. fit_days` (hourly means of its
    /// demands and its `T_out`), at least 21 (the forecaster's week of warm-up and two weeks); required with `kind = "model"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fit_days: Option<usize>,
    /// Calendar year of the profile's first day (the scenario's `start` gives month and day):
    /// the forecaster's weekdays and public holidays; required with `kind = "model"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub year: Option<i32>,
    /// Seed of the weather-forecast error (default: the scenario's `seed`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weather_seed: Option<u64>,
    /// The weather-forecast error model (default: [`WeatherErrorModel::default`], σ 0.5 K at
    /// 1 h to 1.8 K at 24 h, correlation 0.9 between leads).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weather_error: Option<WeatherErrorModel>,
    /// Hours ahead the forecaster forecasts (default 24; samples beyond take its last lead).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub horizon_h: Option<usize>,
    /// German public holidays take the Sunday's hours (default true).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub holidays: Option<bool>,
}

impl ForecastConfig {
    /// The true demands.
    pub fn perfect() -> ForecastConfig {
        ForecastConfig::multiplicative(0.0).with_kind(ForecastKind::Perfect)
    }

    /// The true demands times `1 + e`, `e ~ N(0, relative_std²)`.
    pub fn multiplicative(relative_std: f64) -> ForecastConfig {
        ForecastConfig {
            kind: ForecastKind::Multiplicative,
            relative_std,
            fit_days: None,
            year: None,
            weather_seed: None,
            weather_error: None,
            horizon_h: None,
            holidays: None,
        }
    }

    fn with_kind(self, kind: ForecastKind) -> ForecastConfig {
        ForecastConfig { kind, ..self }
    }

    /// The forecaster fitted on the profile's first `fit_days` days, whose first day is in
    /// `year`, with the default weather error, horizon and holidays.
    pub fn model(fit_days: usize, year: i32) -> ForecastConfig {
        ForecastConfig {
            fit_days: Some(fit_days),
            year: Some(year),
            ..ForecastConfig::perfect().with_kind(ForecastKind::Model)
        }
    }

    /// The forecaster's horizon, hours.
    pub fn model_horizon_h(&self) -> usize {
        self.horizon_h.unwrap_or(DEFAULT_FORECAST_HORIZON_H)
    }

    /// The weather-forecast error model.
    pub fn model_weather_error(&self) -> WeatherErrorModel {
        self.weather_error.unwrap_or_default()
    }

    fn validate(&self, start: Option<&str>) -> Result<(), ControlError> {
        if !(self.relative_std.is_finite() && (0.0..1.0).contains(&self.relative_std)) {
            return Err(field_err(
                "forecast.relative_std",
                format!("must be in [0, 1), got {}", self.relative_std),
            ));
        }
        let model_fields = [
            ("fit_days", self.fit_days.is_some()),
            ("year", self.year.is_some()),
            ("weather_seed", self.weather_seed.is_some()),
            ("weather_error", self.weather_error.is_some()),
            ("horizon_h", self.horizon_h.is_some()),
            ("holidays", self.holidays.is_some()),
        ];
        if self.kind != ForecastKind::Model {
            if let Some((name, _)) = model_fields.iter().find(|(_, set)| *set) {
                return Err(field_err(
                    format!("forecast.{name}"),
                    "only with `kind = \"model\"` (the forecaster)",
                ));
            }
            return Ok(());
        }
        if self.relative_std != 0.0 {
            return Err(field_err(
                "forecast.relative_std",
                "only with `kind = \"multiplicative\"`; the forecaster's error is its own",
            ));
        }
        match self.fit_days {
            None => return Err(field_err("forecast.fit_days", "required with `kind = \"model\"`")),
            Some(d) if d < MIN_FIT_DAYS => {
                return Err(field_err(
                    "forecast.fit_days",
                    format!("{d}: the forecaster needs at least {MIN_FIT_DAYS} days"),
                ));
            }
            Some(_) => {}
        }
        match self.year {
            None => return Err(field_err("forecast.year", "required with `kind = \"model\"`")),
            Some(y) if !(1900..=2200).contains(&y) => {
                return Err(field_err("forecast.year", format!("{y}: must be in 1900..=2200")));
            }
            Some(_) => {}
        }
        if start.is_none() {
            return Err(field_err(
                "start",
                "required with `forecast.kind = \"model\"`: the calendar day of the profile's \
                 first day",
            ));
        }
        let h = self.model_horizon_h();
        if !(1..=MAX_HORIZON_H).contains(&h) {
            return Err(field_err(
                "forecast.horizon_h",
                format!("{h}: must be in [1, {MAX_HORIZON_H}]"),
            ));
        }
        self.model_weather_error()
            .validate()
            .map_err(|e| field_err("forecast.weather_error", e.to_string()))
    }
}

/// Default horizon of the forecaster in the closed loop, hours.
pub(crate) const DEFAULT_FORECAST_HORIZON_H: usize = 24;
/// Fewest days the forecaster of `kind = "model"` is fitted on (the forecaster's
/// `MIN_FIT_HOURS` rounded up to days).
pub(crate) const MIN_FIT_DAYS: usize = MIN_FIT_HOURS.div_ceil(24);

/// Kind of state observer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObserverKind {
    /// The model driven by the applied inputs (the paper's).
    OpenLoop,
    /// Extended Kalman filter on the outputs measured on the plant.
    Ekf,
    /// Offset-free: the open-loop model state and one integrating disturbance per measured
    /// output ([`nmpc::Observer::offset_free`]); the NMPC predicts with the disturbances.
    OffsetFree,
    /// Offset-free with an EKF on the model state and the disturbances
    /// ([`nmpc::Observer::offset_free_ekf`]).
    EkfOffsetFree,
}

impl ObserverKind {
    /// The TOML spelling: `open_loop`, `ekf`, `offset_free`, `ekf_offset_free`.
    pub fn name(self) -> &'static str {
        match self {
            ObserverKind::OpenLoop => "open_loop",
            ObserverKind::Ekf => "ekf",
            ObserverKind::OffsetFree => "offset_free",
            ObserverKind::EkfOffsetFree => "ekf_offset_free",
        }
    }
}

/// The observer and its noise levels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObserverConfig {
    /// Which observer.
    pub kind: ObserverKind,
    /// Noise levels of the EKF (measurement noise relative to each output's training std).
    pub ekf: EkfConfig,
    /// Output disturbances of the offset-free observers; their measurement noise is the
    /// EKF's (`ekf.measurement_std`).
    pub disturbance: DisturbanceConfig,
}

/// Tightening of the NMPC's lower bound of the load supply temperatures: the controller
/// gets `Ts_min(k) + b_i` for load i, the plant's violation is measured against `Ts_min(k)`.
/// A margin for the model's prediction error that the observer does not remove:
/// `b_i = ts_min_k + max(0, Q_p,i)` with `Q_p,i` the p-quantile (`model_quantile`) of the
/// model's recorded validation error for `Ts_i` ([`crate::ts_backoff`]), or `ts_min_k` alone.
/// With `adaptive`, `ts_min_k` plus a margin per load and lead bin of the horizon that adapts
/// online to the prediction errors the closed loop observes ([`nmpc::TsMargins`],
/// [`crate::ts_margins`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Backoff {
    /// Added to the lower bound of every load supply temperature, K (>= 0).
    pub ts_min_k: f64,
    /// Level p of the quantile of the model's validation error added per load (one of the
    /// levels `model.json` records, `pi_rnn::QUANTILE_LEVELS`); absent: none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model_quantile: Option<f64>,
    /// Adaptive margins (`adaptive = { level = 0.95, ... }`, every key optional): each starts
    /// at the model's validation-error quantile at the recorded level nearest `level` (or at
    /// `initial_k` when the model records none) and tracks the `level` quantile of the
    /// closed loop's own prediction errors; absent: none. Not with `model_quantile`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub adaptive: Option<AdaptiveConfig>,
}

/// Gaussian noise on the plant's outputs as the observer measures them (the demands are
/// measured exactly, and the day's indexes use the plant's true values), drawn for every
/// sample and output from a stream seeded by the scenario's seed.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MeasurementNoise {
    /// Std of the temperatures (T0r, Ts, Tc), K.
    pub temperature_std_k: f64,
    /// Std of the mass flows (q0, qc), kg/s.
    pub flow_std_kg_s: f64,
    /// Std of the powers (P0, P_loss), kW (only for models that output them).
    pub power_std_kw: f64,
}

impl MeasurementNoise {
    /// Whether every std is zero.
    pub fn is_zero(&self) -> bool {
        self.temperature_std_k == 0.0 && self.flow_std_kg_s == 0.0 && self.power_std_kw == 0.0
    }
}

/// The rule-based policy.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RuleConfig {
    /// Constant station supply temperature, °C.
    pub t0s_c: f64,
}

/// The TOML form of [`Scenario`].
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    day: String,
    steps: usize,
    #[serde(default)]
    start: Option<String>,
    #[serde(default)]
    first_day: usize,
    tau_s: f64,
    seed: u64,
    prerun: Prerun,
    forecast: ForecastConfig,
    observer: ObserverFile,
    #[serde(default)]
    backoff: Backoff,
    #[serde(default)]
    noise: MeasurementNoise,
    rule: RuleConfig,
    #[serde(default)]
    heating_curve: Option<HeatingCurveConfig>,
    nmpc: toml::Table,
    #[serde(default)]
    sim: SimConfig,
}

/// The TOML form of [`ObserverConfig`] (flat `ekf_*` and `disturbance_*` keys).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ObserverFile {
    kind: ObserverKind,
    #[serde(default)]
    ekf_measurement_std: Option<f64>,
    #[serde(default)]
    ekf_process_std: Option<f64>,
    #[serde(default)]
    ekf_initial_std: Option<f64>,
    #[serde(default)]
    disturbance_std: Option<f64>,
    #[serde(default)]
    disturbance_initial_std: Option<f64>,
}

/// The keys of `[nmpc]` that belong to the day/night bound, not to the controller.
const BOUND_KEYS: [&str; 5] =
    ["ts_min_day_c", "ts_min_night_c", "day_first_step", "day_last_step", "steps_per_day"];

impl Scenario {
    /// Parses and validates a scenario; errors name the line (syntax, unknown fields) or the
    /// field (ranges).
    pub fn from_toml_str(text: &str) -> Result<Scenario, ControlError> {
        let file: ScenarioFile = toml::from_str(text).map_err(|e| toml_err(text, &e))?;
        let mut nmpc_table = file.nmpc;
        let mut bound_table = toml::Table::new();
        for key in BOUND_KEYS {
            if let Some(v) = nmpc_table.remove(key) {
                bound_table.insert(key.to_string(), v);
            }
        }
        let nmpc: NmpcConfig = toml::Value::Table(nmpc_table)
            .try_into()
            .map_err(|e: toml::de::Error| field_err("nmpc", e.message().to_string()))?;
        let ts_min: DayNightBound = toml::Value::Table(bound_table)
            .try_into()
            .map_err(|e: toml::de::Error| field_err("nmpc", e.message().to_string()))?;
        let d = EkfConfig::default();
        let dd = DisturbanceConfig::default();
        let o = file.observer;
        let sc = Scenario {
            day: file.day,
            steps: file.steps,
            start: file.start,
            first_day: file.first_day,
            tau_s: file.tau_s,
            seed: file.seed,
            prerun: file.prerun,
            forecast: file.forecast,
            observer: ObserverConfig {
                kind: o.kind,
                ekf: EkfConfig {
                    measurement_std: o.ekf_measurement_std.unwrap_or(d.measurement_std),
                    process_std: o.ekf_process_std.unwrap_or(d.process_std),
                    initial_std: o.ekf_initial_std.unwrap_or(d.initial_std),
                },
                disturbance: DisturbanceConfig {
                    disturbance_std: o.disturbance_std.unwrap_or(dd.disturbance_std),
                    initial_std: o.disturbance_initial_std.unwrap_or(dd.initial_std),
                },
            },
            backoff: file.backoff,
            noise: file.noise,
            rule: file.rule,
            heating_curve: file.heating_curve,
            nmpc,
            ts_min,
            sim: file.sim,
        };
        sc.validate()?;
        Ok(sc)
    }

    /// Range and consistency checks of every field; the error names the first offending one.
    pub fn validate(&self) -> Result<(), ControlError> {
        if self.steps == 0 {
            return Err(field_err("steps", "must be >= 1"));
        }
        // Sizes that set memory and time (`docs/formats.md` §8): every step records a plant
        // row and, for the NMPC, solves an OCP.
        for (field, n) in [("steps", self.steps), ("prerun.steps", self.prerun.steps)] {
            if n > MAX_STEPS {
                return Err(field_err(
                    field,
                    format!("{n} samples is above the limit {MAX_STEPS} (one plant step each)"),
                ));
            }
        }
        let water = |field: &'static str, t: f64| {
            if dhs_graph::limits::is_water_temperature(t) {
                Ok(())
            } else {
                Err(field_err(field, format!("{t} C: must be a water temperature in [0, 200] C")))
            }
        };
        if let Some(d) = &self.start {
            month_day(d).ok_or_else(|| {
                field_err("start", format!("{d:?}: expected a calendar day MM-DD, e.g. \"10-01\""))
            })?;
        }
        if self.first_day > MAX_STEPS {
            return Err(field_err("first_day", format!("{} is above {MAX_STEPS}", self.first_day)));
        }
        water("prerun.t0s_c", self.prerun.t0s_c)?;
        water("rule.t0s_c", self.rule.t0s_c)?;
        if let Some(h) = &self.heating_curve {
            h.validate()?;
        }
        if !(self.tau_s.is_finite() && self.tau_s > 0.0) {
            return Err(field_err("tau_s", format!("must be finite and > 0, got {}", self.tau_s)));
        }
        let per_hour = 3600.0 / self.tau_s;
        if (per_hour - per_hour.round()).abs() > 1e-9 || per_hour < 1.0 {
            return Err(field_err("tau_s", format!("must divide an hour, got {}", self.tau_s)));
        }
        if self.nmpc.tau_s != self.tau_s {
            return Err(field_err(
                "nmpc.tau_s",
                format!("{} differs from `tau_s` = {}", self.nmpc.tau_s, self.tau_s),
            ));
        }
        if self.sim.tau_s != self.tau_s {
            return Err(field_err(
                "sim.tau_s",
                format!("{} differs from `tau_s` = {}", self.sim.tau_s, self.tau_s),
            ));
        }
        self.nmpc.validate().map_err(|e| nested("nmpc", e))?;
        self.ts_min.validate(self.nmpc.ts_max_c).map_err(|e| nested("nmpc", e))?;
        self.sim.validate().map_err(|e| field_err("sim", e.to_string()))?;
        if !self.sim.input_interpolation.is_hold() {
            return Err(field_err(
                "sim.input_interpolation",
                "must be `hold`: the closed loop holds T0s and the demands over every sample",
            ));
        }
        self.forecast.validate(self.start.as_deref())?;
        self.observer.ekf.validate().map_err(|e| match e {
            nmpc::NmpcError::InvalidConfig { field, reason } => {
                field_err(format!("observer.ekf_{field}"), reason)
            }
            other => field_err("observer", other.to_string()),
        })?;
        self.observer.disturbance.validate().map_err(|e| match e {
            nmpc::NmpcError::InvalidConfig { field: "disturbance_std", reason } => {
                field_err("observer.disturbance_std", reason)
            }
            nmpc::NmpcError::InvalidConfig { field, reason } => {
                field_err(format!("observer.disturbance_{field}"), reason)
            }
            other => field_err("observer", other.to_string()),
        })?;
        let b = self.backoff.ts_min_k;
        if !(b.is_finite() && (0.0..=MAX_BACKOFF_K).contains(&b)) {
            return Err(field_err("backoff.ts_min_k", format!("must be in [0, 50] K, got {b}")));
        }
        if let Some(p) = self.backoff.model_quantile
            && !(p > 0.0 && p < 1.0)
        {
            return Err(field_err("backoff.model_quantile", format!("must be in (0, 1), got {p}")));
        }
        if let Some(a) = &self.backoff.adaptive {
            if self.backoff.model_quantile.is_some() {
                return Err(field_err(
                    "backoff.model_quantile",
                    "not with `backoff.adaptive`, whose margins start from the model's quantile \
                     at the level nearest `adaptive.level`",
                ));
            }
            a.validate().map_err(|e| nested("backoff.adaptive", e))?;
        }
        let n = &self.noise;
        for (field, v, max, unit) in [
            ("noise.temperature_std_k", n.temperature_std_k, 10.0, "K"),
            ("noise.flow_std_kg_s", n.flow_std_kg_s, 10.0, "kg/s"),
            ("noise.power_std_kw", n.power_std_kw, 1000.0, "kW"),
        ] {
            if !(v.is_finite() && (0.0..=max).contains(&v)) {
                return Err(field_err(field, format!("must be in [0, {max}] {unit}, got {v}")));
            }
        }
        Ok(())
    }

    /// Samples per hour (the day profile's hours are held this many samples).
    pub fn steps_per_hour(&self) -> usize {
        (3600.0 / self.tau_s).round() as usize
    }
}

/// Days of each month of the 365-day calendar the profiles of `cargo xtask demand` follow.
const MONTH_DAYS: [usize; 12] = [31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31];

/// The day of the year (0-based, 365-day calendar) of `MM-DD`; `None` when it is no such day.
pub fn month_day(text: &str) -> Option<usize> {
    let (m, d) = text.split_once('-')?;
    if m.len() != 2 || d.len() != 2 {
        return None;
    }
    let (m, d): (usize, usize) = (m.parse().ok()?, d.parse().ok()?);
    if !(1..=12).contains(&m) || d == 0 || d > MONTH_DAYS[m - 1] {
        return None;
    }
    Some(MONTH_DAYS[..m - 1].iter().sum::<usize>() + d - 1)
}

/// Days from `from` to `to` (both `MM-DD`), forward over the new year: `10-01` to `01-15` is
/// 106.
pub fn days_between(from: &str, to: &str) -> Option<usize> {
    let (a, b) = (month_day(from)?, month_day(to)?);
    Some(if b >= a { b - a } else { b + 365 - a })
}

/// Most samples of a closed loop or of its pre-run (a year at 300 s is 105 120).
pub(crate) const MAX_STEPS: usize = 200_000;
/// Largest back-off of the supply temperature bound, K.
pub(crate) const MAX_BACKOFF_K: f64 = 50.0;

/// A controller config error as a scenario field error under `table`.
fn nested(table: &str, e: nmpc::NmpcError) -> ControlError {
    match e {
        nmpc::NmpcError::InvalidConfig { field, reason } => {
            field_err(format!("{table}.{field}"), reason)
        }
        other => field_err(table, other.to_string()),
    }
}

/// A TOML error with the line of its span.
fn toml_err(text: &str, e: &toml::de::Error) -> ControlError {
    let line = e.span().map(|span| text[..span.start.min(text.len())].matches('\n').count() + 1);
    ControlError::Toml { line, message: e.message().to_string() }
}
