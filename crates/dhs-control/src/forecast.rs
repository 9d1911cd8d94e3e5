//! [`DemandForecast`]: the demands the NMPC is told over its horizon; [`HorizonForecast`],
//! the closed loop's choice between it and the day-ahead forecaster of `kind = "model"`.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use dhs_signals::weather::{LocalHour, Weather};

use crate::error::{ControlError, field_err};
use crate::forecaster::{DayAheadForecaster, ForecasterConfig, History, ModelDemandForecast};
use crate::profile::DayProfile;
use crate::scenario::{ForecastConfig, ForecastKind, Scenario};

#[cfg(test)]
mod tests;

/// The demand forecast of a closed-loop day: the profile's true demands, or each of them times
/// `1 + e` with `e ~ N(0, σ²)` drawn independently for every solve, horizon step and load
/// (clipped at zero demand), from a `ChaCha8Rng` seeded once per day.
#[derive(Debug, Clone)]
pub struct DemandForecast {
    config: ForecastConfig,
    rng: ChaCha8Rng,
    normal: Normal<f64>,
}

impl DemandForecast {
    /// A forecast with the scenario's kind and error level and its seed. The config must
    /// have been validated (`relative_std` in [0, 1)).
    pub fn new(config: ForecastConfig, seed: u64) -> DemandForecast {
        let sigma =
            if config.relative_std.is_finite() { config.relative_std.max(0.0) } else { 0.0 };
        DemandForecast {
            config,
            rng: ChaCha8Rng::seed_from_u64(seed),
            normal: Normal::new(0.0, sigma).unwrap_or_else(|_| unreachable!("σ >= 0 is finite")),
        }
    }

    /// Writes the forecast of samples `k..k + horizon` of `profile` into `out` (row-major
    /// horizon × slots): slot s holds the demand of plant load `slot_load[s]`.
    pub fn fill(
        &mut self,
        profile: &DayProfile,
        k: usize,
        horizon: usize,
        slot_load: &[usize],
        out: &mut [f64],
    ) {
        let n = slot_load.len();
        for j in 0..horizon {
            let d = profile.demand(k + j);
            for (slot, &i) in slot_load.iter().enumerate() {
                let e = match self.config.kind {
                    // `Model` is [`HorizonForecast`]'s; on its own this gives the truth.
                    ForecastKind::Perfect | ForecastKind::Model => 0.0,
                    ForecastKind::Multiplicative => self.normal.sample(&mut self.rng),
                };
                out[j * n + slot] = (d[i] * (1.0 + e)).max(0.0);
            }
        }
    }
}

/// The demands of the NMPC's horizon as the scenario's `[forecast]` chooses them: the truth or
/// its multiplicative error ([`DemandForecast`]), or the day-ahead forecaster
/// ([`ModelDemandForecast`]) fitted once before the run, so that the forecast of a sample
/// depends on the profile's sample index only and not on where the run started or on the
/// days before it in the run.
#[derive(Debug, Clone)]
pub(crate) enum HorizonForecast {
    /// `perfect` or `multiplicative`.
    Scenario(Box<DemandForecast>),
    /// `model`.
    Model(Box<ModelDemandForecast>),
}

impl HorizonForecast {
    /// The forecast of a validated scenario on `profile` (of the plant's `load_ids`,
    /// ascending).
    pub(crate) fn new(
        sc: &Scenario,
        profile: &DayProfile,
        load_ids: &[u32],
    ) -> Result<HorizonForecast, ControlError> {
        if sc.forecast.kind != ForecastKind::Model {
            return Ok(HorizonForecast::Scenario(Box::new(DemandForecast::new(
                sc.forecast,
                sc.seed,
            ))));
        }
        Ok(HorizonForecast::Model(Box::new(model_forecast(sc, profile, load_ids)?)))
    }

    /// Writes the forecast of samples `k..k + horizon` of `profile` (row-major horizon ×
    /// slots) as [`DemandForecast::fill`].
    pub(crate) fn fill(
        &mut self,
        profile: &DayProfile,
        k: usize,
        horizon: usize,
        slot_load: &[usize],
        out: &mut [f64],
    ) -> Result<(), ControlError> {
        match self {
            HorizonForecast::Scenario(f) => {
                f.fill(profile, k, horizon, slot_load, out);
                Ok(())
            }
            HorizonForecast::Model(f) => Ok(f.fill(profile, k, horizon, slot_load, out)?),
        }
    }
}

/// The local hour of the profile's first sample: `year` and the scenario's `start` (MM-DD),
/// midnight.
pub(crate) fn profile_start(sc: &Scenario) -> Result<LocalHour, ControlError> {
    let year = sc.forecast.year.ok_or_else(|| field_err("forecast.year", "required"))?;
    let parsed = sc.start.as_deref().and_then(|s| {
        let (m, d) = s.split_once('-')?;
        Some((m.parse::<u32>().ok()?, d.parse::<u32>().ok()?))
    });
    let (month, day) = parsed.ok_or_else(|| field_err("start", "expected a calendar day MM-DD"))?;
    Ok(LocalHour { year, month, day, hour: 0 })
}

/// The forecaster of `kind = "model"`: fitted on the hourly means of the profile's days
/// `0 .. fit_days` with its `T_out`, issuing from every hour of the run with the seeded
/// weather error.
fn model_forecast(
    sc: &Scenario,
    profile: &DayProfile,
    load_ids: &[u32],
) -> Result<ModelDemandForecast, ControlError> {
    let f = &sc.forecast;
    let fit_days = f.fit_days.ok_or_else(|| field_err("forecast.fit_days", "required"))?;
    let sph = sc.steps_per_hour();
    let steps_per_day = sc.ts_min.steps_per_day;
    let days = profile.days(steps_per_day).unwrap_or(0);
    if fit_days > days {
        return Err(field_err(
            "forecast.fit_days",
            format!("{fit_days} days to fit on, the profile has {days}"),
        ));
    }
    if profile.t_out_c(0).is_none() {
        return Err(field_err(
            "forecast.kind",
            "`model` needs the profile's outdoor temperature, a `T_out` column",
        ));
    }
    let start = profile_start(sc)?;
    let hours = fit_days * steps_per_day / sph;
    let n = profile.n_loads();
    let mut t_out = Vec::with_capacity(hours);
    let mut loads = Vec::with_capacity(hours * n);
    for hr in 0..hours {
        t_out.push(profile.t_out_c(hr * sph).unwrap_or_default());
        for i in 0..n {
            loads.push((0..sph).map(|q| profile.demand(hr * sph + q)[i]).sum::<f64>() / sph as f64);
        }
    }
    let names = load_ids.iter().map(|id| dhs_signals::Signal::P(*id).to_string()).collect();
    let history = History::from_loads(Weather::from_parts(start, None, t_out), names, &loads)?;
    let config = ForecasterConfig {
        horizon_h: f.model_horizon_h(),
        weather_input: true,
        holidays: f.holidays.unwrap_or(true),
    };
    let forecaster = DayAheadForecaster::fit(&history, hours, config)?;
    Ok(ModelDemandForecast::new(
        forecaster,
        start,
        load_ids,
        sc.tau_s,
        f.model_weather_error(),
        f.weather_seed.unwrap_or(sc.seed),
    )?)
}
