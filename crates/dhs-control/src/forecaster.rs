//! The day-ahead demand forecaster: a regression on the calendar and the weather forecast
//! with an autoregressive correction per lead, fitted on an hourly history of outdoor
//! temperature and loads ([`History`], the history CSV of `docs/formats.md` §15), for every
//! load and for the network total; the seeded weather-forecast error model
//! ([`WeatherErrorModel`]); the backtest of the `forecast` command ([`backtest`]); and the
//! closed-loop hook ([`ModelDemandForecast`], filling the NMPC's horizon like
//! [`crate::DemandForecast::fill`], and [`WithDemandForecast`], a policy wrapper that gives any
//! [`crate::StepPolicy`] these forecasts inside [`crate::run_day_with`]).
//!
//! # Method
//!
//! Each series y (a load's `P_<id>`, or the total) is a static regression on features of the
//! target hour τ plus an AR correction from the forecast origin t (the last observed hour),
//! one pair of AR coefficients per lead ℓ = τ − t ("regression with autoregressive errors",
//! the direct multi-horizon form):
//!
//! ```text
//! ŷ(t+ℓ) = x(t+ℓ)ᵀβ + a_ℓ r(t) + b_ℓ r̄₂₄(t),   r(k) = y(k) − x(k)ᵀβ,   r̄₂₄(t) = mean r(t−23 … t)
//! ```
//!
//! x holds, for the target hour: 168 hour-of-week indicators (a public holiday takes the
//! Sunday's hours), and with weather input the outdoor temperature T, its exponential
//! smoothings with time constants 24 h and 72 h (buildings respond with inertia), the mean
//! of T over the target's calendar day and the weighted temperature of that day and the three
//! before it, T_geo = (T_D + T_{D−1}/2 + T_{D−2}/4 + T_{D−3}/8) / 1.875 of daily means (the
//! temperature of the German standard load profiles, SigLinDe); heating-degree hinges
//! max(0, 15 °C − ·) of all five, max(0, 5 °C − ·) of the day mean, the 72 h smoothing and
//! T_geo, and max(0, −5 °C − ·) of T_geo (a building's heat is a convex, saturating function
//! of the temperature, the hinges follow it); and the 24 hour-of-day indicators times the
//! 15 °C hinge of T_geo (the hour profile of the heat scales with the day's heat). Without
//! weather input x is the 168 indicators alone (p = 168; with weather p = 206).
//! Past hours use the observed T, future hours the weather forecast.
//!
//! β solves the ridge normal equations (XᵀX + λ diag(XᵀX)) β = XᵀY for all series at once
//! (one Cholesky factor of the p × p Gram matrix with faer; λ = 1e-6 is a numerical
//! guard, not a prior); the Gram matrix is accumulated over chunks of rows, so memory is
//! O(p² + p·series) beyond the history itself. a_ℓ, b_ℓ are the 2 × 2 least squares of
//! r(t+ℓ) on (r(t), r̄₂₄(t)) over the training origins. Linear least squares was chosen over
//! a gradient-boosting or SVR crate: the features carry the physics (degree hours, inertia),
//! the fit is exact, deterministic and takes milliseconds, and the coefficients can be checked
//! against a known relation (the tests do). The first [`BURN_IN_H`] hours of a history only
//! warm up the smoothings and are not fitted.
//!
//! # Weather forecast error
//!
//! The forecast of T at lead ℓ hours is the true T plus e_ℓ, an AR(1) process in the lead
//! whose standard deviation grows linearly from σ₁ at 1 h to σ₂₄ at 24 h (and on with the same
//! slope beyond):
//!
//! ```text
//! s_ℓ = σ₁ + (σ₂₄ − σ₁)(ℓ − 1)/23,  e₁ = s₁ z₁,  e_ℓ = ρ (s_ℓ / s_ℓ₋₁) e_ℓ₋₁ + s_ℓ √(1 − ρ²) z_ℓ
//! ```
//!
//! so that std(e_ℓ) = s_ℓ and corr(e_ℓ, e_ℓ₋₁) = ρ, with z standard normal from a ChaCha8
//! stream per forecast origin (seed, stream = origin hour). Defaults σ₁ = 0.5 K, σ₂₄ = 1.8 K,
//! ρ = 0.9: the spread of 2 m temperature errors of operational day-ahead forecasts at
//! stations (about 1–2 K; ECMWF's forecast user guide notes that temperature errors depend
//! only weakly on the range), an assumption stated as such.

mod backtest;
mod closed_loop;
mod holidays;
#[cfg(test)]
mod tests;

pub use backtest::{Backtest, Scores, backtest};
pub use closed_loop::{ModelDemandForecast, WithDemandForecast};
pub use holidays::{easter_sunday, german_public_holidays, is_german_public_holiday};

use dhs_signals::Signal;
use dhs_signals::weather::{
    LocalHour, Weather, WeatherError, civil_from_days, days_from_civil, weekday,
};
use faer::linalg::matmul::matmul;
use faer::linalg::solvers::Solve;
use faer::{Accum, Mat, Par, Side};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Hours at the start of a fitted history that only warm up the smoothed temperatures.
pub const BURN_IN_H: usize = 168;
/// The fewest hours a fit needs: the burn-in and 14 days (every hour of the week twice).
pub const MIN_FIT_HOURS: usize = BURN_IN_H + 14 * 24;
/// The most hours of a history (ten years).
pub const MAX_HOURS: usize = 87_840;
/// The most values (hours × series) of a history: 160 MB of f64.
pub const MAX_VALUES: usize = 20_000_000;
/// The most load columns of a history.
pub const MAX_SERIES: usize = 5000;
/// The longest forecast horizon, hours (one week).
pub const MAX_HORIZON_H: usize = 168;
/// The largest load, kW.
pub const MAX_LOAD_KW: f64 = 1e7;
/// Hours of observations before the origin that a forecast uses (the smoothings' warm-up
/// and the mean residual of the last day).
pub const LOOKBACK_H: usize = 336;

const N_CAL: usize = 168;
const N_WEATHER_SCALAR: usize = 14;
const N_WEATHER: usize = N_WEATHER_SCALAR + 24;
const TAU_1_H: f64 = 24.0;
const TAU_2_H: f64 = 72.0;
const RIDGE: f64 = 1e-6;
const CHUNK: usize = 512;

/// An invalid history, parameter or forecast request.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ForecastError {
    /// The history's `time` or `T_out` column (the weather CSV's rules: ISO 8601 hours of one
    /// UTC offset, consecutive, no missing hours).
    #[error(transparent)]
    Weather(#[from] WeatherError),
    /// A header name that is not a history column.
    #[error(
        "column `{column}`: unknown column (a history has `time`, `T_out` and load columns \
         `P_<id>` or `P_total`)"
    )]
    UnknownColumn {
        /// The header name.
        column: String,
    },
    /// A column named twice, or a required one missing.
    #[error("column `{column}`: {reason}")]
    Header {
        /// The column.
        column: String,
        /// What is wrong.
        reason: String,
    },
    /// A row with a different number of fields than the header.
    #[error("row {row}: {found} fields, the header has {expected}")]
    FieldCount {
        /// The 1-based data row.
        row: usize,
        /// Fields in the row.
        found: usize,
        /// Fields in the header.
        expected: usize,
    },
    /// A load value that is not a finite number.
    #[error("row {row}, column `{column}`: {value:?} is not a finite number")]
    NotFinite {
        /// The 1-based data row.
        row: usize,
        /// The column.
        column: String,
        /// The field as written.
        value: String,
    },
    /// A load outside [0, [`MAX_LOAD_KW`]].
    #[error("row {row}, column `{column}`: {value} kW outside [0, {max}]")]
    OutOfRange {
        /// The 1-based data row.
        row: usize,
        /// The column.
        column: String,
        /// The value.
        value: f64,
        /// The largest load.
        max: f64,
    },
    /// A size beyond its limit.
    #[error("{what}: {size} exceeds the limit {limit}")]
    TooLarge {
        /// What is too large.
        what: &'static str,
        /// Its size.
        size: usize,
        /// The limit.
        limit: usize,
    },
    /// Too few hours to fit or to test.
    #[error("too little history: {reason}")]
    TooLittle {
        /// What is missing.
        reason: String,
    },
    /// A parameter out of range, or a request that does not fit the fitted model.
    #[error("{what}: {reason}")]
    Parameter {
        /// The parameter.
        what: &'static str,
        /// Why it is invalid.
        reason: String,
    },
}

fn param(what: &'static str, reason: impl Into<String>) -> ForecastError {
    ForecastError::Parameter { what, reason: reason.into() }
}

/// The local hour `k` hours after `start`.
fn hour_after(start: LocalHour, k: usize) -> LocalHour {
    let total =
        days_from_civil(start.year, start.month, start.day) * 24 + i64::from(start.hour) + k as i64;
    let (year, month, day) = civil_from_days(total.div_euclid(24));
    LocalHour { year, month, day, hour: total.rem_euclid(24) as u32 }
}

/// Hours from `a` to `b` (negative when `b` is earlier).
fn hours_between(a: LocalHour, b: LocalHour) -> i64 {
    let h = |x: LocalHour| days_from_civil(x.year, x.month, x.day) * 24 + i64::from(x.hour);
    h(b) - h(a)
}

/// Hour-of-week index 0 … 167 (Monday 00 is 0); a holiday takes the Sunday's hours.
fn hour_of_week(h: LocalHour, holidays: bool) -> usize {
    let wd = if holidays && is_german_public_holiday(h.year, h.month, h.day) {
        7
    } else {
        weekday(days_from_civil(h.year, h.month, h.day))
    };
    (wd as usize - 1) * 24 + h.hour as usize
}

/// An hourly history: outdoor temperature and the loads of consecutive hours.
#[derive(Debug, Clone, PartialEq)]
pub struct History {
    weather: Weather,
    names: Vec<String>,
    /// Row-major hours × series; the last series is always `P_total`.
    values_kw: Vec<f64>,
}

impl History {
    /// Parses the history CSV (`docs/formats.md` §15): `time` and `T_out` by the weather
    /// CSV's rules (the same row numbers), load columns `P_<id>` (kW) and optionally
    /// `P_total` (kW; the sum of the `P_<id>` when absent). Empty lines are skipped.
    pub fn from_csv_str(text: &str) -> Result<History, ForecastError> {
        let mut lines = text.lines().filter(|l| !l.trim().is_empty());
        let Some(header) = lines.next() else {
            return Err(WeatherError::Empty.into());
        };
        let header: Vec<&str> = header.split(',').map(str::trim).collect();
        let mut loads: Vec<(usize, u32)> = Vec::new();
        let mut total = None;
        for (i, &h) in header.iter().enumerate() {
            if header[..i].contains(&h) {
                return Err(ForecastError::Header {
                    column: h.to_string(),
                    reason: "appears twice".into(),
                });
            }
            match h {
                "time" | "T_out" => {}
                "P_total" => total = Some(i),
                _ => match Signal::parse(h) {
                    Some(Signal::P(id)) => loads.push((i, id)),
                    _ => return Err(ForecastError::UnknownColumn { column: h.to_string() }),
                },
            }
        }
        for c in ["time", "T_out"] {
            if !header.contains(&c) {
                return Err(ForecastError::Header { column: c.into(), reason: "missing".into() });
            }
        }
        if loads.is_empty() && total.is_none() {
            return Err(ForecastError::Header {
                column: "P_<id>".into(),
                reason: "no load column (`P_<id>` or `P_total`)".into(),
            });
        }
        loads.sort_by_key(|&(_, id)| id);
        if loads.len() > MAX_SERIES {
            return Err(ForecastError::TooLarge {
                what: "load columns",
                size: loads.len(),
                limit: MAX_SERIES,
            });
        }
        let c_time = header.iter().position(|h| *h == "time").unwrap_or_default();
        let c_t = header.iter().position(|h| *h == "T_out").unwrap_or_default();
        let m = loads.len() + 1;
        let mut weather_text = String::from("time,T_out\n");
        let mut values = Vec::new();
        for (r, line) in lines.enumerate() {
            let row = r + 1;
            if row > MAX_HOURS {
                return Err(ForecastError::TooLarge {
                    what: "history hours",
                    size: row,
                    limit: MAX_HOURS,
                });
            }
            if row * m > MAX_VALUES {
                return Err(ForecastError::TooLarge {
                    what: "history values (hours × series)",
                    size: row * m,
                    limit: MAX_VALUES,
                });
            }
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            if fields.len() != header.len() {
                return Err(ForecastError::FieldCount {
                    row,
                    found: fields.len(),
                    expected: header.len(),
                });
            }
            weather_text.push_str(fields[c_time]);
            weather_text.push(',');
            weather_text.push_str(fields[c_t]);
            weather_text.push('\n');
            let num = |c: usize| -> Result<f64, ForecastError> {
                let s = fields[c];
                let v: f64 = s.parse().ok().filter(|v: &f64| v.is_finite()).ok_or_else(|| {
                    ForecastError::NotFinite {
                        row,
                        column: header[c].to_string(),
                        value: s.to_string(),
                    }
                })?;
                if !(0.0..=MAX_LOAD_KW).contains(&v) {
                    return Err(ForecastError::OutOfRange {
                        row,
                        column: header[c].to_string(),
                        value: v,
                        max: MAX_LOAD_KW,
                    });
                }
                Ok(v)
            };
            let mut sum = 0.0;
            for &(c, _) in &loads {
                let v = num(c)?;
                sum += v;
                values.push(v);
            }
            values.push(match total {
                Some(c) => num(c)?,
                None => sum,
            });
        }
        let weather = Weather::from_csv_str(&weather_text)?;
        let mut names: Vec<String> =
            loads.iter().map(|&(_, id)| Signal::P(id).to_string()).collect();
        names.push("P_total".into());
        Ok(History { weather, names, values_kw: values })
    }

    /// A history from a weather series and the loads of its hours (`names` of `P_<id>` form,
    /// row-major hours × loads); the total is their sum.
    pub fn from_loads(
        weather: Weather,
        names: Vec<String>,
        loads_kw: &[f64],
    ) -> Result<History, ForecastError> {
        let n = weather.len();
        let n_loads = names.len();
        if n_loads == 0 || n_loads > MAX_SERIES {
            return Err(param("loads", format!("{n_loads} loads, 1 to {MAX_SERIES}")));
        }
        if loads_kw.len() != n * n_loads {
            return Err(param(
                "loads",
                format!("{} values for {n} hours × {n_loads} loads", loads_kw.len()),
            ));
        }
        if n > MAX_HOURS || n * (n_loads + 1) > MAX_VALUES {
            return Err(ForecastError::TooLarge {
                what: "history values (hours × series)",
                size: n * (n_loads + 1),
                limit: MAX_VALUES,
            });
        }
        for name in &names {
            if !matches!(Signal::parse(name), Some(Signal::P(_))) {
                return Err(ForecastError::UnknownColumn { column: name.clone() });
            }
        }
        let mut values = Vec::with_capacity(n * (n_loads + 1));
        for (k, row) in loads_kw.chunks_exact(n_loads).enumerate() {
            for (name, &v) in names.iter().zip(row) {
                if !(v.is_finite() && (0.0..=MAX_LOAD_KW).contains(&v)) {
                    return Err(ForecastError::OutOfRange {
                        row: k + 1,
                        column: name.clone(),
                        value: v,
                        max: MAX_LOAD_KW,
                    });
                }
            }
            values.extend_from_slice(row);
            values.push(row.iter().sum());
        }
        let mut names = names;
        names.push("P_total".into());
        Ok(History { weather, names, values_kw: values })
    }

    /// Hours in the history.
    pub fn len(&self) -> usize {
        self.weather.len()
    }

    /// Never true for a parsed history.
    pub fn is_empty(&self) -> bool {
        self.weather.is_empty()
    }

    /// The series' names: the loads `P_<id>` ascending, then `P_total`.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Outdoor temperature of every hour, °C.
    pub fn t_out_c(&self) -> &[f64] {
        self.weather.t_out_c()
    }

    /// The series of hour `k`, kW, in the order of [`History::names`].
    pub fn values_kw(&self, k: usize) -> &[f64] {
        let m = self.names.len();
        &self.values_kw[k * m..(k + 1) * m]
    }

    /// Local date and hour of hour `k`.
    pub fn local_hour(&self, k: usize) -> LocalHour {
        self.weather.local_hour(k)
    }

    /// Hour `k`'s time stamp in the file's form.
    pub fn time_string(&self, k: usize) -> String {
        self.weather.time_string(k)
    }

    /// The hour index of a time stamp (ISO 8601 hour; its UTC offset, if written, must be
    /// the history's), which may lie outside the history (negative or ≥ `len`).
    pub fn hour_index(&self, stamp: &str) -> Result<i64, ForecastError> {
        let one = Weather::from_csv_str(&format!("time,T_out\n{stamp},0\n"))
            .map_err(|e| param("time", format!("{stamp:?}: {e}")))?;
        if one.offset_min().is_some() && one.offset_min() != self.weather.offset_min() {
            return Err(param(
                "time",
                format!("{stamp}: its UTC offset is not the history's ({})", self.time_string(0)),
            ));
        }
        Ok(hours_between(self.local_hour(0), one.local_hour(0)))
    }
}

/// The seeded weather-forecast error model (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WeatherErrorModel {
    /// Standard deviation of the error at lead 1 h, K (≥ 0).
    pub sigma_1h_k: f64,
    /// Standard deviation at lead 24 h, K (≥ `sigma_1h_k`).
    pub sigma_24h_k: f64,
    /// Correlation of the errors of successive leads, in [0, 1).
    pub correlation: f64,
}

impl Default for WeatherErrorModel {
    fn default() -> Self {
        WeatherErrorModel { sigma_1h_k: 0.5, sigma_24h_k: 1.8, correlation: 0.9 }
    }
}

impl WeatherErrorModel {
    /// No error: the forecast is the true weather.
    pub const PERFECT: WeatherErrorModel =
        WeatherErrorModel { sigma_1h_k: 0.0, sigma_24h_k: 0.0, correlation: 0.0 };

    /// Checks the ranges: σ₁ in [0, 10] K, σ₂₄ in [σ₁, 10] K, ρ in [0, 1).
    pub fn validate(&self) -> Result<(), ForecastError> {
        let s1 = self.sigma_1h_k;
        let s24 = self.sigma_24h_k;
        if !(s1.is_finite() && (0.0..=10.0).contains(&s1)) {
            return Err(param("sigma_1h_k", format!("{s1}: must be in [0, 10] K")));
        }
        if !(s24.is_finite() && s24 >= s1 && s24 <= 10.0) {
            return Err(param("sigma_24h_k", format!("{s24}: must be in [sigma_1h_k, 10] K")));
        }
        if !(self.correlation.is_finite() && (0.0..1.0).contains(&self.correlation)) {
            return Err(param("correlation", format!("{}: must be in [0, 1)", self.correlation)));
        }
        Ok(())
    }

    /// Standard deviation of the error at lead `lead` ≥ 1 hours, K.
    pub fn sigma_k(&self, lead: usize) -> f64 {
        let l = lead.max(1) as f64;
        self.sigma_1h_k + (self.sigma_24h_k - self.sigma_1h_k) * (l - 1.0) / 23.0
    }

    /// Draws the errors of leads 1 … `out.len()` of one forecast (ChaCha8 of `seed`, stream
    /// `stream`), K.
    pub fn draw(&self, seed: u64, stream: u64, out: &mut [f64]) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        let rho = self.correlation;
        let inno = (1.0 - rho * rho).sqrt();
        let mut prev = 0.0;
        let mut prev_s = 0.0;
        for (j, e) in out.iter_mut().enumerate() {
            let s = self.sigma_k(j + 1);
            let z: f64 = StandardNormal.sample(&mut rng);
            *e = if j == 0 || prev_s == 0.0 {
                s * z
            } else {
                rho * s / prev_s * prev + s * inno * z
            };
            prev = *e;
            prev_s = s;
        }
    }
}

/// The forecaster's choices.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ForecasterConfig {
    /// Hours ahead, 1 … [`MAX_HORIZON_H`].
    pub horizon_h: usize,
    /// Use the weather features (false: calendar and AR only).
    pub weather_input: bool,
    /// German public holidays take the Sunday's hours of the week.
    pub holidays: bool,
}

impl ForecasterConfig {
    /// Checks the horizon.
    pub fn validate(&self) -> Result<(), ForecastError> {
        if !(1..=MAX_HORIZON_H).contains(&self.horizon_h) {
            return Err(param(
                "horizon_h",
                format!("{}: must be in [1, {MAX_HORIZON_H}]", self.horizon_h),
            ));
        }
        Ok(())
    }

    fn n_features(&self) -> usize {
        N_CAL + if self.weather_input { N_WEATHER } else { 0 }
    }
}

/// Temperatures and their derived series over a window of hours.
struct Derived {
    t: Vec<f64>,
    e1: Vec<f64>,
    e2: Vec<f64>,
    day: Vec<f64>,
    geo: Vec<f64>,
}

impl Derived {
    /// From consecutive hourly temperatures starting at local hour `start`.
    fn new(start: LocalHour, t: &[f64]) -> Derived {
        let (a1, a2) = (1.0 - (-1.0 / TAU_1_H).exp(), 1.0 - (-1.0 / TAU_2_H).exp());
        let mut e1 = Vec::with_capacity(t.len());
        let mut e2 = Vec::with_capacity(t.len());
        let first = t.first().copied().unwrap_or(0.0);
        let (mut s1, mut s2) = (first, first);
        for &x in t {
            s1 += a1 * (x - s1);
            s2 += a2 * (x - s2);
            e1.push(s1);
            e2.push(s2);
        }
        // the mean of each calendar day (over the window's hours of it) and the weighted
        // temperature of the day and the three before it (the window's first day stands in
        // for days before the window)
        let mut day = vec![0.0; t.len()];
        let mut geo = vec![0.0; t.len()];
        let mut means: Vec<f64> = Vec::new();
        let mut k0 = 0;
        while k0 < t.len() {
            let to_midnight = 24 - (start.hour as usize + k0) % 24;
            let k1 = (k0 + to_midnight).min(t.len());
            let mean = t[k0..k1].iter().sum::<f64>() / (k1 - k0) as f64;
            means.push(mean);
            let d = means.len() - 1;
            let back = |i: usize| means[d.saturating_sub(i)];
            let g = (back(0) + 0.5 * back(1) + 0.25 * back(2) + 0.125 * back(3)) / 1.875;
            day[k0..k1].fill(mean);
            geo[k0..k1].fill(g);
            k0 = k1;
        }
        Derived { t: t.to_vec(), e1, e2, day, geo }
    }

    /// Writes the features of window hour `k` (local hour `h`) into `x`.
    fn features(&self, cfg: &ForecasterConfig, k: usize, h: LocalHour, x: &mut [f64]) {
        x.fill(0.0);
        x[hour_of_week(h, cfg.holidays)] = 1.0;
        if cfg.weather_input {
            let hinge = |b: f64, v: f64| (b - v).max(0.0);
            let (t, e1, e2, d, g) = (self.t[k], self.e1[k], self.e2[k], self.day[k], self.geo[k]);
            let w = &mut x[N_CAL..];
            w[..N_WEATHER_SCALAR].copy_from_slice(&[
                t,
                e1,
                e2,
                d,
                g,
                hinge(15.0, t),
                hinge(15.0, e1),
                hinge(15.0, e2),
                hinge(15.0, d),
                hinge(15.0, g),
                hinge(5.0, d),
                hinge(5.0, e2),
                hinge(5.0, g),
                hinge(-5.0, g),
            ]);
            w[N_WEATHER_SCALAR + h.hour as usize] = hinge(15.0, g);
        }
    }
}

/// A fitted day-ahead forecaster (see the module documentation).
#[derive(Debug, Clone)]
pub struct DayAheadForecaster {
    config: ForecasterConfig,
    names: Vec<String>,
    /// p × series.
    beta: Mat<f64>,
    /// Per lead and series: (a, b), row-major horizon × series.
    ar: Vec<[f64; 2]>,
}

impl DayAheadForecaster {
    /// Fits on hours `0 .. end` of `history` (at least [`MIN_FIT_HOURS`]).
    pub fn fit(
        history: &History,
        end: usize,
        config: ForecasterConfig,
    ) -> Result<DayAheadForecaster, ForecastError> {
        config.validate()?;
        if end > history.len() {
            return Err(param(
                "end",
                format!("{end} beyond the history's {} hours", history.len()),
            ));
        }
        if end < MIN_FIT_HOURS {
            return Err(ForecastError::TooLittle {
                reason: format!(
                    "{end} hours to fit, at least {MIN_FIT_HOURS} needed ({BURN_IN_H} hours of \
                     warm-up and 14 days)"
                ),
            });
        }
        let m = history.names.len();
        let p = config.n_features();
        let start = history.local_hour(0);
        let derived = Derived::new(start, &history.t_out_c()[..end]);
        let mut gram = Mat::<f64>::zeros(p, p);
        let mut rhs = Mat::<f64>::zeros(p, m);
        let mut xc = Mat::<f64>::zeros(CHUNK, p);
        let mut yc = Mat::<f64>::zeros(CHUNK, m);
        let mut x = vec![0.0; p];
        let fill_chunk =
            |k0: usize, rows: usize, xc: &mut Mat<f64>, yc: &mut Mat<f64>, x: &mut [f64]| {
                for r in 0..rows {
                    let k = k0 + r;
                    derived.features(&config, k, hour_after(start, k), x);
                    for (j, &v) in x.iter().enumerate() {
                        xc[(r, j)] = v;
                    }
                    for (s, &v) in history.values_kw(k).iter().enumerate() {
                        yc[(r, s)] = v;
                    }
                }
            };
        let mut k0 = BURN_IN_H;
        while k0 < end {
            let rows = CHUNK.min(end - k0);
            fill_chunk(k0, rows, &mut xc, &mut yc, &mut x);
            let xr = xc.as_ref().subrows(0, rows);
            matmul(gram.as_mut(), Accum::Add, xr.transpose(), xr, 1.0, Par::Seq);
            matmul(
                rhs.as_mut(),
                Accum::Add,
                xr.transpose(),
                yc.as_ref().subrows(0, rows),
                1.0,
                Par::Seq,
            );
            k0 += rows;
        }
        let trace: f64 = (0..p).map(|j| gram[(j, j)]).sum();
        for j in 0..p {
            gram[(j, j)] += RIDGE * gram[(j, j)].max(1e-9 * trace / p as f64);
        }
        let llt = gram.llt(Side::Lower).map_err(|_| ForecastError::TooLittle {
            reason: "the features' normal equations are singular (a constant outdoor \
                     temperature?)"
                .into(),
        })?;
        let beta = llt.solve(&rhs);
        // residuals of the static model over the fitted hours
        let n_fit = end - BURN_IN_H;
        let mut resid = vec![0.0; n_fit * m];
        let mut pred = Mat::<f64>::zeros(CHUNK, m);
        let mut k0 = BURN_IN_H;
        while k0 < end {
            let rows = CHUNK.min(end - k0);
            fill_chunk(k0, rows, &mut xc, &mut yc, &mut x);
            matmul(
                pred.as_mut().subrows_mut(0, rows),
                Accum::Replace,
                xc.as_ref().subrows(0, rows),
                beta.as_ref(),
                1.0,
                Par::Seq,
            );
            for r in 0..rows {
                for s in 0..m {
                    resid[(k0 - BURN_IN_H + r) * m + s] = yc[(r, s)] - pred[(r, s)];
                }
            }
            k0 += rows;
        }
        // the mean residual of the last 24 hours at every fitted hour
        let mut rbar = vec![0.0; n_fit * m];
        let mut acc = vec![0.0; m];
        for k in 0..n_fit {
            for s in 0..m {
                acc[s] += resid[k * m + s];
                if k >= 24 {
                    acc[s] -= resid[(k - 24) * m + s];
                }
                rbar[k * m + s] = acc[s] / (k + 1).min(24) as f64;
            }
        }
        let h = config.horizon_h;
        let mut ar = vec![[0.0; 2]; h * m];
        for lead in 1..=h {
            for s in 0..m {
                let (mut saa, mut sab, mut sbb, mut say, mut sby) = (0.0, 0.0, 0.0, 0.0, 0.0);
                for k in 23..n_fit.saturating_sub(lead) {
                    let (a, b, y) = (resid[k * m + s], rbar[k * m + s], resid[(k + lead) * m + s]);
                    saa += a * a;
                    sab += a * b;
                    sbb += b * b;
                    say += a * y;
                    sby += b * y;
                }
                let (saa, sbb) = (saa * (1.0 + RIDGE) + 1e-300, sbb * (1.0 + RIDGE) + 1e-300);
                let det = saa * sbb - sab * sab;
                ar[(lead - 1) * m + s] = if det > 0.0 && det.is_finite() {
                    [(sbb * say - sab * sby) / det, (saa * sby - sab * say) / det]
                } else {
                    [0.0, 0.0]
                };
            }
        }
        Ok(DayAheadForecaster { config, names: history.names.clone(), beta, ar })
    }

    /// The configuration it was fitted with.
    pub fn config(&self) -> &ForecasterConfig {
        &self.config
    }

    /// The series it forecasts (loads `P_<id>` ascending, then `P_total`).
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The static regression's coefficient of feature `j` for series `s` (features in the
    /// order of the module documentation: the 168 hour-of-week indicators, then with weather
    /// input T, the 24 h and 72 h smoothings, the day mean, T_geo, their hinges, and the 24
    /// hour-of-day terms).
    pub fn coefficient(&self, j: usize, s: usize) -> f64 {
        self.beta[(j, s)]
    }

    /// The AR coefficients (a, b) of lead `lead` (1-based) for series `s`.
    pub fn ar_coefficients(&self, lead: usize, s: usize) -> [f64; 2] {
        self.ar[(lead - 1) * self.names.len() + s]
    }

    /// The forecast from an origin. `start` is the local hour of `past_t_out_c[0]`;
    /// `past_t_out_c` and `past_kw` (row-major hours × series, the order of
    /// [`DayAheadForecaster::names`]) are the observations up to the origin (its last hour,
    /// at least one hour; [`LOOKBACK_H`] hours warm the smoothings fully);
    /// `forecast_t_out_c` the weather forecast of the hours after it (at least `horizon_h`;
    /// the day mean of a target day uses the hours of it given). Writes the horizon ×
    /// series forecast into `out` (kW, clipped at 0).
    pub fn forecast(
        &self,
        start: LocalHour,
        past_t_out_c: &[f64],
        past_kw: &[f64],
        forecast_t_out_c: &[f64],
        out: &mut [f64],
    ) -> Result<(), ForecastError> {
        let m = self.names.len();
        let h = self.config.horizon_h;
        let n_past = past_t_out_c.len();
        if n_past == 0 || past_kw.len() != n_past * m {
            return Err(param(
                "past",
                format!("{} loads for {n_past} hours × {m} series", past_kw.len()),
            ));
        }
        if forecast_t_out_c.len() < h || out.len() != h * m {
            return Err(param(
                "forecast",
                format!(
                    "{} forecast hours and {} outputs for a horizon of {h} hours × {m} series",
                    forecast_t_out_c.len(),
                    out.len()
                ),
            ));
        }
        let n_all = n_past + forecast_t_out_c.len();
        if n_all > MAX_HOURS {
            return Err(ForecastError::TooLarge {
                what: "forecast window",
                size: n_all,
                limit: MAX_HOURS,
            });
        }
        let mut temps = Vec::with_capacity(n_all);
        temps.extend_from_slice(past_t_out_c);
        temps.extend_from_slice(forecast_t_out_c);
        let derived = Derived::new(start, &temps);
        let p = self.config.n_features();
        let n_obs = n_past.min(24);
        let rows = n_obs + h;
        let mut xm = Mat::<f64>::zeros(rows, p);
        let mut x = vec![0.0; p];
        for r in 0..rows {
            let k = n_past - n_obs + r;
            derived.features(&self.config, k, hour_after(start, k), &mut x);
            for (j, &v) in x.iter().enumerate() {
                xm[(r, j)] = v;
            }
        }
        let mut pred = Mat::<f64>::zeros(rows, m);
        matmul(pred.as_mut(), Accum::Replace, xm.as_ref(), self.beta.as_ref(), 1.0, Par::Seq);
        for s in 0..m {
            let mut r_last = 0.0;
            let mut r_sum = 0.0;
            for r in 0..n_obs {
                let k = n_past - n_obs + r;
                let res = past_kw[k * m + s] - pred[(r, s)];
                r_sum += res;
                r_last = res;
            }
            let r_bar = r_sum / n_obs as f64;
            for lead in 1..=h {
                let [a, b] = self.ar[(lead - 1) * m + s];
                out[(lead - 1) * m + s] =
                    (pred[(n_obs + lead - 1, s)] + a * r_last + b * r_bar).max(0.0);
            }
        }
        Ok(())
    }
}
