//! [`ts_margins`]: the back-off of the NMPC's lower supply-temperature bounds for a scenario
//! and a model ([`nmpc::TsMargins`]: fixed, or adaptive margins per load and lead bin started
//! from the model's validation-error quantiles), and [`MarginSummary`], the adaptive margins'
//! entry of `summary.json`.

use nmpc::TsMargins;
use serde::{Deserialize, Serialize};

use crate::error::ControlError;
use crate::runner::{ControlModel, ts_backoff};
use crate::scenario::{ObserverKind, Scenario};
use crate::wiring::ModelWiring;

/// Where the adaptive margins start: one value per load (controller order, K) and the level of
/// the model's quantile they were read at (`None`: `adaptive.initial_k`).
struct Start {
    initial_k: Vec<f64>,
    level: Option<f64>,
}

/// The initial adaptive margins: `max(0, Q_p)` of the model's validation error for each
/// load's `Ts` at the recorded level p nearest `adaptive.level` (the free-run statistic with
/// the open-loop observer, the horizon statistic with the others, as [`ts_backoff`]), or
/// `adaptive.initial_k` for every load when the model records no quantiles.
fn start(
    sc: &Scenario,
    m: &ControlModel,
    wiring: &ModelWiring,
    level: f64,
) -> Result<Start, ControlError> {
    let y_ts = &wiring.signal_map().y_ts;
    let Some(q) = m.validation_error.as_ref() else {
        let initial = sc.backoff.adaptive.map_or(0.0, |a| a.initial_k);
        return Ok(Start { initial_k: vec![initial; y_ts.len()], level: None });
    };
    let p = q
        .levels
        .iter()
        .copied()
        .min_by(|a, b| (a - level).abs().total_cmp(&(b - level).abs()))
        .ok_or_else(|| ControlError::Model {
            reason: "`validation_error` of model.json records no levels".into(),
        })?;
    let statistic = match sc.observer.kind {
        ObserverKind::OpenLoop => pi_rnn::ErrorStatistic::FreeRun,
        _ => pi_rnn::ErrorStatistic::Horizon,
    };
    let initial_k = y_ts
        .iter()
        .map(|&j| {
            let name = &m.outputs[j];
            q.quantile(statistic, name, p).map(|v| v.max(0.0)).ok_or_else(|| ControlError::Model {
                reason: format!("`validation_error` of model.json has no quantile for `{name}`"),
            })
        })
        .collect::<Result<_, _>>()?;
    Ok(Start { initial_k, level: Some(p) })
}

/// The back-off of the scenario's `[backoff]` for model `m`: the fixed back-off of
/// [`ts_backoff`] and, with `backoff.adaptive`, the adaptive margins over the NMPC's horizon,
/// started as the module doc says (controller order).
pub fn ts_margins(
    sc: &Scenario,
    m: &ControlModel,
    wiring: &ModelWiring,
) -> Result<TsMargins, ControlError> {
    let fixed = ts_backoff(sc, m, wiring)?;
    let nmpc_err = |source| ControlError::Nmpc { sample: None, source };
    let Some(cfg) = sc.backoff.adaptive else {
        return TsMargins::fixed(fixed).map_err(nmpc_err);
    };
    let s = start(sc, m, wiring, cfg.level)?;
    let dims = m.model.dims();
    let (rows, horizon) = (&wiring.signal_map().y_ts, sc.nmpc.horizon_steps);
    TsMargins::adaptive(cfg, dims, rows, horizon, fixed, &s.initial_k).map_err(nmpc_err)
}

/// The adaptive margins of a day (`summary.json`'s `ts_margins`, `docs/formats.md` §6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarginSummary {
    /// Coverage level of every margin (`backoff.adaptive.level`).
    pub level: f64,
    /// Level of the model's validation-error quantile the margins started from (`null`:
    /// `backoff.adaptive.initial_k`).
    pub initial_level: Option<f64>,
    /// The lead bins, inclusive `[first, last]` leads (1 = the first horizon step).
    pub lead_bins: Vec<[usize; 2]>,
    /// The initial margin of each load (ascending id), K.
    pub initial_k_by_load: Vec<f64>,
    /// The margins at the end of the day, per load (ascending id) and bin, K.
    pub final_k_by_load: Vec<Vec<f64>>,
    /// Mean margin per bin over the test day's samples and the loads, K.
    pub mean_k_by_bin: Vec<f64>,
    /// Share of the test day's residuals above their margin, per bin (`null` where none was
    /// compared).
    pub miss_rate_by_bin: Vec<Option<f64>>,
}

/// The summary of `margins` at the end of a day (`None` for a fixed back-off), by load.
pub(crate) fn margin_summary(
    sc: &Scenario,
    m: &ControlModel,
    wiring: &ModelWiring,
    margins: &TsMargins,
) -> Result<Option<MarginSummary>, ControlError> {
    let Some(cfg) = sc.backoff.adaptive else { return Ok(None) };
    let s = start(sc, m, wiring, cfg.level)?;
    let n_y = m.model.dims().n_y;
    let y_ts = &wiring.signal_map().y_ts;
    // A controller-order vector by load (ascending id).
    let by_load = |v: &[f64]| {
        let mut by_output = vec![f64::NAN; n_y];
        for (&j, &b) in y_ts.iter().zip(v) {
            by_output[j] = b;
        }
        wiring.ts_by_load(&by_output)
    };
    let n = y_ts.len().max(1);
    let bins_final: Vec<Vec<f64>> = margins.margins_k().chunks(n).map(by_load).collect();
    let n_loads = bins_final.first().map_or(0, Vec::len);
    let final_k_by_load = (0..n_loads).map(|i| bins_final.iter().map(|b| b[i]).collect()).collect();
    let mean = margins.mean_margins_k();
    Ok(Some(MarginSummary {
        level: cfg.level,
        initial_level: s.level,
        lead_bins: margins.bins().iter().map(|&(a, b)| [a, b]).collect(),
        initial_k_by_load: by_load(&s.initial_k),
        final_k_by_load,
        mean_k_by_bin: mean.chunks(n).map(|c| c.iter().sum::<f64>() / c.len() as f64).collect(),
        miss_rate_by_bin: margins
            .miss_counts()
            .iter()
            .map(|&(seen, missed)| (seen > 0).then(|| missed as f64 / seen as f64))
            .collect(),
    }))
}
