//! The backtest of the `forecast` command ([`backtest`]): both forecasters (with and without the
//! weather input) fitted before a split and scored from every origin after it.

use super::{
    DayAheadForecaster, ForecastError, ForecasterConfig, History, LOOKBACK_H, WeatherErrorModel,
    param,
};

/// The scores of one forecaster over a test period.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Scores {
    /// Mean absolute percentage error of the network total over every origin and lead, %.
    pub mape_pct: f64,
    /// The same per lead hour 1 … horizon, %.
    pub mape_pct_by_lead: Vec<f64>,
    /// Per series (loads `P_<id>`, then `P_total`): MAPE over every origin and lead, %.
    pub mape_pct_by_load: Vec<(String, f64)>,
    /// Root-mean-square error of the total over every origin and lead, kW.
    pub rmse_total_kw: f64,
}

/// The backtest of [`backtest`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Backtest {
    /// Hours fitted (from the history's start to the split).
    pub fit_hours: usize,
    /// Forecast origins tested (every hour from the split's previous hour to the last whose
    /// horizon lies in the history).
    pub origins: usize,
    /// With the weather forecast as input.
    pub with_weather: Scores,
    /// Calendar and AR terms only.
    pub without_weather: Scores,
    /// Target values left out of the percentage errors because they are 0 kW (per series
    /// and lead, summed).
    pub zero_targets: usize,
}

/// Fits both forecasters (with and without weather input) on the hours before `split` and
/// tests them from every origin t = split − 1, split, … whose horizon ends in the history,
/// with the weather forecast of [`WeatherErrorModel::draw`] (stream = t) over the horizon
/// and the rest of the last target's day.
pub fn backtest(
    history: &History,
    split: usize,
    horizon_h: usize,
    holidays: bool,
    errors: &WeatherErrorModel,
    seed: u64,
) -> Result<Backtest, ForecastError> {
    errors.validate()?;
    let n = history.len();
    if split == 0 || split >= n {
        return Err(param("split", format!("hour {split} outside the history's 1 … {}", n - 1)));
    }
    let cfg = ForecasterConfig { horizon_h, weather_input: true, holidays };
    cfg.validate()?;
    if split + horizon_h > n {
        return Err(ForecastError::TooLittle {
            reason: format!(
                "{} hours after the split, at least the horizon of {horizon_h} needed",
                n - split
            ),
        });
    }
    let with = DayAheadForecaster::fit(history, split, cfg)?;
    let without =
        DayAheadForecaster::fit(history, split, ForecasterConfig { weather_input: false, ..cfg })?;
    let m = history.names.len();
    let origins: Vec<usize> = (split - 1..=n - 1 - horizon_h).collect();
    let ahead = horizon_h + 23;
    let mut err = vec![0.0; ahead];
    let mut fc_t = Vec::with_capacity(ahead);
    let mut out = vec![0.0; horizon_h * m];
    let mut past_kw = Vec::new();
    let mut acc = [Acc::new(horizon_h, m), Acc::new(horizon_h, m)];
    for &t in &origins {
        let p0 = (t + 1).saturating_sub(LOOKBACK_H);
        let n_ahead = ahead.min(n - 1 - t);
        errors.draw(seed, t as u64, &mut err[..n_ahead]);
        fc_t.clear();
        fc_t.extend((0..n_ahead).map(|j| history.t_out_c()[t + 1 + j] + err[j]));
        past_kw.clear();
        past_kw.extend_from_slice(&history.values_kw[p0 * m..(t + 1) * m]);
        for (model, a) in [&with, &without].into_iter().zip(acc.iter_mut()) {
            model.forecast(
                history.local_hour(p0),
                &history.t_out_c()[p0..=t],
                &past_kw,
                &fc_t,
                &mut out,
            )?;
            for lead in 1..=horizon_h {
                a.add(lead, history.values_kw(t + lead), &out[(lead - 1) * m..lead * m]);
            }
        }
    }
    let [a_with, a_without] = acc;
    Ok(Backtest {
        fit_hours: split,
        origins: origins.len(),
        zero_targets: a_with.zeros,
        with_weather: a_with.scores(&history.names),
        without_weather: a_without.scores(&history.names),
    })
}

/// Sums of absolute percentage and squared errors per lead and series.
struct Acc {
    m: usize,
    ape: Vec<f64>,
    count: Vec<usize>,
    sq_total: f64,
    n_total: usize,
    zeros: usize,
}

impl Acc {
    fn new(h: usize, m: usize) -> Acc {
        Acc { m, ape: vec![0.0; h * m], count: vec![0; h * m], sq_total: 0.0, n_total: 0, zeros: 0 }
    }

    fn add(&mut self, lead: usize, truth: &[f64], fc: &[f64]) {
        for s in 0..self.m {
            let i = (lead - 1) * self.m + s;
            if truth[s] > 0.0 {
                self.ape[i] += ((fc[s] - truth[s]) / truth[s]).abs();
                self.count[i] += 1;
            } else {
                self.zeros += 1;
            }
        }
        let d = fc[self.m - 1] - truth[self.m - 1];
        self.sq_total += d * d;
        self.n_total += 1;
    }

    fn scores(&self, names: &[String]) -> Scores {
        let m = self.m;
        let h = self.ape.len() / m;
        let pct = |sum: f64, c: usize| if c == 0 { 0.0 } else { 100.0 * sum / c as f64 };
        let by_lead: Vec<f64> =
            (0..h).map(|l| pct(self.ape[l * m + m - 1], self.count[l * m + m - 1])).collect();
        let by_load = names
            .iter()
            .enumerate()
            .map(|(s, name)| {
                let sum: f64 = (0..h).map(|l| self.ape[l * m + s]).sum();
                let c: usize = (0..h).map(|l| self.count[l * m + s]).sum();
                (name.clone(), pct(sum, c))
            })
            .collect();
        let sum: f64 = (0..h).map(|l| self.ape[l * m + m - 1]).sum();
        let c: usize = (0..h).map(|l| self.count[l * m + m - 1]).sum();
        Scores {
            mape_pct: pct(sum, c),
            mape_pct_by_lead: by_lead,
            mape_pct_by_load: by_load,
            rmse_total_kw: (self.sq_total / self.n_total.max(1) as f64).sqrt(),
        }
    }
}
