//! The model's prediction error on the validation block as quantiles per output
//! ([`ErrorQuantiles`], the `validation_error` entry of `model.json`): what a controller needs
//! to size a back-off of its constraints from the model itself.
//!
//! The model runs free on the validation block as for the identification metrics (zero state,
//! the block's measured inputs, the first `washout` samples dropped), and every output's error
//! `e(k) = ŷ(k) − y(k)` is taken in physical units (positive: the model predicts more than the
//! data show). Two statistics per output, each as quantiles at the levels
//! [`QUANTILE_LEVELS`]:
//!
//! ```text
//! free_run:  Q_p { e(k) }                               over the block
//! horizon:   Q_p { e(k + j) − e(k) : 1 <= j <= H }      over every start k of the block
//! ```
//!
//! `free_run` is the error a controller with an open-loop observer predicts with. `horizon`
//! is the error left after `j` steps when the error of the start is cancelled, which is what an
//! offset-free observer does in the limit of a perfect disturbance estimate (`d̂(k) = −e(k)`):
//! its prediction `ŷ(k + j) + d̂(k)` misses by `e(k + j) − e(k)`. `H` is
//! [`HORIZON_S`] in samples (the paper's NMPC horizon, 6 h). Quantiles interpolate linearly
//! between order statistics (Hyndman and Fan's type 7, NumPy's default).
//!
//! For a lower bound on an output, the margin at level p is `max(0, Q_p)`: with the model
//! over-predicting by at most `Q_p` in a share p of the samples, a prediction at the bound plus
//! `Q_p` keeps the plant at the bound.

use std::collections::BTreeMap;

use rnn_core::SequenceModel;
use serde::{Deserialize, Serialize};

use crate::data::free_run;
use crate::error::PiRnnError;

/// The probability levels of the recorded quantiles (both tails, for lower and upper bounds).
pub const QUANTILE_LEVELS: [f64; 9] = [0.01, 0.05, 0.1, 0.25, 0.5, 0.75, 0.9, 0.95, 0.99];

/// The horizon of the `horizon` statistic, s (the paper's NMPC horizon, 6 h).
pub const HORIZON_S: f64 = 6.0 * 3600.0;

/// H of the `horizon` statistic for sample time `tau_s`: [`HORIZON_S`] in samples, at least 1.
pub fn horizon_steps(tau_s: f64) -> usize {
    ((HORIZON_S / tau_s).round() as usize).max(1)
}

/// Quantiles of the prediction error per output, physical units (the `validation_error`
/// entry of `model.json`, `docs/formats.md` §5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ErrorQuantiles {
    /// The probability levels, ascending.
    pub levels: Vec<f64>,
    /// H of the `horizon` statistic, samples.
    pub horizon_steps: usize,
    /// Output name -> quantiles of the free-run error ŷ − y at `levels`.
    pub free_run: BTreeMap<String, Vec<f64>>,
    /// Output name -> quantiles of e(k + j) − e(k), 1 <= j <= H, at `levels`.
    pub horizon: BTreeMap<String, Vec<f64>>,
}

/// Which of the two statistics of [`ErrorQuantiles`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorStatistic {
    /// The free-run error (open-loop observer).
    FreeRun,
    /// The error growth over the horizon (offset-free observer).
    Horizon,
}

impl ErrorQuantiles {
    /// The statistics of a model on normalised signals: `u`, `y` row-major (`T × n_u`,
    /// `T × n_y`, normalised), `output_std` the outputs' scales (the error is multiplied by
    /// them), the first `washout` samples dropped, `horizon_steps` = H >= 1.
    pub fn compute<M: SequenceModel + ?Sized>(
        model: &M,
        outputs: &[String],
        output_std: &[f64],
        u: &[f64],
        y: &[f64],
        washout: usize,
        horizon_steps: usize,
    ) -> Result<ErrorQuantiles, PiRnnError> {
        let d = model.dims();
        if outputs.len() != d.n_y || output_std.len() != d.n_y {
            return Err(PiRnnError::Data { reason: "outputs do not match the model".into() });
        }
        if horizon_steps == 0 {
            return Err(PiRnnError::Data { reason: "error horizon of 0 steps".into() });
        }
        let pred = free_run(model, u, y, washout)?;
        let t = u.len() / d.n_u;
        let n = t - washout;
        let mut e = vec![0.0; n];
        let mut pool = Vec::with_capacity(n * horizon_steps.min(n));
        let mut free_run = BTreeMap::new();
        let mut horizon = BTreeMap::new();
        for (j, name) in outputs.iter().enumerate() {
            for (k, ek) in e.iter_mut().enumerate() {
                let r = (washout + k) * d.n_y + j;
                *ek = (pred[r] - y[r]) * output_std[j];
            }
            pool.clear();
            for k in 0..n {
                pool.extend(e[k + 1..n.min(k + 1 + horizon_steps)].iter().map(|v| v - e[k]));
            }
            let mut sorted = e.clone();
            free_run.insert(name.clone(), quantiles(&mut sorted, &QUANTILE_LEVELS)?);
            horizon.insert(name.clone(), quantiles(&mut pool, &QUANTILE_LEVELS)?);
        }
        Ok(ErrorQuantiles { levels: QUANTILE_LEVELS.to_vec(), horizon_steps, free_run, horizon })
    }

    /// The statistics of a normalised model described by `file` (its outputs, their training
    /// std, H from its sample time) on the normalised `u`, `y`, as the identification records
    /// them.
    pub fn for_file<M: SequenceModel + ?Sized>(
        model: &M,
        file: &crate::ModelFile,
        u: &[f64],
        y: &[f64],
        washout: usize,
    ) -> Result<ErrorQuantiles, PiRnnError> {
        let std = file.normalization(&file.outputs)?.std().to_vec();
        ErrorQuantiles::compute(
            model,
            &file.outputs,
            &std,
            u,
            y,
            washout,
            horizon_steps(file.tau_s),
        )
    }

    /// The quantile of `statistic` at `level` for `output`; `None` when the output or the
    /// level (to 1e-9) is not recorded.
    pub fn quantile(&self, statistic: ErrorStatistic, output: &str, level: f64) -> Option<f64> {
        let i = self.levels.iter().position(|l| (l - level).abs() < 1e-9)?;
        let map = match statistic {
            ErrorStatistic::FreeRun => &self.free_run,
            ErrorStatistic::Horizon => &self.horizon,
        };
        map.get(output)?.get(i).copied()
    }

    /// Checks the levels (ascending in (0, 1)), the horizon and that every output has one
    /// finite quantile per level in both statistics.
    pub fn validate(&self) -> Result<(), PiRnnError> {
        let bad = |reason: String| Err(PiRnnError::Data { reason });
        if self.levels.is_empty()
            || self.levels.iter().any(|l| !(*l > 0.0 && *l < 1.0))
            || self.levels.windows(2).any(|w| w[0] >= w[1])
        {
            return bad(format!("validation_error.levels {:?}: ascending in (0, 1)", self.levels));
        }
        if self.horizon_steps == 0 {
            return bad("validation_error.horizon_steps: must be >= 1".into());
        }
        for (what, map) in [("free_run", &self.free_run), ("horizon", &self.horizon)] {
            for (name, q) in map {
                if q.len() != self.levels.len() || q.iter().any(|v| !v.is_finite()) {
                    return bad(format!(
                        "validation_error.{what}.{name}: {} finite values expected",
                        self.levels.len()
                    ));
                }
            }
        }
        Ok(())
    }
}

/// Type-7 quantiles of `v` (sorted in place) at `levels`.
fn quantiles(v: &mut [f64], levels: &[f64]) -> Result<Vec<f64>, PiRnnError> {
    if v.is_empty() || v.iter().any(|x| !x.is_finite()) {
        return Err(PiRnnError::Data {
            reason: "prediction error not finite (or no samples)".into(),
        });
    }
    v.sort_unstable_by(f64::total_cmp);
    let last = (v.len() - 1) as f64;
    Ok(levels
        .iter()
        .map(|&p| {
            let h = p * last;
            let lo = h.floor() as usize;
            let hi = (lo + 1).min(v.len() - 1);
            v[lo] + (h - lo as f64) * (v[hi] - v[lo])
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn type7_quantiles_match_numpy() {
        // numpy.quantile([3, 1, 4, 1, 5, 9, 2, 6], [0.01, 0.5, 0.9]) = [1.0, 3.5, 6.9]
        let mut v = vec![3.0, 1.0, 4.0, 1.0, 5.0, 9.0, 2.0, 6.0];
        let q = quantiles(&mut v, &[0.01, 0.5, 0.9]).unwrap();
        for (a, b) in q.iter().zip([1.0, 3.5, 6.9]) {
            assert!((a - b).abs() < 1e-12, "{q:?}");
        }
        assert!(quantiles(&mut [], &[0.5]).is_err());
        assert!(quantiles(&mut [f64::NAN], &[0.5]).is_err());
    }
}
