//! The model's prediction error along the applied closed-loop trajectory.
//!
//! The NMPC is only as good as its model's predictions over the horizon. After the day, from
//! every sample k the model is rolled out from the state estimate x̂(k) that the NMPC got,
//! driven by the inputs that were actually applied and the true demands (not the plan, which
//! changes from solve to solve), and its outputs after j steps are compared with the plant's
//! measured outputs of sample k + j. This separates model error from re-planning: it is the
//! error the NMPC would make if it kept its first plan, for any plan.

use rnn_core::SequenceModel;
use serde_json::{Value, json};

/// Horizon steps (1 = the first output of the horizon, `y(0) = g(x̂(k), u(k))`) reported.
pub(crate) const REPORTED_STEPS: [usize; 5] = [1, 6, 12, 36, 72];

/// Per-sample log of what the prediction needs: x̂(k), u(k) applied and y(k) measured, in
/// the model's units and order.
#[derive(Debug, Clone, Default)]
pub(crate) struct PredictionLog {
    n_x: usize,
    n_u: usize,
    n_y: usize,
    xs: Vec<f64>,
    us: Vec<f64>,
    ys: Vec<f64>,
}

impl PredictionLog {
    pub(crate) fn new(n_x: usize, n_u: usize, n_y: usize) -> PredictionLog {
        PredictionLog { n_x, n_u, n_y, ..PredictionLog::default() }
    }

    /// Appends sample k.
    pub(crate) fn push(&mut self, x_hat: &[f64], u: &[f64], y_meas: &[f64]) {
        debug_assert_eq!((x_hat.len(), u.len(), y_meas.len()), (self.n_x, self.n_u, self.n_y));
        self.xs.extend_from_slice(x_hat);
        self.us.extend_from_slice(u);
        self.ys.extend_from_slice(y_meas);
    }

    pub(crate) fn len(&self) -> usize {
        self.us.len() / self.n_u.max(1)
    }
}

/// RMS and mean (prediction − measurement) of a group of outputs at each horizon step.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct HorizonError {
    /// RMS error after j + 1 steps, j = 0..horizon.
    pub(crate) rms: Vec<f64>,
    /// Mean signed error (positive: the model predicts more than the plant shows).
    pub(crate) bias: Vec<f64>,
    /// Number of (start, output) pairs behind each entry.
    pub(crate) count: Vec<usize>,
}

/// Prediction errors of the supply temperatures (all loads pooled) and of T0r.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct PredictionError {
    pub(crate) ts: HorizonError,
    pub(crate) t0r: HorizonError,
}

/// Rolls the model out from every logged sample for up to `horizon` steps (as far as the log
/// reaches) and accumulates the errors of the rows `ts_rows` and `t0r_row` of y.
pub(crate) fn prediction_error<M: SequenceModel + ?Sized>(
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
        for j in 0..horizon.min(n - k) {
            let s = k + j;
            model.step(&x, &log.us[s * n_u..(s + 1) * n_u], &mut x_next, &mut y, &mut scratch);
            std::mem::swap(&mut x, &mut x_next);
            let meas = &log.ys[s * n_y..(s + 1) * n_y];
            for (group, rows) in [(0, ts_rows), (1, std::slice::from_ref(&t0r_row))] {
                let (sq, sum, count) = &mut sums[group];
                for &r in rows {
                    let e = y[r] - meas[r];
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
    /// The `summary.json` entry: the errors at [`REPORTED_STEPS`] (those within the horizon)
    /// and the RMS over the whole horizon, in K.
    pub(crate) fn to_json(&self) -> Value {
        let at = |v: &[f64]| -> Vec<Value> {
            REPORTED_STEPS
                .iter()
                .filter(|&&j| j <= v.len())
                .map(|&j| if v[j - 1].is_finite() { json!(v[j - 1]) } else { Value::Null })
                .collect()
        };
        let steps: Vec<usize> =
            REPORTED_STEPS.iter().copied().filter(|&j| j <= self.ts.rms.len()).collect();
        let overall = |h: &HorizonError| {
            let (sq, c) = h
                .rms
                .iter()
                .zip(&h.count)
                .filter(|(r, _)| r.is_finite())
                .fold((0.0, 0usize), |(s, n), (r, &c)| (s + r * r * c as f64, n + c));
            if c > 0 { json!((sq / c as f64).sqrt()) } else { Value::Null }
        };
        json!({
            "horizon_steps": steps,
            "ts_rms_k": at(&self.ts.rms),
            "ts_bias_k": at(&self.ts.bias),
            "t0r_rms_k": at(&self.t0r.rms),
            "t0r_bias_k": at(&self.t0r.bias),
            "ts_rms_horizon_k": overall(&self.ts),
            "t0r_rms_horizon_k": overall(&self.t0r),
        })
    }
}
