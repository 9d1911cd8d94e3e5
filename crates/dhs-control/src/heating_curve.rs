//! The heating curve, the supply-temperature policy utilities run: T0s as a piecewise-linear
//! function of the outdoor temperature, moved by a parallel shift, clipped to limits and rate
//! limited ([`HeatingCurve`], a [`StepPolicy`]); and its commissioning, the lowest parallel
//! shift that keeps every customer's bound over a tuning period ([`tune_shift`]).

use dhs_graph::Network;
use serde::{Deserialize, Serialize};

use crate::error::{ControlError, field_err};
use crate::profile::DayProfile;
use crate::runner::{DayRun, StepStatus, run_day_with};
use crate::scenario::Scenario;
use crate::step::{Decision, Observation, StepInput, StepPolicy};

#[cfg(test)]
mod tests;

/// Most breakpoints of a curve.
const MAX_POINTS: usize = 64;
/// Largest parallel shift, K.
pub const MAX_SHIFT_K: f64 = 50.0;

/// `[heating_curve]` of a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeatingCurveConfig {
    /// Breakpoints `[T_out, T0s]` in °C: outdoor temperatures strictly increasing, supply
    /// temperatures non-increasing (2 to 64 points). Below the first and above the last
    /// point the curve is flat.
    pub points: Vec<[f64; 2]>,
    /// Parallel shift added to the whole curve, K, in [−50, 50].
    #[serde(default)]
    pub shift_k: f64,
    /// Lowest set-point, °C (default: `nmpc.t0s_min_c`).
    #[serde(default)]
    pub t0s_min_c: Option<f64>,
    /// Highest set-point, °C (default: `nmpc.t0s_max_c`).
    #[serde(default)]
    pub t0s_max_c: Option<f64>,
    /// Largest change of the set-point from one sample to the next, K (default:
    /// `nmpc.dt0s_max_k`).
    #[serde(default)]
    pub rate_limit_k: Option<f64>,
    /// Time constant of the first-order filter of the outdoor temperature the curve reads, h
    /// (0: the sample's value), in [0, 72]: the building stock's inertia.
    #[serde(default)]
    pub t_out_filter_h: f64,
}

impl HeatingCurveConfig {
    /// Range and consistency checks, with the field (`heating_curve.*`) of the first
    /// offending value.
    pub fn validate(&self) -> Result<(), ControlError> {
        let n = self.points.len();
        if !(2..=MAX_POINTS).contains(&n) {
            return Err(field_err(
                "heating_curve.points",
                format!("{n} points: needs 2 to {MAX_POINTS}"),
            ));
        }
        for (i, [t_out, t0s]) in self.points.iter().enumerate() {
            if !(t_out.is_finite() && (-60.0..=60.0).contains(t_out)) {
                return Err(field_err(
                    "heating_curve.points",
                    format!("point {i}: outdoor temperature {t_out} C is outside [-60, 60] C"),
                ));
            }
            if !dhs_graph::limits::is_water_temperature(*t0s) {
                return Err(field_err(
                    "heating_curve.points",
                    format!("point {i}: supply temperature {t0s} C is outside [0, 200] C"),
                ));
            }
        }
        for (i, w) in self.points.windows(2).enumerate() {
            if w[1][0] <= w[0][0] {
                return Err(field_err(
                    "heating_curve.points",
                    format!("point {}: outdoor temperatures must increase strictly", i + 1),
                ));
            }
            if w[1][1] > w[0][1] {
                return Err(field_err(
                    "heating_curve.points",
                    format!(
                        "point {}: the supply temperature must not rise with the outdoor \
                         temperature",
                        i + 1
                    ),
                ));
            }
        }
        if !(self.shift_k.is_finite() && self.shift_k.abs() <= MAX_SHIFT_K) {
            return Err(field_err(
                "heating_curve.shift_k",
                format!("must be in [-{MAX_SHIFT_K}, {MAX_SHIFT_K}] K, got {}", self.shift_k),
            ));
        }
        for (field, v) in [
            ("heating_curve.t0s_min_c", self.t0s_min_c),
            ("heating_curve.t0s_max_c", self.t0s_max_c),
        ] {
            if let Some(t) = v
                && !dhs_graph::limits::is_water_temperature(t)
            {
                return Err(field_err(field, format!("{t} C is outside [0, 200] C")));
            }
        }
        if let Some(r) = self.rate_limit_k
            && !(r.is_finite() && r > 0.0 && r <= 200.0)
        {
            return Err(field_err(
                "heating_curve.rate_limit_k",
                format!("must be in (0, 200] K, got {r}"),
            ));
        }
        let f = self.t_out_filter_h;
        if !(f.is_finite() && (0.0..=72.0).contains(&f)) {
            return Err(field_err(
                "heating_curve.t_out_filter_h",
                format!("must be in [0, 72] h, got {f}"),
            ));
        }
        Ok(())
    }

    /// The curve's value at the outdoor temperature `t_out_c`, without shift, limits or rate
    /// limit: linear between breakpoints, flat outside them.
    pub fn curve_c(&self, t_out_c: f64) -> f64 {
        let p = &self.points;
        let (first, last) = (p[0], p[p.len() - 1]);
        if t_out_c <= first[0] {
            return first[1];
        }
        if t_out_c >= last[0] {
            return last[1];
        }
        let i = p.partition_point(|q| q[0] <= t_out_c) - 1;
        let ([x0, y0], [x1, y1]) = (p[i], p[i + 1]);
        y0 + (y1 - y0) * (t_out_c - x0) / (x1 - x0)
    }
}

/// The heating curve of a scenario as a [`StepPolicy`].
#[derive(Debug, Clone, PartialEq)]
pub struct HeatingCurve {
    config: HeatingCurveConfig,
    t0s_min_c: f64,
    t0s_max_c: f64,
    rate_limit_k: f64,
    /// Filter factor of the outdoor temperature per sample (1: no filter).
    alpha: f64,
    filtered_t_out_c: Option<f64>,
    last_t0s_c: f64,
}

impl HeatingCurve {
    /// The scenario's `[heating_curve]`, its missing limits taken from `[nmpc]`, starting
    /// from `prerun.t0s_c` as the last applied set-point.
    pub fn from_scenario(sc: &Scenario) -> Result<HeatingCurve, ControlError> {
        let c = sc.heating_curve.clone().ok_or_else(|| {
            field_err("heating_curve", "the heating-curve policy needs a `[heating_curve]` table")
        })?;
        c.validate()?;
        let t0s_min_c = c.t0s_min_c.unwrap_or(sc.nmpc.t0s_min_c);
        let t0s_max_c = c.t0s_max_c.unwrap_or(sc.nmpc.t0s_max_c);
        if t0s_min_c > t0s_max_c {
            return Err(field_err(
                "heating_curve.t0s_min_c",
                format!("{t0s_min_c} C is above the upper limit {t0s_max_c} C"),
            ));
        }
        let rate_limit_k = c.rate_limit_k.unwrap_or(sc.nmpc.dt0s_max_k);
        let tau_h = sc.tau_s / 3600.0;
        let alpha =
            if c.t_out_filter_h > 0.0 { 1.0 - (-tau_h / c.t_out_filter_h).exp() } else { 1.0 };
        Ok(HeatingCurve {
            config: c,
            t0s_min_c,
            t0s_max_c,
            rate_limit_k,
            alpha,
            filtered_t_out_c: None,
            last_t0s_c: sc.prerun.t0s_c,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &HeatingCurveConfig {
        &self.config
    }

    /// The same curve with another parallel shift, K.
    pub fn with_shift(mut self, shift_k: f64) -> HeatingCurve {
        self.config.shift_k = shift_k;
        self
    }

    /// The set-point the curve asks for at the (filtered) outdoor temperature, with shift and
    /// limits, before the rate limit.
    pub fn target_c(&self, t_out_c: f64) -> f64 {
        (self.config.curve_c(t_out_c) + self.config.shift_k).clamp(self.t0s_min_c, self.t0s_max_c)
    }

    /// The state the curve carries between samples: the filtered outdoor temperature (`None`
    /// before the first decision) and the last applied set-point, °C.
    pub fn state(&self) -> (Option<f64>, f64) {
        (self.filtered_t_out_c, self.last_t0s_c)
    }

    /// Continues from a [`HeatingCurve::state`] (a restart); non-finite values are refused
    /// and change nothing.
    pub fn restore_state(
        &mut self,
        filtered_t_out_c: Option<f64>,
        last_t0s_c: f64,
    ) -> Result<(), ControlError> {
        if !last_t0s_c.is_finite() || filtered_t_out_c.is_some_and(|t| !t.is_finite()) {
            return Err(ControlError::State {
                reason: "the heating curve's state is not finite".into(),
            });
        }
        self.filtered_t_out_c = filtered_t_out_c;
        self.last_t0s_c = last_t0s_c;
        Ok(())
    }

    fn filter(&mut self, t_out_c: f64) -> f64 {
        let f = match self.filtered_t_out_c {
            Some(prev) => prev + self.alpha * (t_out_c - prev),
            None => t_out_c,
        };
        self.filtered_t_out_c = Some(f);
        f
    }
}

impl StepPolicy for HeatingCurve {
    fn name(&self) -> &str {
        "heating_curve"
    }

    /// The curve at the filtered outdoor temperature, shifted, clipped to the limits, then
    /// moved at most `rate_limit_k` from the last applied set-point.
    fn decide(&mut self, input: &StepInput<'_>) -> Result<Decision, ControlError> {
        let t_out = input.t_out_c.ok_or_else(|| ControlError::Day {
            row: None,
            reason: "the heating-curve policy needs the outdoor temperature: a `T_out` column"
                .into(),
        })?;
        let t_out = self.filter(t_out);
        let target = self.target_c(t_out);
        let last = self.last_t0s_c;
        let t0s = target.clamp(last - self.rate_limit_k, last + self.rate_limit_k);
        Ok(Decision::direct(t0s, StepStatus::HeatingCurve))
    }

    fn observe(&mut self, obs: &Observation<'_>) -> Result<(), ControlError> {
        self.last_t0s_c = obs.t0s_c;
        Ok(())
    }
}

/// What [`tune_shift`] aims at and where it looks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TuningTarget {
    /// The most violation of the loads' lower supply-temperature bound allowed over the
    /// period, K·h (0: none).
    pub max_violation_kh: f64,
    /// The shifts searched, K: `[lowest, highest]`.
    pub range_k: [f64; 2],
    /// The bisection stops when the bracket is this narrow, K.
    pub resolution_k: f64,
}

impl Default for TuningTarget {
    /// No violation, shifts in [−20, 30] K, to 0.05 K.
    fn default() -> TuningTarget {
        TuningTarget { max_violation_kh: 0.0, range_k: [-20.0, 30.0], resolution_k: 0.05 }
    }
}

/// One day run by the tuning.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TuningTrial {
    /// The shift tried, K.
    pub shift_k: f64,
    /// Violation of the loads' lower bound, K·h.
    pub violation_ts_low_kh: f64,
    /// Largest shortfall below the bound, K.
    pub max_ts_shortfall_k: f64,
    /// Storage-corrected cost, €.
    pub cost_corrected_eur: f64,
}

/// The outcome of [`tune_shift`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Tuning {
    /// The lowest shift found that meets the target, K.
    pub shift_k: f64,
    /// Every shift tried, in order.
    pub trials: Vec<TuningTrial>,
}

/// Commissions the scenario's heating curve: the lowest parallel shift in `target.range_k`
/// (to `target.resolution_k`) whose run of the scenario's period keeps the loads' lower
/// supply-temperature bound within `target.max_violation_kh`, found by bisection (a higher
/// shift never lowers a set-point, so the violation falls with the shift). An error when even
/// the highest shift misses the target.
pub fn tune_shift(
    network: &Network,
    sc: &Scenario,
    profile: &DayProfile,
    target: TuningTarget,
) -> Result<Tuning, ControlError> {
    let [mut lo, mut hi] = target.range_k;
    if !(lo.is_finite() && hi.is_finite() && lo < hi && lo.abs().max(hi.abs()) <= MAX_SHIFT_K) {
        return Err(field_err("tuning range", format!("[{lo}, {hi}] K")));
    }
    if !(target.resolution_k.is_finite() && target.resolution_k > 0.0) {
        return Err(field_err("tuning resolution", format!("{} K", target.resolution_k)));
    }
    if !(target.max_violation_kh.is_finite() && target.max_violation_kh >= 0.0) {
        return Err(field_err("tuning violation", format!("{} K h", target.max_violation_kh)));
    }
    let curve = HeatingCurve::from_scenario(sc)?;
    let mut trials = Vec::new();
    let mut trial = |shift_k: f64| -> Result<bool, ControlError> {
        let run: DayRun = run_day_with(
            network,
            sc,
            profile,
            &mut curve.clone().with_shift(shift_k),
            &mut |_, _| {},
        )?;
        let m = &run.metrics;
        trials.push(TuningTrial {
            shift_k,
            violation_ts_low_kh: m.violation_ts_low_kh,
            max_ts_shortfall_k: m.max_ts_shortfall_k,
            cost_corrected_eur: m.cost_corrected_eur,
        });
        Ok(m.violation_ts_low_kh <= target.max_violation_kh)
    };
    if !trial(hi)? {
        return Err(field_err(
            "heating_curve",
            format!(
                "even a shift of {hi} K misses the bound (raise the curve, its upper limit or \
                 the tuning range)"
            ),
        ));
    }
    if trial(lo)? {
        return Ok(Tuning { shift_k: lo, trials });
    }
    while hi - lo > target.resolution_k {
        let mid = 0.5 * (lo + hi);
        if trial(mid)? {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Ok(Tuning { shift_k: hi, trials })
}
