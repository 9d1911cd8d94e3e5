//! Per-solve data ([`SolveInput`]), its validation, and the evaluation of the OCP's objective
//! on a predicted trajectory.
//!
//! Signals of one step are gathered in the vector η = [T0s, T0r, q0, P0, Ts_1..Ts_n,
//! qc_1..qc_n] (°C, °C, kg/s, MW, °C, kg/s; the flows gathered for the supply balance only,
//! the one form that reads them); the soft-constrained signals are σ = [T0r, P0, Ts_1..Ts_n]
//! with P0 in MW.

use crate::config::{NmpcConfig, PowerForm, SignalMap};
use crate::error::NmpcError;

/// The data of one solve.
#[derive(Debug, Clone, Copy)]
pub struct SolveInput<'a> {
    /// Model state at the first step of the horizon (from the observer), length n_x.
    pub x0: &'a [f64],
    /// T0s applied at the previous step in °C (the rate limit holds from it).
    pub last_t0s_c: f64,
    /// Electricity price c_el(k) over the horizon in €/MWh, length N.
    pub price_eur_mwh: &'a [f64],
    /// Demand forecast P_i(k) in kW, row-major N × n (step-major, loads in the order of
    /// [`SignalMap::u_demand`]).
    pub demand_kw: &'a [f64],
    /// Soft lower bound of the load supply temperatures at each horizon step in °C: length
    /// N, one bound for every load (for instance the paper's day/night schedule,
    /// [`crate::DayNightBound`]), or N × n, step-major with the loads in the order of
    /// [`SignalMap::y_ts`] (a bound per load, e.g. a schedule tightened per load by a
    /// back-off).
    pub ts_min_c: &'a [f64],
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

impl SolveInput<'_> {
    /// Checks lengths and finiteness.
    pub(crate) fn validate(
        &self,
        n_x: usize,
        n_loads: usize,
        n_steps: usize,
    ) -> Result<(), NmpcError> {
        check_len("x0", n_x, self.x0.len())?;
        check_len("price_eur_mwh", n_steps, self.price_eur_mwh.len())?;
        check_len("demand_kw", n_steps * n_loads, self.demand_kw.len())?;
        if self.ts_min_c.len() != n_steps * n_loads {
            check_len("ts_min_c", n_steps, self.ts_min_c.len())?;
        }
        check_finite("x0", self.x0)?;
        check_finite("price_eur_mwh", self.price_eur_mwh)?;
        check_finite("demand_kw", self.demand_kw)?;
        check_finite("ts_min_c", self.ts_min_c)?;
        check_finite("last_t0s_c", &[self.last_t0s_c])?;
        Ok(())
    }
}

/// Step-wise constants of one solve, filled once per solve (no allocation after creation).
#[derive(Debug, Clone)]
pub(crate) struct StepData {
    /// Economic weight w_k = c_el(k) τs / (3600 η) in € per MW of P0.
    pub(crate) w_eco: Vec<f64>,
    /// Lower bound of each Ts at each step, °C (row-major N × n).
    pub(crate) ts_lo: Vec<f64>,
    n_loads: usize,
    /// Model inputs u(k) with T0s = 0 (row-major N × n_u); T0s is written per iterate.
    pub(crate) u_base: Vec<f64>,
    /// Σ_i P_i(k) in kW, the demand forecast summed over the loads.
    pub(crate) demand_sum_kw: Vec<f64>,
}

impl StepData {
    pub(crate) fn new(n_steps: usize, n_u: usize, n_loads: usize) -> StepData {
        StepData {
            w_eco: vec![0.0; n_steps],
            ts_lo: vec![0.0; n_steps * n_loads],
            n_loads,
            u_base: vec![0.0; n_steps * n_u],
            demand_sum_kw: vec![0.0; n_steps],
        }
    }

    /// The lower bounds of Ts_1..n at step k.
    pub(crate) fn ts_lo_at(&self, k: usize) -> &[f64] {
        &self.ts_lo[k * self.n_loads..(k + 1) * self.n_loads]
    }

    pub(crate) fn fill(&mut self, cfg: &NmpcConfig, map: &SignalMap, input: &SolveInput<'_>) {
        let n_u = map.u_demand.len() + 1;
        let n = map.n_loads();
        for k in 0..cfg.horizon_steps {
            self.w_eco[k] = input.price_eur_mwh[k] * cfg.tau_s / (3600.0 * cfg.eta);
            let lo = &mut self.ts_lo[k * n..(k + 1) * n];
            if input.ts_min_c.len() == cfg.horizon_steps * n {
                lo.copy_from_slice(&input.ts_min_c[k * n..(k + 1) * n]);
            } else {
                lo.fill(input.ts_min_c[k]);
            }
            let u = &mut self.u_base[k * n_u..(k + 1) * n_u];
            u[map.u_t0s] = 0.0;
            for (i, &ui) in map.u_demand.iter().enumerate() {
                u[ui] = input.demand_kw[k * n + i];
            }
            self.demand_sum_kw[k] = input.demand_kw[k * n..(k + 1) * n].iter().sum();
        }
    }
}

/// Index of T0s, T0r, q0, P0 and the first Ts in η; the flows follow the n supply
/// temperatures ([`eta_qc`]).
pub(crate) const ETA_T0S: usize = 0;
pub(crate) const ETA_T0R: usize = 1;
pub(crate) const ETA_Q0: usize = 2;
pub(crate) const ETA_P0: usize = 3;
pub(crate) const ETA_TS: usize = 4;

/// Length of η with n loads.
pub(crate) const fn eta_len(n: usize) -> usize {
    ETA_TS + 2 * n
}

/// Index of the first qc in η with n loads.
pub(crate) const fn eta_qc(n: usize) -> usize {
    ETA_TS + n
}

/// Gathers η from an output vector, P0 in the configured form with the step's summed demand
/// `demand_sum_kw` (used by [`PowerForm::SupplyBalance`] only).
pub(crate) fn gather_eta(
    cfg: &NmpcConfig,
    map: &SignalMap,
    demand_sum_kw: f64,
    t0s: f64,
    y: &[f64],
    eta: &mut [f64],
) {
    let n = map.n_loads();
    eta[ETA_T0S] = t0s;
    eta[ETA_T0R] = y[map.y_t0r];
    eta[ETA_Q0] = y[map.y_q0];
    for (i, &j) in map.y_ts.iter().enumerate() {
        eta[ETA_TS + i] = y[j];
    }
    eta[ETA_P0] = match cfg.p0_form {
        PowerForm::Station => cfg.c_w_j_kgk * eta[ETA_Q0] * (eta[ETA_T0S] - eta[ETA_T0R]) * 1e-6,
        PowerForm::SupplyBalance => {
            // The controller checked that the map has every load's flow.
            for (e, &j) in eta[eta_qc(n)..eta_len(n)].iter_mut().zip(&map.y_qc) {
                *e = y[j];
            }
            let (ts, qc) = (&eta[ETA_TS..ETA_TS + n], &eta[eta_qc(n)..eta_len(n)]);
            let drop: f64 = ts.iter().zip(qc).map(|(t, q)| q * (t0s - t)).sum();
            demand_sum_kw * 1e-3 + cfg.c_w_j_kgk * drop * 1e-6
        }
    };
}

/// P0 in MW from η.
pub(crate) fn p0_mw(eta: &[f64]) -> f64 {
    eta[ETA_P0]
}

/// Gradient of the station form of P0 (MW) with respect to (T0s, T0r, q0).
pub(crate) fn p0_grad(c_w: f64, eta: &[f64]) -> [f64; 3] {
    let s = c_w * 1e-6;
    [s * eta[ETA_Q0], -s * eta[ETA_Q0], s * (eta[ETA_T0S] - eta[ETA_T0R])]
}

/// Objective split into its parts, in €.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ObjectiveParts {
    /// Σ_k c_el(k) P0(k) τs / η: the electricity cost over the horizon.
    pub economic_eur: f64,
    /// c_t Σ_i (Ts_i(N) − T*)².
    pub terminal_eur: f64,
    /// Slack penalties (linear plus quadratic) of the soft bounds.
    pub slack_eur: f64,
}

impl ObjectiveParts {
    /// The total objective in €.
    pub fn total(&self) -> f64 {
        self.economic_eur + self.terminal_eur + self.slack_eur
    }
}

/// Soft-bound violations at one step: [T0r, P0 (MW), Ts_1..n] (all >= 0; each the larger of
/// the violations of its lower and upper bound), in the order of the QP's slack variables.
/// `ts_lo` holds the lower bounds of Ts_1..n at this step.
pub(crate) fn violations(cfg: &NmpcConfig, ts_lo: &[f64], eta: &[f64], n: usize, out: &mut [f64]) {
    let t0r = eta[ETA_T0R];
    out[0] = (cfg.t0r_min_c - t0r).max(t0r - cfg.t0r_max_c).max(0.0);
    let p0 = p0_mw(eta);
    out[1] = (cfg.p0_min_kw * 1e-3 - p0).max(p0 - cfg.p0_max_kw * 1e-3).max(0.0);
    for i in 0..n {
        let ts = eta[ETA_TS + i];
        out[2 + i] = (ts_lo[i] - ts).max(ts - cfg.ts_max_c).max(0.0);
    }
}

/// Linear and quadratic penalty weights of slack t (in the order of [`violations`]).
pub(crate) fn slack_weights(cfg: &NmpcConfig, t: usize) -> (f64, f64) {
    if t == 1 {
        (cfg.slack_power_linear_eur_per_mw, cfg.slack_power_quadratic_eur_per_mw2)
    } else {
        (cfg.slack_temp_linear_eur_per_k, cfg.slack_temp_quadratic_eur_per_k2)
    }
}

/// Adds the objective contribution of step k with signals η to `parts`; `viol` is scratch of
/// length 2 + n.
pub(crate) fn add_step_objective(
    cfg: &NmpcConfig,
    steps: &StepData,
    k: usize,
    eta: &[f64],
    n: usize,
    viol: &mut [f64],
    parts: &mut ObjectiveParts,
) {
    parts.economic_eur += steps.w_eco[k] * p0_mw(eta);
    violations(cfg, steps.ts_lo_at(k), eta, n, viol);
    for (t, &s) in viol.iter().enumerate() {
        let (w1, w2) = slack_weights(cfg, t);
        parts.slack_eur += w1 * s + w2 * s * s;
    }
    if k + 1 == cfg.horizon_steps {
        for i in 0..n {
            let r = eta[ETA_TS + i] - cfg.t_star_c;
            parts.terminal_eur += cfg.terminal_weight_eur_per_k2 * r * r;
        }
    }
}
