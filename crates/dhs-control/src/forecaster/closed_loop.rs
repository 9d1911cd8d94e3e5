//! The forecaster in the closed loop: [`ModelDemandForecast`] fills the NMPC's horizon like
//! [`crate::DemandForecast::fill`], and [`WithDemandForecast`] gives any [`StepPolicy`] these
//! forecasts inside [`crate::run_day_with`].

use dhs_signals::Signal;
use dhs_signals::weather::LocalHour;

use super::{DayAheadForecaster, ForecastError, LOOKBACK_H, WeatherErrorModel, hour_after, param};
use crate::error::ControlError;
use crate::profile::DayProfile;
use crate::step::{Decision, Observation, StepInput, StepPolicy};

/// The forecaster as the closed loop's demand forecast: [`ModelDemandForecast::fill`] writes
/// the NMPC's horizon like [`crate::DemandForecast::fill`], from the demands and outdoor
/// temperatures of a [`DayProfile`] observed so far.
///
/// At sample k (of τs seconds) the current hour is h = ⌊k τs / 3600⌋; the forecast is issued
/// from origin h − 1 (the last complete hour) once per hour, with the weather forecast of
/// [`WeatherErrorModel::draw`] (stream = h) over the profile's `T_out`; sample k + j gets the
/// forecast of its hour (lead ⌊(k + j) τs / 3600⌋ − h + 1, held at the horizon beyond it). The
/// observations are the profile's hours 0 … h − 1 (at most [`LOOKBACK_H`]); in the profile's
/// first hour, with nothing observed, the origin is hour 0 itself. The profile wraps past
/// its end as everywhere in the closed loop.
#[derive(Debug, Clone)]
pub struct ModelDemandForecast {
    forecaster: DayAheadForecaster,
    start: LocalHour,
    samples_per_hour: usize,
    errors: WeatherErrorModel,
    seed: u64,
    /// For each plant load (ascending id), its series in the forecaster.
    series_of_load: Vec<usize>,
    cached_hour: Option<usize>,
    /// horizon × series of the cached hour.
    cache: Vec<f64>,
}

impl ModelDemandForecast {
    /// A hook for a profile whose sample 0 starts at local hour `start`, with `load_ids` the
    /// plant's load ids ascending (each must be a series of the forecaster) and `tau_s` the
    /// sample time (a divisor of 3600 s).
    pub fn new(
        forecaster: DayAheadForecaster,
        start: LocalHour,
        load_ids: &[u32],
        tau_s: f64,
        errors: WeatherErrorModel,
        seed: u64,
    ) -> Result<ModelDemandForecast, ForecastError> {
        errors.validate()?;
        let sph = 3600.0 / tau_s;
        if !(sph.is_finite() && sph >= 1.0 && sph.fract() == 0.0) {
            return Err(param("tau_s", format!("{tau_s}: must divide 3600 s")));
        }
        let series_of_load = load_ids
            .iter()
            .map(|id| {
                let name = Signal::P(*id).to_string();
                forecaster.names.iter().position(|n| *n == name).ok_or_else(|| {
                    param("load_ids", format!("load {id} is not a series of the forecaster"))
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let m = forecaster.names.len();
        if m != load_ids.len() + 1 {
            return Err(param(
                "load_ids",
                format!("{} loads, the forecaster has {} load series", load_ids.len(), m - 1),
            ));
        }
        let cache = vec![0.0; forecaster.config.horizon_h * m];
        Ok(ModelDemandForecast {
            forecaster,
            start,
            samples_per_hour: sph as usize,
            errors,
            seed,
            series_of_load,
            cached_hour: None,
            cache,
        })
    }

    /// Writes the forecast of samples `k..k + horizon` into `out` (row-major horizon ×
    /// slots: slot s holds plant load `slot_load[s]`), as [`crate::DemandForecast::fill`].
    /// The profile must have `T_out` and the plant's loads.
    pub fn fill(
        &mut self,
        profile: &DayProfile,
        k: usize,
        horizon: usize,
        slot_load: &[usize],
        out: &mut [f64],
    ) -> Result<(), ForecastError> {
        let sph = self.samples_per_hour;
        let n_slots = slot_load.len();
        if out.len() != horizon * n_slots
            || profile.n_loads() != self.series_of_load.len()
            || slot_load.iter().any(|&i| i >= profile.n_loads())
        {
            return Err(param("fill", "the output, slots or profile do not fit the plant's loads"));
        }
        let hour = k / sph;
        if self.cached_hour != Some(hour) {
            self.issue(profile, hour)?;
            self.cached_hour = Some(hour);
        }
        let m = self.forecaster.names.len();
        let h = self.forecaster.config.horizon_h;
        let origin_next = hour.max(1);
        for j in 0..horizon {
            let lead = ((k + j) / sph + 1).saturating_sub(origin_next).clamp(1, h);
            for (slot, &i) in slot_load.iter().enumerate() {
                out[j * n_slots + slot] = self.cache[(lead - 1) * m + self.series_of_load[i]];
            }
        }
        Ok(())
    }

    fn issue(&mut self, profile: &DayProfile, hour: usize) -> Result<(), ForecastError> {
        let sph = self.samples_per_hour;
        let m = self.forecaster.names.len();
        let h = self.forecaster.config.horizon_h;
        let t_out = |hr: usize| {
            profile
                .t_out_c(hr * sph)
                .ok_or_else(|| param("profile", "the profile has no `T_out` column"))
        };
        // observed hours p0 ..= origin
        let origin = hour.saturating_sub(1);
        let p0 = (origin + 1).saturating_sub(LOOKBACK_H);
        let mut past_t = Vec::with_capacity(origin + 1 - p0);
        let mut past_kw = Vec::with_capacity((origin + 1 - p0) * m);
        let mut row = vec![0.0; m];
        for hr in p0..=origin {
            past_t.push(t_out(hr)?);
            row.fill(0.0);
            for (i, &s) in self.series_of_load.iter().enumerate() {
                let mean =
                    (0..sph).map(|q| profile.demand(hr * sph + q)[i]).sum::<f64>() / sph as f64;
                row[s] = mean;
                row[m - 1] += mean;
            }
            past_kw.extend_from_slice(&row);
        }
        let ahead = h + 23;
        let mut err = vec![0.0; ahead];
        self.errors.draw(self.seed, hour as u64, &mut err);
        let fc_t = (0..ahead)
            .map(|j| t_out(origin + 1 + j).map(|t| t + err[j]))
            .collect::<Result<Vec<_>, _>>()?;
        self.forecaster.forecast(
            hour_after(self.start, p0),
            &past_t,
            &past_kw,
            &fc_t,
            &mut self.cache,
        )
    }
}

/// A [`StepPolicy`] that gives `inner` the forecaster's demands over its horizon in place of
/// the scenario's forecast, so that [`crate::run_day_with`] runs a day on the forecaster
/// without any change to the runner: `decide` fills the horizon from
/// [`ModelDemandForecast::fill`] on the day's profile (the profile the day runs on) and hands
/// `inner` the same [`StepInput`] with these demands; everything else is `inner`'s.
pub struct WithDemandForecast<'a, P> {
    inner: P,
    hook: ModelDemandForecast,
    profile: &'a DayProfile,
    slots: Vec<usize>,
    demand_kw: Vec<f64>,
}

impl<'a, P: StepPolicy> WithDemandForecast<'a, P> {
    /// `inner` driven by `hook`'s forecasts of `profile`'s demands.
    pub fn new(inner: P, hook: ModelDemandForecast, profile: &'a DayProfile) -> Self {
        let slots = (0..profile.n_loads()).collect();
        WithDemandForecast { inner, hook, profile, slots, demand_kw: Vec::new() }
    }

    /// The wrapped policy.
    pub fn inner(&self) -> &P {
        &self.inner
    }
}

impl<P: StepPolicy> StepPolicy for WithDemandForecast<'_, P> {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn horizon_steps(&self) -> usize {
        self.inner.horizon_steps()
    }

    fn decide(&mut self, input: &StepInput<'_>) -> Result<Decision, ControlError> {
        let horizon = self.inner.horizon_steps();
        self.demand_kw.resize(horizon * self.slots.len(), 0.0);
        self.hook
            .fill(self.profile, input.sample, horizon, &self.slots, &mut self.demand_kw)
            .map_err(|e| ControlError::Policy {
                sample: input.sample,
                reason: format!("demand forecaster: {e}"),
            })?;
        let forecast = StepInput { demand_kw: &self.demand_kw, ..*input };
        self.inner.decide(&forecast)
    }

    fn observe(&mut self, obs: &Observation<'_>) -> Result<(), ControlError> {
        self.inner.observe(obs)
    }
}
