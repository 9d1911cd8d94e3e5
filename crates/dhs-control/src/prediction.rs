//! The model's prediction error along the applied closed-loop trajectory.
//!
//! The NMPC is only as good as its model's predictions over the horizon. After the day, from
//! every sample k the model is rolled out from the state estimate x̂(k) that the NMPC got
//! (plus, with an offset-free observer, the output disturbances d̂(k) it predicted with),
//! driven by the inputs that were actually applied and the true demands (not the plan, which
//! changes from solve to solve), and its outputs after j steps are compared with the plant's
//! measured outputs of sample k + j. This separates model error from re-planning: it is the
//! error the NMPC would make if it kept its first plan, for any plan.

use rnn_core::SequenceModel;
use serde::{Deserialize, Serialize};

/// Horizon steps (1 = the first output of the horizon, `y(0) = g(x̂(k), u(k))`) reported.
pub const REPORTED_STEPS: [usize; 5] = [1, 6, 12, 36, 72];

/// Per-sample log of what the prediction needs: x̂(k), the output offset d̂(k) (zero
/// without an offset-free observer), u(k) applied and y(k) measured, in the model's units and
/// order.
#[derive(Debug, Clone, Default)]
pub struct PredictionLog {
    n_x: usize,
    n_u: usize,
    n_y: usize,
    xs: Vec<f64>,
    ds: Vec<f64>,
    us: Vec<f64>,
    ys: Vec<f64>,
}

impl PredictionLog {
    /// An empty log for a model of these dimensions.
    pub fn new(n_x: usize, n_u: usize, n_y: usize) -> PredictionLog {
        PredictionLog { n_x, n_u, n_y, ..PredictionLog::default() }
    }

    /// Appends sample k.
    pub fn push(&mut self, x_hat: &[f64], offset: &[f64], u: &[f64], y_meas: &[f64]) {
        debug_assert_eq!((x_hat.len(), u.len(), y_meas.len()), (self.n_x, self.n_u, self.n_y));
        debug_assert_eq!(offset.len(), self.n_y);
        self.xs.extend_from_slice(x_hat);
        self.ds.extend_from_slice(offset);
        self.us.extend_from_slice(u);
        self.ys.extend_from_slice(y_meas);
    }

    /// Samples logged.
    pub fn len(&self) -> usize {
        self.us.len() / self.n_u.max(1)
    }

    /// Whether nothing is logged.
    pub fn is_empty(&self) -> bool {
        self.us.is_empty()
    }
}

/// RMS and mean (prediction − measurement) of a group of outputs at each horizon step.
#[derive(Debug, Clone, PartialEq)]
pub struct HorizonError {
    /// RMS error after j + 1 steps, j = 0..horizon.
    pub rms: Vec<f64>,
    /// Mean signed error (positive: the model predicts more than the plant shows).
    pub bias: Vec<f64>,
    /// Number of (start, output) pairs behind each entry.
    pub count: Vec<usize>,
}

/// Prediction errors of the supply temperatures (all loads pooled) and of T0r.
#[derive(Debug, Clone, PartialEq)]
pub struct PredictionError {
    /// Load supply temperatures, all loads pooled.
    pub ts: HorizonError,
    /// Return temperature at the station.
    pub t0r: HorizonError,
}

/// Rolls the model out from every logged sample for up to `horizon` steps (as far as the log
/// reaches) and accumulates the errors of the rows `ts_rows` and `t0r_row` of y.
pub fn prediction_error<M: SequenceModel + ?Sized>(
    model: &M,
    log: &PredictionLog,
    horizon: usize,
    ts_rows: &[usize],
    t0r_row: usize,
) -> PredictionError {
    let (n_x, n_u, n_y) = (log.n_x, log.n_u, log.n_y);
    let zero = || (vec![0.0; horizon], vec![0.0; horizon], vec![0usize; horizon]);
    let mut sums = [zero(), zero()];
    let mut x = vec![0.0; n_x];
    let mut x_next = vec![0.0; n_x];
    let mut y = vec![0.0; n_y];
    let mut scratch = vec![0.0; model.scratch_len()];
    let n = log.len();
    for k in 0..n {
        x.copy_from_slice(&log.xs[k * n_x..(k + 1) * n_x]);
        let offset = &log.ds[k * n_y..(k + 1) * n_y];
        for j in 0..horizon.min(n - k) {
            let s = k + j;
            model.step(&x, &log.us[s * n_u..(s + 1) * n_u], &mut x_next, &mut y, &mut scratch);
            std::mem::swap(&mut x, &mut x_next);
            let meas = &log.ys[s * n_y..(s + 1) * n_y];
            for (group, rows) in [(0, ts_rows), (1, std::slice::from_ref(&t0r_row))] {
                let (sq, sum, count) = &mut sums[group];
                for &r in rows {
                    let e = y[r] + offset[r] - meas[r];
                    sq[j] += e * e;
                    sum[j] += e;
                    count[j] += 1;
                }
            }
        }
    }
    let finish = |(sq, sum, count): &(Vec<f64>, Vec<f64>, Vec<usize>)| {
        let per = |v: &Vec<f64>, f: fn(f64) -> f64| {
            v.iter()
                .zip(count)
                .map(|(a, &c)| if c > 0 { f(a / c as f64) } else { f64::NAN })
                .collect()
        };
        HorizonError { rms: per(sq, f64::sqrt), bias: per(sum, |v| v), count: count.clone() }
    };
    PredictionError { ts: finish(&sums[0]), t0r: finish(&sums[1]) }
}

impl PredictionError {
    /// The `summary.json` entry: the errors at [`REPORTED_STEPS`] (those within the horizon;
    /// `None` where no start reached that far) and the RMS over the whole horizon, in K.
    pub fn summary(&self) -> PredictionSummary {
        let steps: Vec<usize> =
            REPORTED_STEPS.iter().copied().filter(|&j| j <= self.ts.rms.len()).collect();
        let at = |v: &[f64]| -> Vec<Option<f64>> {
            steps.iter().map(|&j| Some(v[j - 1]).filter(|x| x.is_finite())).collect()
        };
        let overall = |h: &HorizonError| {
            let (sq, c) = h
                .rms
                .iter()
                .zip(&h.count)
                .filter(|(r, _)| r.is_finite())
                .fold((0.0, 0usize), |(s, n), (r, &c)| (s + r * r * c as f64, n + c));
            (c > 0).then(|| (sq / c as f64).sqrt())
        };
        PredictionSummary {
            horizon_steps: steps.clone(),
            ts_rms_k: at(&self.ts.rms),
            ts_bias_k: at(&self.ts.bias),
            t0r_rms_k: at(&self.t0r.rms),
            t0r_bias_k: at(&self.t0r.bias),
            ts_rms_horizon_k: overall(&self.ts),
            t0r_rms_horizon_k: overall(&self.t0r),
        }
    }
}

/// The prediction errors of a day at a few horizon steps (the `prediction` entry of
/// `summary.json`), in K; entries are `null` where no start reached that step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PredictionSummary {
    /// The horizon steps reported (1 = the first output of the horizon).
    pub horizon_steps: Vec<usize>,
    /// RMS error of the load supply temperatures (all loads pooled) at those steps.
    pub ts_rms_k: Vec<Option<f64>>,
    /// Mean signed error (model − plant) of the load supply temperatures.
    pub ts_bias_k: Vec<Option<f64>>,
    /// RMS error of T0r.
    pub t0r_rms_k: Vec<Option<f64>>,
    /// Mean signed error of T0r.
    pub t0r_bias_k: Vec<Option<f64>>,
    /// RMS error of the supply temperatures over the whole horizon.
    #[serde(deserialize_with = "crate::summary::present_or_null")]
    pub ts_rms_horizon_k: Option<f64>,
    /// RMS error of T0r over the whole horizon.
    #[serde(deserialize_with = "crate::summary::present_or_null")]
    pub t0r_rms_horizon_k: Option<f64>,
}
