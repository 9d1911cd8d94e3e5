//! [`TsMargins`]: the back-off of the NMPC's lower bounds on the load supply temperatures, per
//! load and per lead step of the horizon: fixed, or adapted online from the prediction errors
//! the closed loop observes on the plant.
//!
//! The controller gets, for horizon step `j = 0..N−1` and load `i`,
//!
//! ```text
//! Ts_min,i(k + j) = schedule(k + j) + b_i + m_i(j + 1)
//! ```
//!
//! with `b_i` a fixed back-off ([`TsMargins::fixed`]) and `m_i(ℓ)` the adaptive margin of load
//! `i` at lead `ℓ` (zero for a fixed back-off): horizon step `j` is predicted `ℓ = j + 1`
//! samples ahead of the measurement it is compared with.
//!
//! # Lead predictors
//!
//! At every sample `k`, before the observer's update, [`TsMargins::observe`] starts a branch
//! from the estimate the NMPC predicts with, `x̂(k|k−1)` and the output disturbances `d̂(k)`
//! (zero for the observers without them), and advances every live branch by one model step
//! with the applied input `u(k)` (the applied T0s and the measured demands):
//!
//! ```text
//! x_s ← f(x_s, u(k)),   ŷ_s = g(x_s, u(k)) + d̂(s),   ℓ = k − s + 1,
//! e_i(ℓ) = ŷ_s,Ts_i − y_meas,Ts_i(k)            (shortfall positive: the plant below the prediction)
//! ```
//!
//! for the branch `s` started `ℓ − 1` samples ago; a branch is dropped at lead `N`. So
//! `e_i(ℓ)` is the error of the NMPC's prediction of horizon step `ℓ − 1` had it kept the
//! inputs that were then applied, and `e_i(1)` is minus the offset-free observer's innovation.
//! That is one model step per live branch and sample, `O(N)`, and branches whose states are
//! equal to the bit share one step: with the open-loop and offset-free observers the state
//! does not depend on the measurements, every branch holds the same state, and one model step
//! per sample suffices.
//!
//! # Lead bins
//!
//! The leads are grouped into bins whose widths double, `1 | 2–3 | 4–6 | 7–12 | 13–24 |
//! 25–48 | 49–96 | …` (the last cut at `N`; [`lead_bins`]), one margin per load and bin: the
//! error one step ahead is far smaller than six hours ahead, and a bin pools enough residuals
//! per sample to keep the statistics dense.
//!
//! # The update: adaptive conformal quantile tracking
//!
//! Each margin tracks the `(1 − α)` quantile of its residuals online (Gibbs and Candès 2021,
//! adaptive conformal inference, in the quantile-tracking form of Angelopoulos, Candès and
//! Tibshirani 2023), on a log scale so that one gain serves models whose errors differ by an
//! order of magnitude: after each sample, with `f` the share of the bin's leads observed at
//! that sample whose residual exceeds the margin,
//!
//! ```text
//! m ← clamp( m · exp(γ (f − α)),  m_min,  m_max )
//! ```
//!
//! A sample of misses raises the margin by `exp(γ(1 − α))`, one of hits lowers it by
//! `exp(−γα)`. While the clamp is not active above, summing the update over `T` samples gives
//! the guarantee of the method, for any error sequence:
//! `mean(f) − α ≤ ln(m_max / m_min) / (γ T)`, so the long-run share of misses is at most α,
//! per load and bin (per-step coverage `1 − α`, not a joint coverage of the horizon, which
//! would need `α / N` per step and margins at the far tail). Each margin starts at a given
//! value (for a model file, its validation-error quantile at the level nearest `1 − α`, in
//! `dhs-control`).
//!
//! # State
//!
//! [`MarginState`] (serde) holds everything that determines the margins' future: the margins,
//! the live branches and the miss counts; [`TsMargins::from_state`] rebuilds the same object,
//! so a controller restarted from a saved state produces the same margins to the bit.

use std::collections::VecDeque;

use rnn_core::{ModelDims, SequenceModel};
use serde::{Deserialize, Serialize};

use crate::error::NmpcError;

#[cfg(test)]
mod tests;

/// The adaptive margins' settings (`[backoff] adaptive = { ... }` of a scenario).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdaptiveConfig {
    /// Coverage level `1 − α` of every margin, in [0.5, 0.999]. Default 0.95.
    pub level: f64,
    /// Gain γ of the log-scale update, in (0, 5]. Default 0.5 (a sample of hits lowers a
    /// margin by 2.5 % at level 0.95, one of misses raises it by 61 %).
    pub gain: f64,
    /// Smallest margin, K, in (0, max_k]. Default 0.02.
    pub min_k: f64,
    /// Largest margin, K, in [min_k, 50]. Default 10.
    pub max_k: f64,
    /// Initial margin of every load and lead, K, in [min_k, max_k], when the model gives none
    /// (a model file without validation-error quantiles). Default 1.
    pub initial_k: f64,
}

impl Default for AdaptiveConfig {
    fn default() -> AdaptiveConfig {
        AdaptiveConfig { level: 0.95, gain: 0.5, min_k: 0.02, max_k: 10.0, initial_k: 1.0 }
    }
}

/// Largest margin or back-off, K.
pub const MAX_MARGIN_K: f64 = 50.0;

impl AdaptiveConfig {
    /// Range checks; the error names the field.
    pub fn validate(&self) -> Result<(), NmpcError> {
        let bad =
            |field: &'static str, reason: String| Err(NmpcError::InvalidConfig { field, reason });
        if !(self.level.is_finite() && (0.5..=0.999).contains(&self.level)) {
            return bad("level", format!("must be in [0.5, 0.999], got {}", self.level));
        }
        if !(self.gain.is_finite() && self.gain > 0.0 && self.gain <= 5.0) {
            return bad("gain", format!("must be in (0, 5], got {}", self.gain));
        }
        if !(self.max_k.is_finite() && self.max_k > 0.0 && self.max_k <= MAX_MARGIN_K) {
            return bad("max_k", format!("must be in (0, {MAX_MARGIN_K}] K, got {}", self.max_k));
        }
        if !(self.min_k.is_finite() && self.min_k > 0.0 && self.min_k <= self.max_k) {
            return bad(
                "min_k",
                format!("must be in (0, max_k = {}] K, got {}", self.max_k, self.min_k),
            );
        }
        if !(self.initial_k.is_finite() && (self.min_k..=self.max_k).contains(&self.initial_k)) {
            return bad(
                "initial_k",
                format!(
                    "must be in [min_k, max_k] = [{}, {}] K, got {}",
                    self.min_k, self.max_k, self.initial_k
                ),
            );
        }
        Ok(())
    }

    /// The miss rate α = 1 − level.
    pub fn alpha(&self) -> f64 {
        1.0 - self.level
    }
}

/// The lead bins of a horizon of `horizon` steps: inclusive `(first, last)` leads, widths
/// doubling (`1`, `2–3`, `4–6`, `7–12`, `13–24`, ...), the last bin ending at `horizon`.
pub fn lead_bins(horizon: usize) -> Vec<(usize, usize)> {
    let mut bins = Vec::new();
    let (mut first, mut last) = (1, 1);
    while first <= horizon {
        bins.push((first, last.min(horizon)));
        first = last + 1;
        last = if last == 1 { 3 } else { 2 * last };
    }
    bins
}

/// One lead predictor: the model state started `age` samples ago and the supply-temperature
/// disturbances it predicts with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Branch {
    /// Model state, length n_x.
    pub x: Vec<f64>,
    /// Output disturbance of each supply temperature held by the branch, controller order, K.
    pub ts_offset: Vec<f64>,
}

/// The adaptive part of [`MarginState`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptiveState {
    /// The settings.
    pub config: AdaptiveConfig,
    /// Model dimensions the branches step with: n_x, n_u, n_y.
    pub dims: [usize; 3],
    /// Rows of the model's outputs that are the loads' supply temperatures (controller order).
    pub ts_rows: Vec<usize>,
    /// Horizon N, samples: the longest lead.
    pub horizon: usize,
    /// Margin of each bin and load, K, bin-major (`[bin][load]`).
    pub margin_k: Vec<f64>,
    /// Live branches, oldest first (the newest at the back has lead 1 at its next step).
    pub branches: VecDeque<Branch>,
    /// Residuals compared with each bin's and load's margin since the last count reset.
    pub observed: Vec<u64>,
    /// Of those, the residuals above the margin (misses).
    pub missed: Vec<u64>,
    /// Sum of each margin over the samples since the last count reset (the margins in effect
    /// at each sample, before its update), K.
    pub margin_sum_k: Vec<f64>,
    /// Samples since the last count reset.
    pub samples: u64,
}

/// Everything that determines a [`TsMargins`]' future; serialise it with the controller's
/// state and rebuild with [`TsMargins::from_state`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarginState {
    /// Fixed back-off of each load, K (controller order).
    pub fixed_k: Vec<f64>,
    /// The adaptive margins, if any.
    pub adaptive: Option<AdaptiveState>,
}

/// Buffers of the branch steps (not state).
#[derive(Debug, Clone, Default)]
struct Scratch {
    x_next: Vec<f64>,
    y: Vec<f64>,
    model: Vec<f64>,
    /// The state before the previous branch's step, and that step's results.
    last_x: Vec<f64>,
    last_x_next: Vec<f64>,
    last_y: Vec<f64>,
    /// Misses and residuals counted at this sample, per bin and load.
    miss: Vec<u32>,
    seen: Vec<u32>,
    /// Residuals of the last sample, K, lead-major (`[lead − 1][load]`).
    residuals: Vec<f64>,
    /// The branch dropped last, reused for the next one (no allocation per sample).
    spare: Option<Branch>,
}

/// The back-off of each load's lower supply-temperature bound at every horizon step (module
/// doc): fixed, or fixed plus adaptive margins per load and lead bin.
#[derive(Debug, Clone)]
pub struct TsMargins {
    state: MarginState,
    bins: Vec<(usize, usize)>,
    scratch: Scratch,
}

fn check_finite(what: &'static str, v: &[f64]) -> Result<(), NmpcError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(NmpcError::NonFinite { what, index }),
        None => Ok(()),
    }
}

fn check_len(what: &'static str, expected: usize, got: usize) -> Result<(), NmpcError> {
    if expected == got { Ok(()) } else { Err(NmpcError::DimensionMismatch { what, expected, got }) }
}

fn check_fixed(fixed_k: &[f64]) -> Result<(), NmpcError> {
    check_finite("fixed back-off", fixed_k)?;
    if let Some(v) = fixed_k.iter().find(|v| **v < 0.0) {
        return Err(NmpcError::InvalidConfig {
            field: "ts_backoff",
            reason: format!("{v} K: every back-off must be >= 0"),
        });
    }
    Ok(())
}

impl TsMargins {
    /// A fixed back-off `fixed_k[i]` of load i (controller order, K, each finite and >= 0).
    pub fn fixed(fixed_k: Vec<f64>) -> Result<TsMargins, NmpcError> {
        check_fixed(&fixed_k)?;
        Ok(TsMargins {
            state: MarginState { fixed_k, adaptive: None },
            bins: Vec::new(),
            scratch: Scratch::default(),
        })
    }

    /// Fixed back-offs plus adaptive margins for a model of dimensions `dims` whose outputs
    /// `ts_rows` are the loads' supply temperatures (controller order), over a horizon of
    /// `horizon` steps; every margin starts at `initial_k[i]` for load i (clamped to
    /// `[min_k, max_k]`).
    pub fn adaptive(
        config: AdaptiveConfig,
        dims: ModelDims,
        ts_rows: &[usize],
        horizon: usize,
        fixed_k: Vec<f64>,
        initial_k: &[f64],
    ) -> Result<TsMargins, NmpcError> {
        config.validate()?;
        let n = ts_rows.len();
        check_len("fixed back-off (one per load)", n, fixed_k.len())?;
        check_len("initial margins (one per load)", n, initial_k.len())?;
        check_finite("initial margins", initial_k)?;
        if horizon == 0 {
            return Err(NmpcError::InvalidConfig {
                field: "horizon_steps",
                reason: "the margins need a horizon of at least 1 step".into(),
            });
        }
        let bins = lead_bins(horizon);
        let margin_k = (0..bins.len())
            .flat_map(|_| initial_k.iter().map(|v| v.clamp(config.min_k, config.max_k)))
            .collect();
        let adaptive = AdaptiveState {
            config,
            dims: [dims.n_x, dims.n_u, dims.n_y],
            ts_rows: ts_rows.to_vec(),
            horizon,
            margin_k,
            branches: VecDeque::with_capacity(horizon),
            observed: vec![0; bins.len() * n],
            missed: vec![0; bins.len() * n],
            margin_sum_k: vec![0.0; bins.len() * n],
            samples: 0,
        };
        TsMargins::from_state(MarginState { fixed_k, adaptive: Some(adaptive) })
    }

    /// Rebuilds the margins from a saved state (checked for consistency).
    pub fn from_state(state: MarginState) -> Result<TsMargins, NmpcError> {
        check_fixed(&state.fixed_k)?;
        let mut bins = Vec::new();
        if let Some(a) = &state.adaptive {
            a.config.validate()?;
            let n = a.ts_rows.len();
            check_len("fixed back-off (one per load)", n, state.fixed_k.len())?;
            let [n_x, _, n_y] = a.dims;
            if let Some(&index) = a.ts_rows.iter().find(|&&r| r >= n_y) {
                return Err(NmpcError::SignalIndex { what: "margin ts_rows", index, len: n_y });
            }
            if a.horizon == 0 {
                return Err(NmpcError::InvalidConfig {
                    field: "horizon_steps",
                    reason: "the margins need a horizon of at least 1 step".into(),
                });
            }
            bins = lead_bins(a.horizon);
            let cells = bins.len() * n;
            check_len("margins (bins × loads)", cells, a.margin_k.len())?;
            check_len("margin counts (bins × loads)", cells, a.observed.len())?;
            check_len("margin counts (bins × loads)", cells, a.missed.len())?;
            check_len("margin sums (bins × loads)", cells, a.margin_sum_k.len())?;
            check_finite("margins", &a.margin_k)?;
            if a.branches.len() > a.horizon {
                return Err(NmpcError::DimensionMismatch {
                    what: "margin branches (at most the horizon)",
                    expected: a.horizon,
                    got: a.branches.len(),
                });
            }
            for b in &a.branches {
                check_len("margin branch state", n_x, b.x.len())?;
                check_len("margin branch offsets (one per load)", n, b.ts_offset.len())?;
                check_finite("margin branch state", &b.x)?;
                check_finite("margin branch offsets", &b.ts_offset)?;
            }
        }
        Ok(TsMargins { state, bins, scratch: Scratch::default() })
    }

    /// The state (serialise it to save the margins).
    pub fn state(&self) -> &MarginState {
        &self.state
    }

    /// Number of loads.
    pub fn n_loads(&self) -> usize {
        self.state.fixed_k.len()
    }

    /// The lead bins of the adaptive margins (empty for a fixed back-off).
    pub fn bins(&self) -> &[(usize, usize)] {
        &self.bins
    }

    /// The whole back-off of load `load` at lead `lead` (1 = horizon step 0), K. Panics if
    /// `load >= n_loads()` (a dimension misuse).
    pub fn backoff_k(&self, load: usize, lead: usize) -> f64 {
        let fixed = self.state.fixed_k[load];
        match &self.state.adaptive {
            Some(a) => fixed + a.margin_k[self.bin_of(lead) * self.n_loads() + load],
            None => fixed,
        }
    }

    /// The bin of lead `lead` (leads beyond the horizon fall in the last bin).
    fn bin_of(&self, lead: usize) -> usize {
        self.bins.iter().position(|&(_, last)| lead <= last).unwrap_or(self.bins.len() - 1)
    }

    /// The adaptive margins, K, bin-major (`[bin][load]`, bins of [`TsMargins::bins`]); empty
    /// for a fixed back-off.
    pub fn margins_k(&self) -> &[f64] {
        self.state.adaptive.as_ref().map_or(&[], |a| &a.margin_k)
    }

    /// Per bin: residuals compared and misses since construction or the last
    /// [`TsMargins::reset_counts`], summed over the loads.
    pub fn miss_counts(&self) -> Vec<(u64, u64)> {
        let Some(a) = &self.state.adaptive else { return Vec::new() };
        let n = self.n_loads().max(1);
        a.observed
            .chunks(n)
            .zip(a.missed.chunks(n))
            .map(|(o, m)| (o.iter().sum(), m.iter().sum()))
            .collect()
    }

    /// The residuals `e_i(ℓ)` of the last [`TsMargins::observe`], K, lead-major
    /// (`[ℓ − 1][load]`, for the leads of the branches then live); empty for a fixed
    /// back-off and before the first sample.
    pub fn last_residuals_k(&self) -> &[f64] {
        &self.scratch.residuals
    }

    /// Mean of each adaptive margin over the samples since construction or the last
    /// [`TsMargins::reset_counts`], K, bin-major; empty for a fixed back-off or before the
    /// first sample.
    pub fn mean_margins_k(&self) -> Vec<f64> {
        match &self.state.adaptive {
            Some(a) if a.samples > 0 => {
                a.margin_sum_k.iter().map(|s| s / a.samples as f64).collect()
            }
            _ => Vec::new(),
        }
    }

    /// Restarts the miss counts and the margins' means (the margins and branches are kept).
    pub fn reset_counts(&mut self) {
        if let Some(a) = &mut self.state.adaptive {
            a.observed.fill(0);
            a.missed.fill(0);
            a.margin_sum_k.fill(0.0);
            a.samples = 0;
        }
    }

    /// The lower bounds of the NMPC: `out[j n + i] = schedule[j] + backoff_k(i, j + 1)` for
    /// horizon step j and load i (`out` of length `schedule.len() × n_loads`, the layout of
    /// [`crate::SolveInput::ts_min_c`]).
    pub fn tighten(&self, schedule: &[f64], out: &mut [f64]) -> Result<(), NmpcError> {
        let n = self.n_loads();
        check_len("tightened Ts bounds (horizon × loads)", schedule.len() * n, out.len())?;
        for (j, (row, &lo)) in out.chunks_exact_mut(n.max(1)).zip(schedule).enumerate() {
            for (i, v) in row.iter_mut().enumerate() {
                *v = lo + self.backoff_k(i, j + 1);
            }
        }
        Ok(())
    }

    /// One sample of the lead predictors and the margin update (module doc), called before the
    /// observer's update of sample k: `x_hat` = x̂(k|k−1) and `offset` = d̂(k) (one per model
    /// output; `None` for observers without disturbances) as the NMPC got them, `u` the applied
    /// input of sample k and `y_meas` the outputs measured at its end. A no-op for a fixed
    /// back-off.
    pub fn observe<M: SequenceModel + ?Sized>(
        &mut self,
        model: &M,
        x_hat: &[f64],
        offset: Option<&[f64]>,
        u: &[f64],
        y_meas: &[f64],
    ) -> Result<(), NmpcError> {
        let Some(a) = &mut self.state.adaptive else { return Ok(()) };
        let d = model.dims();
        let [n_x, n_u, n_y] = a.dims;
        check_len("margin model n_x", n_x, d.n_x)?;
        check_len("margin model n_u", n_u, d.n_u)?;
        check_len("margin model n_y", n_y, d.n_y)?;
        check_len("margin x_hat", n_x, x_hat.len())?;
        check_len("margin input u", n_u, u.len())?;
        check_len("margin measurement y", n_y, y_meas.len())?;
        check_finite("margin x_hat", x_hat)?;
        check_finite("margin input u", u)?;
        check_finite("margin measurement y", y_meas)?;
        if let Some(o) = offset {
            check_len("margin offset (one per output)", n_y, o.len())?;
            check_finite("margin offset", o)?;
        }
        let n = a.ts_rows.len();
        let s = &mut self.scratch;
        s.x_next.resize(n_x, 0.0);
        s.y.resize(n_y, 0.0);
        s.model.resize(model.scratch_len(), 0.0);
        s.last_x.resize(n_x, 0.0);
        s.last_x_next.resize(n_x, 0.0);
        s.last_y.resize(n_y, 0.0);
        s.miss.clear();
        s.miss.resize(self.bins.len() * n, 0);
        s.seen.clear();
        s.seen.resize(self.bins.len() * n, 0);
        s.residuals.clear();
        // The branch of sample k.
        if a.branches.len() == a.horizon {
            s.spare = a.branches.pop_front();
        }
        let mut fresh = s.spare.take().unwrap_or_else(|| Branch { x: vec![], ts_offset: vec![] });
        fresh.x.clear();
        fresh.x.extend_from_slice(x_hat);
        fresh.ts_offset.clear();
        fresh.ts_offset.extend(a.ts_rows.iter().map(|&r| offset.map_or(0.0, |o| o[r])));
        a.branches.push_back(fresh);
        let live = a.branches.len();
        s.residuals.resize(live * n, 0.0);
        let mut have_last = false;
        for (pos, b) in a.branches.iter_mut().enumerate() {
            let lead = live - pos;
            if have_last && b.x == s.last_x {
                s.x_next.copy_from_slice(&s.last_x_next);
                s.y.copy_from_slice(&s.last_y);
            } else {
                model.step(&b.x, u, &mut s.x_next, &mut s.y, &mut s.model);
                s.last_x.copy_from_slice(&b.x);
                s.last_x_next.copy_from_slice(&s.x_next);
                s.last_y.copy_from_slice(&s.y);
                have_last = true;
            }
            b.x.copy_from_slice(&s.x_next);
            let bin = self.bins.iter().position(|&(_, last)| lead <= last).unwrap_or(0);
            for (i, &r) in a.ts_rows.iter().enumerate() {
                let e = s.y[r] + b.ts_offset[i] - y_meas[r];
                s.residuals[(lead - 1) * n + i] = e;
                let cell = bin * n + i;
                s.seen[cell] += 1;
                if e > a.margin_k[cell] {
                    s.miss[cell] += 1;
                }
            }
        }
        // Branches at lead N have made their last prediction.
        if a.branches.len() == a.horizon {
            s.spare = a.branches.pop_front();
        }
        let c = a.config;
        let alpha = c.alpha();
        a.samples += 1;
        for (sum, m) in a.margin_sum_k.iter_mut().zip(&a.margin_k) {
            *sum += m;
        }
        for cell in 0..a.margin_k.len() {
            let seen = s.seen[cell];
            if seen == 0 {
                continue;
            }
            let f = f64::from(s.miss[cell]) / f64::from(seen);
            let m = a.margin_k[cell] * (c.gain * (f - alpha)).exp();
            a.margin_k[cell] = m.clamp(c.min_k, c.max_k);
            a.observed[cell] += u64::from(seen);
            a.missed[cell] += u64::from(s.miss[cell]);
        }
        Ok(())
    }
}

impl PartialEq for TsMargins {
    /// Equal states (the buffers are not compared).
    fn eq(&self, other: &TsMargins) -> bool {
        self.state == other.state
    }
}
