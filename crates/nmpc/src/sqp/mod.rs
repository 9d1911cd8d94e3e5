//! The SQP iteration over the multiple-shooting variables (v, x_1..x_N) with a workspace
//! allocated once per horizon.
//!
//! One iteration: linearise (model steps with Jacobians at every shooting node), update the
//! curvature correction M from the last step ([`damped_bfgs`]), condense
//! ([`crate::condense`]) and add M, test the KKT residual at the iterate with the previous
//! QP's multipliers (after a full step), solve the QP with clarabel ([`crate::qp`]), test the
//! KKT residual at the iterate with the new QP's multipliers, and take the step with a
//! backtracking line search on the l1 merit function
//!
//! ```text
//! φ(v, x) = J(v, x) + μ Σ_k ‖f(x_k, u_k) − x_{k+1}‖₁,
//! ```
//!
//! J being the objective with the slacks eliminated (s = max(0, violation), which is the
//! optimal slack for given outputs). The penalty μ follows Nocedal & Wright (18.36): with
//! Δm = m(ζ) − J the model change, μ >= Δm / ((1 − ρ) ‖d‖₁), ρ = ½, so the predicted
//! decrease pred = −Δm + μ ‖d‖₁ is positive; a step is accepted when
//! φ(w + αΔw) <= φ(w) − σ α pred. Trial states are rolled out by the model along the step
//! (or x + αΔx with `rollout_trial = false`); a full step rejected for soft-bound violations
//! is retried once with the second-order correction of the soft rows before backtracking
//! (the crate doc explains all three devices). The regulariser ρ_H on the Hessian of Δv acts
//! as a Levenberg trust region: divided by 10 after a full step, multiplied by 10 after a
//! shortened one, and by 100 when the line search fails (the iteration gives up at
//! `hessian_reg_max`).

mod line_search;
#[cfg(test)]
mod tests;

use std::time::{Duration, Instant};

use rnn_core::{ModelDims, SequenceModel};

use crate::blocking::Blocking;
use crate::cholesky::Cholesky;
use crate::condense::{Condenser, Linearisation, assemble};
use crate::config::{NmpcConfig, SignalMap};
use crate::problem::{
    ObjectiveParts, SolveInput, StepData, add_step_objective, eta_len, gather_eta, violations,
};
use crate::qp::{CondensedQp, QpLayout, QpOutcome, QpSolver};
use line_search::Deadline;

/// How an SQP run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum SolveStatus {
    /// The KKT residual fell below the tolerances.
    Converged,
    /// `max_iterations` reached; the last iterate is returned (hard constraints hold).
    MaxIterations,
    /// The line search found no acceptable step even with the largest regularisation; the last
    /// iterate is returned.
    LineSearchFailed,
    /// A QP was reported primal infeasible by clarabel.
    Infeasible,
    /// A QP failed (numerical error or iteration limit inside clarabel).
    QpFailed,
    /// The wall-clock budget was exceeded (also when the SQP finished after the budget: the
    /// input would come too late, so the controller falls back).
    TimeBudget,
}

impl SolveStatus {
    /// Whether the iterate may be applied (`Converged`, `MaxIterations`, `LineSearchFailed`);
    /// otherwise the controller falls back.
    pub fn is_usable(&self) -> bool {
        matches!(
            self,
            SolveStatus::Converged | SolveStatus::MaxIterations | SolveStatus::LineSearchFailed
        )
    }
}

/// KKT residuals of the NLP at the returned iterate, with the multipliers of the last QP.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct KktResidual {
    /// ‖Pζ₀ + q + Aᵀz‖∞ at ζ₀ = (0, current slacks), in € per unit of the variable.
    pub stationarity: f64,
    /// Largest multiple-shooting defect ‖d‖∞, in state units.
    pub feasibility: f64,
    /// max_i |z_i (b − Aζ₀)_i|, in €.
    pub complementarity: f64,
    /// The scale max(1, ‖q‖∞) the first and third are compared against.
    pub scale: f64,
}

/// Wall-clock time spent in each phase of the SQP, in seconds (summed over iterations).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PhaseTimings {
    /// Model simulation for merit evaluations (initial point and line search).
    pub simulation_s: f64,
    /// Model steps with their directional derivatives at every shooting node: the
    /// sensitivity recursion of the condensing (the step Jacobians are not formed; the name
    /// is kept for the solve statistics' field `jacobians_s`).
    pub jacobians_s: f64,
    /// QP assembly from the sensitivities.
    pub condensing_s: f64,
    /// Clarabel (including data updates).
    pub qp_s: f64,
}

/// Result of one SQP run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SqpResult {
    pub(crate) status: SolveStatus,
    pub(crate) iterations: usize,
    /// QP solves: one per iteration plus the second-order corrections.
    pub(crate) qp_solves: usize,
    pub(crate) kkt: KktResidual,
    pub(crate) objective: ObjectiveParts,
    pub(crate) timings: PhaseTimings,
}

/// Merit evaluation of one point.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct PointValue {
    pub(crate) objective: ObjectiveParts,
    pub(crate) defect_l1: f64,
    pub(crate) defect_inf: f64,
}

/// Damped BFGS update (Powell; Nocedal & Wright, Procedure 18.2) of the symmetric n × n
/// matrix `m` (row-major) from the pair (s, y), so that afterwards M s = r with
/// r = θ y + (1 − θ) M s and θ ∈ (0, 1] the largest value giving sᵀr >= 0.2 sᵀMs (θ = 1 when
/// sᵀy >= 0.2 sᵀMs: the secant condition M s = y). A positive definite M stays positive
/// definite. When `m_set` is false, M is first set to (sᵀy / sᵀs) I (needs sᵀy > 0). Pairs
/// are skipped (returns false, M unchanged) when s vanishes, values are not finite, the
/// update would add a curvature rᵀr / sᵀr above `cap`, or its result has no Cholesky factor
/// (lost definiteness by round-off; with `m_set` false, M is not read and may have been
/// overwritten). `ms` and `r` are scratch of length n.
pub(crate) fn damped_bfgs(
    m: &mut [f64],
    m_set: bool,
    s: &[f64],
    y: &[f64],
    cap: f64,
    ms: &mut [f64],
    r: &mut [f64],
) -> bool {
    let n = s.len();
    let ss: f64 = s.iter().map(|x| x * x).sum();
    let sy: f64 = s.iter().zip(y).map(|(a, b)| a * b).sum();
    if ss <= 1e-24 || !ss.is_finite() || !sy.is_finite() {
        return false;
    }
    if !m_set {
        let d = sy / ss;
        if !(d > 0.0 && d <= cap) {
            return false;
        }
        m.fill(0.0);
        for i in 0..n {
            m[i * n + i] = d;
        }
    }
    for i in 0..n {
        ms[i] = (0..n).map(|j| m[i * n + j] * s[j]).sum();
    }
    let sms: f64 = s.iter().zip(ms.iter()).map(|(a, b)| a * b).sum();
    if sms.is_nan() || sms <= 0.0 {
        return false;
    }
    let theta = if sy >= 0.2 * sms { 1.0 } else { 0.8 * sms / (sms - sy) };
    for i in 0..n {
        r[i] = theta * y[i] + (1.0 - theta) * ms[i];
    }
    let sr: f64 = s.iter().zip(r.iter()).map(|(a, b)| a * b).sum();
    // The update adds curvature rᵀr / sᵀr along r; a pair claiming more than the cap is noise
    // (tiny steps, inexact QP multipliers, kinks of the model) and is skipped, keeping M bounded.
    let rr: f64 = r.iter().map(|x| x * x).sum();
    if !(sr > 0.0 && rr <= cap * sr) {
        return false;
    }
    let before = m.to_vec();
    for i in 0..n {
        for j in 0..n {
            m[i * n + j] += -ms[i] * ms[j] / sms + r[i] * r[j] / sr;
        }
    }
    // In exact arithmetic the update keeps M positive semidefinite; in floating point it does
    // not when M is nearly singular (blocks held at a bound leave directions of M at 1e-17 of
    // its norm, and round-off accumulates there). Measured: on a day of warm-started solves
    // with a 10 % forecast error and the trained GRU54, M drifted until the QP Hessian had an
    // eigenvalue of −8, which clarabel reported as dual infeasible (a fallback).
    // An update after which M + δI, δ = 1e-8 max(1, max |M_ij|), has no Cholesky factor is
    // therefore undone and skipped; round-off at the level of δ is covered by the
    // regulariser ρ >= `hessian_reg_min` that the QP adds.
    let delta = 1e-8 * m.iter().fold(1.0f64, |a, v| a.max(v.abs()));
    let mut shifted =
        faer::Mat::<f64>::from_fn(n, n, |i, j| m[i * n + j] + if i == j { delta } else { 0.0 });
    let factorable = Cholesky::new(n, 0).factor(shifted.as_mut());
    if !factorable {
        m.copy_from_slice(&before);
        return false;
    }
    true
}

/// The last applied input clamped into [T0s_min − ΔT, T0s_max + ΔT], so that the rate limit
/// from it and the hard box always intersect (a last input outside that range can only come
/// from outside the controller; the rate limit is then taken from the nearest feasible value).
pub(crate) fn clamp_last(cfg: &NmpcConfig, last: f64) -> f64 {
    last.clamp(cfg.t0s_min_c - cfg.dt0s_max_k, cfg.t0s_max_c + cfg.dt0s_max_k)
}

/// The workspace values that carry from one solve to the next: the last applied input, the
/// block values, the shooting states and outputs of the last iterate, and the curvature
/// correction. Everything else of the workspace is rebuilt by every solve.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct WarmParts {
    pub(crate) last_t0s: f64,
    pub(crate) v: Vec<f64>,
    pub(crate) xs: Vec<f64>,
    pub(crate) ys: Vec<f64>,
    pub(crate) curv: Vec<f64>,
    pub(crate) curv_set: bool,
}

/// Everything one SQP run needs, allocated once per (model dimensions, config).
pub(crate) struct Workspace {
    pub(crate) cfg: NmpcConfig,
    pub(crate) map: SignalMap,
    pub(crate) dims: ModelDims,
    pub(crate) blocking: Blocking,
    pub(crate) steps: StepData,
    pub(crate) last_t0s: f64,
    /// Block values v (°C) of the iterate.
    pub(crate) v: Vec<f64>,
    /// Shooting states x_0..x_N, row-major (N + 1) × n_x.
    pub(crate) xs: Vec<f64>,
    /// Outputs of the iterate, row-major N × n_y.
    pub(crate) ys: Vec<f64>,
    pub(crate) lin: Linearisation,
    pub(crate) cond: Condenser,
    pub(crate) qp: CondensedQp,
    pub(crate) qp_solver: QpSolver,
    v_trial: Vec<f64>,
    xs_trial: Vec<f64>,
    ys_trial: Vec<f64>,
    dv: Vec<f64>,
    dx: Vec<f64>,
    u: Vec<f64>,
    fx: Vec<f64>,
    eta: Vec<f64>,
    viol: Vec<f64>,
    zeta0: Vec<f64>,
    resid: Vec<f64>,
    row_slack: Vec<f64>,
    scratch: Vec<f64>,
    /// Curvature correction M (n_b × n_b, row-major, symmetric positive semidefinite) added to
    /// the Gauss-Newton Hessian of Δv: a damped BFGS approximation of the part of the reduced
    /// Lagrangian's Hessian that Gauss-Newton leaves out (see [`Workspace::update_curvature`]).
    pub(crate) curv: Vec<f64>,
    /// Whether `curv` holds an approximation (false: M = 0, before the first usable pair).
    curv_set: bool,
    /// Reduced Lagrangian gradient q_v + A_vᵀz at the previous iterate with the last QP's z.
    grad_old: Vec<f64>,
    /// The step s = v_new − v_old of the last accepted iterate, waiting for its BFGS update.
    step_v: Vec<f64>,
    pending_pair: bool,
    curv_tmp: Vec<f64>,
}

impl std::fmt::Debug for Workspace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Workspace")
            .field("dims", &self.dims)
            .field("v", &self.v)
            .finish_non_exhaustive()
    }
}

impl Workspace {
    /// `cfg` and `map` must be valid for `dims` (checked by the caller).
    pub(crate) fn new(
        cfg: NmpcConfig,
        map: SignalMap,
        dims: ModelDims,
        scratch_len: usize,
    ) -> Workspace {
        let n_steps = cfg.horizon_steps;
        let nb = cfg.n_blocks();
        let n = map.n_loads();
        let layout = QpLayout { n_steps, block_steps: cfg.block_steps, n_blocks: nb, n_loads: n };
        let qp = CondensedQp::new(layout);
        let (nx, nu, ny) = (dims.n_x, dims.n_u, dims.n_y);
        Workspace {
            blocking: Blocking { n_steps, block_steps: cfg.block_steps },
            steps: StepData::new(n_steps, nu, n),
            last_t0s: cfg.fallback_t0s_c,
            v: vec![cfg.fallback_t0s_c; nb],
            xs: vec![0.0; (n_steps + 1) * nx],
            ys: vec![0.0; n_steps * ny],
            lin: Linearisation {
                defect: vec![0.0; n_steps * nx],
                eta: vec![0.0; n_steps * eta_len(n)],
            },
            cond: Condenser::new(dims, nb, n, n_steps),
            v_trial: vec![0.0; nb],
            xs_trial: vec![0.0; (n_steps + 1) * nx],
            ys_trial: vec![0.0; n_steps * ny],
            dv: vec![0.0; nb],
            dx: vec![0.0; (n_steps + 1) * nx],
            u: vec![0.0; nu],
            fx: vec![0.0; nx],
            eta: vec![0.0; eta_len(n)],
            viol: vec![0.0; 2 + n],
            zeta0: vec![0.0; layout.n_var()],
            resid: vec![0.0; layout.n_var()],
            row_slack: vec![0.0; layout.n_con()],
            scratch: vec![0.0; scratch_len],
            curv: vec![0.0; nb * nb],
            curv_set: false,
            grad_old: vec![0.0; nb],
            step_v: vec![0.0; nb],
            pending_pair: false,
            curv_tmp: vec![0.0; 3 * nb],
            qp,
            qp_solver: QpSolver::new(cfg.sqp.qp_screening),
            cfg,
            map,
            dims,
        }
    }

    /// Loads the per-solve data (x0, prices, demands, bounds); the iterate (v, x_1..x_N) is
    /// set by the caller.
    pub(crate) fn load(&mut self, input: &SolveInput<'_>) {
        self.steps.fill(&self.cfg, &self.map, input);
        self.last_t0s = clamp_last(&self.cfg, input.last_t0s_c);
        let nx = self.dims.n_x;
        self.xs[..nx].copy_from_slice(input.x0);
    }

    /// Clips the block values onto the hard set, block by block: v_j into
    /// [T0s_min, T0s_max] ∩ [v_{j−1} − ΔT, v_{j−1} + ΔT] (v_{−1} the last applied input). The
    /// intersection is never empty once v_{j−1} is in the box, so the result is feasible.
    pub(crate) fn project_hard(cfg: &NmpcConfig, last: f64, v: &mut [f64]) {
        let mut prev = clamp_last(cfg, last);
        for vj in v.iter_mut() {
            let lo = cfg.t0s_min_c.max(prev - cfg.dt0s_max_k);
            let hi = cfg.t0s_max_c.min(prev + cfg.dt0s_max_k);
            *vj = vj.clamp(lo, hi);
            prev = *vj;
        }
    }

    /// The dense step Jacobians at the nodes of the iterate (for tests against the
    /// condensing, which never forms them).
    #[cfg(test)]
    pub(crate) fn dense_jacobians<M: SequenceModel + ?Sized>(
        &mut self,
        model: &M,
    ) -> Vec<rnn_core::StepJacobians> {
        let (nx, ny) = (self.dims.n_x, self.dims.n_y);
        let mut y = vec![0.0; ny];
        (0..self.cfg.horizon_steps)
            .map(|k| {
                self.write_input(k, self.v[self.blocking.block_of(k)]);
                let mut jac = rnn_core::StepJacobians::zeros(self.dims);
                model.step_jacobians(
                    &self.xs[k * nx..(k + 1) * nx],
                    &self.u,
                    &mut self.fx,
                    &mut y,
                    &mut jac,
                    &mut self.scratch,
                );
                jac
            })
            .collect()
    }

    fn write_input(&mut self, k: usize, t0s: f64) {
        let nu = self.dims.n_u;
        self.u.copy_from_slice(&self.steps.u_base[k * nu..(k + 1) * nu]);
        self.u[self.map.u_t0s] = t0s;
    }

    /// Simulates the model from x_0 with the block values `v`, writing x_1..x_N (zero defects).
    pub(crate) fn simulate_states<M: SequenceModel + ?Sized>(&mut self, model: &M) {
        for k in 0..self.cfg.horizon_steps {
            self.step_node(model, k);
        }
    }

    /// x_N <- f(x_{N−1}, u_{N−1}) (the warm start's extension of the shifted states).
    pub(crate) fn extend_last_state<M: SequenceModel + ?Sized>(&mut self, model: &M) {
        self.step_node(model, self.cfg.horizon_steps - 1);
    }

    /// x_{k+1} <- f(x_k, u_k) and y_k <- g(x_k, u_k) with the block value of step k.
    fn step_node<M: SequenceModel + ?Sized>(&mut self, model: &M, k: usize) {
        let (nx, ny) = (self.dims.n_x, self.dims.n_y);
        let t0s = self.v[self.blocking.block_of(k)];
        self.write_input(k, t0s);
        let (head, tail) = self.xs.split_at_mut((k + 1) * nx);
        model.step(
            &head[k * nx..],
            &self.u,
            &mut tail[..nx],
            &mut self.ys[k * ny..(k + 1) * ny],
            &mut self.scratch,
        );
    }

    /// Objective and defects at the trial point (v_trial, xs_trial), outputs into ys_trial.
    ///
    /// With `rollout = Some(keep)` the states x_1..x_N of the trial are not read but generated
    /// on the way, `x_{k+1} = f(x_k, u_k) − keep · d_k` (d_k the defects of the current
    /// iterate), so that the trial's defects are exactly `keep · d_k`.
    pub(crate) fn evaluate_trial<M: SequenceModel + ?Sized>(
        &mut self,
        model: &M,
        rollout: Option<f64>,
    ) -> PointValue {
        let (nx, ny) = (self.dims.n_x, self.dims.n_y);
        let n = self.map.n_loads();
        let mut pv = PointValue::default();
        for k in 0..self.cfg.horizon_steps {
            let t0s = self.v_trial[self.blocking.block_of(k)];
            self.write_input(k, t0s);
            let y = &mut self.ys_trial[k * ny..(k + 1) * ny];
            model.step(
                &self.xs_trial[k * nx..(k + 1) * nx],
                &self.u,
                &mut self.fx,
                y,
                &mut self.scratch,
            );
            if let Some(keep) = rollout {
                let next = &mut self.xs_trial[(k + 1) * nx..(k + 2) * nx];
                for ((xn, f), d) in next.iter_mut().zip(&self.fx).zip(&self.lin.defect[k * nx..]) {
                    *xn = f - keep * d;
                }
            }
            for (a, b) in self.fx.iter().zip(&self.xs_trial[(k + 1) * nx..(k + 2) * nx]) {
                let d = (a - b).abs();
                pv.defect_l1 += d;
                pv.defect_inf = pv.defect_inf.max(d);
            }
            let dsum = self.steps.demand_sum_kw[k];
            gather_eta(&self.cfg, &self.map, dsum, t0s, y, &mut self.eta);
            add_step_objective(
                &self.cfg,
                &self.steps,
                k,
                &self.eta,
                n,
                &mut self.viol,
                &mut pv.objective,
            );
        }
        pv
    }

    /// Evaluates the current iterate (copies it into the trial buffers).
    pub(crate) fn evaluate_current<M: SequenceModel + ?Sized>(&mut self, model: &M) -> PointValue {
        self.v_trial.copy_from_slice(&self.v);
        self.xs_trial.copy_from_slice(&self.xs);
        let pv = self.evaluate_trial(model, None);
        self.ys.copy_from_slice(&self.ys_trial);
        pv
    }

    /// Model steps with their directional derivatives at every node: fills the linearisation
    /// (defects, η) and the condensing's sensitivities ([`Condenser`]).
    pub(crate) fn linearise<M: SequenceModel + ?Sized>(&mut self, model: &M) {
        let (nx, ny) = (self.dims.n_x, self.dims.n_y);
        let ne = eta_len(self.map.n_loads());
        self.cond.gg[..nx * (1 + self.cfg.n_blocks())].fill(0.0);
        for k in 0..self.cfg.horizon_steps {
            let j = self.blocking.block_of(k);
            let t0s = self.v[j];
            self.write_input(k, t0s);
            let y = &mut self.ys[k * ny..(k + 1) * ny];
            model.step_tangents(
                &self.xs[k * nx..(k + 1) * nx],
                &self.u,
                &mut self.fx,
                y,
                self.cond.tangents(k, j, self.map.u_t0s),
                &mut self.scratch,
            );
            let d = &mut self.lin.defect[k * nx..(k + 1) * nx];
            for ((di, a), b) in d.iter_mut().zip(&self.fx).zip(&self.xs[(k + 1) * nx..(k + 2) * nx])
            {
                *di = a - b;
            }
            let eta = &mut self.lin.eta[k * ne..(k + 1) * ne];
            gather_eta(&self.cfg, &self.map, self.steps.demand_sum_kw[k], t0s, y, eta);
            self.cond.finish_step(&self.cfg, &self.map, (k, j), eta, d);
        }
    }

    /// Sensitivities and QP assembly with regulariser `reg`, plus the curvature correction M
    /// (updated first from the last step when one is pending).
    pub(crate) fn condense(&mut self, reg: f64) {
        assemble(&self.cfg, &self.steps, &self.cond, &self.v, self.last_t0s, reg, &mut self.qp);
        if self.pending_pair {
            self.pending_pair = false;
            self.update_curvature(reg);
        }
        if self.curv_set {
            let nb = self.qp.layout.n_blocks;
            for j in 0..nb {
                for i in 0..=j {
                    let idx = self.qp.p_vv_index(i, j);
                    self.qp.p.nzval[idx] += self.curv[i * nb + j];
                }
            }
        }
    }

    /// Forgets the curvature correction (M = 0), for a cold start.
    /// The parts of the workspace a later solve starts from (the warm start of
    /// [`crate::Controller::warm_start`]).
    pub(crate) fn warm_parts(&self) -> WarmParts {
        WarmParts {
            last_t0s: self.last_t0s,
            v: self.v.clone(),
            xs: self.xs.clone(),
            ys: self.ys.clone(),
            curv: self.curv.clone(),
            curv_set: self.curv_set,
        }
    }

    /// Restores [`Workspace::warm_parts`] (lengths checked by the caller).
    pub(crate) fn restore_warm_parts(&mut self, w: &WarmParts) {
        self.last_t0s = w.last_t0s;
        self.v.copy_from_slice(&w.v);
        self.xs.copy_from_slice(&w.xs);
        self.ys.copy_from_slice(&w.ys);
        self.curv.copy_from_slice(&w.curv);
        self.curv_set = w.curv_set;
    }

    pub(crate) fn reset_curvature(&mut self) {
        self.curv.fill(0.0);
        self.curv_set = false;
        self.pending_pair = false;
    }

    /// The reduced Lagrangian gradient q_v + A_vᵀz of the assembled QP at Δv = 0 with the
    /// last QP's multipliers z, into `resid[..n_b]`.
    fn lagrangian_gradient(&mut self) {
        self.zeta0.fill(0.0);
        let z = self.qp_solver.z();
        self.qp.stationarity(&self.zeta0, z, &mut self.resid);
    }

    /// Damped BFGS update (Powell; Nocedal & Wright, Procedure 18.2) of the curvature
    /// correction M from the last step s = Δv taken and
    /// y = ∇_v L(w_new, z) − ∇_v L(w_old, z) − H_GN(w_new) s,
    /// the change of the reduced Lagrangian gradient (same QP multipliers z at both points)
    /// minus what the Gauss-Newton Hessian already predicts ("structured" quasi-Newton: the
    /// exact quadratic terms stay exact, M learns the curvature of the economic term and of the
    /// soft-bound rows through the model). The P of the freshly assembled QP holds
    /// H_GN + `reg` I on Δv at this point. M stays positive semidefinite; the first usable pair
    /// initialises it to (sᵀy / sᵀs) I.
    fn update_curvature(&mut self, reg: f64) {
        let nb = self.qp.layout.n_blocks;
        self.lagrangian_gradient();
        let (ms, rest) = self.curv_tmp.split_at_mut(nb);
        let (hs, r) = rest.split_at_mut(nb);
        // hs = H_GN s, from the upper triangle of P minus the regulariser.
        hs.fill(0.0);
        for j in 0..nb {
            for i in 0..=j {
                let pij =
                    self.qp.p.nzval[self.qp.p_vv_index(i, j)] - if i == j { reg } else { 0.0 };
                hs[i] += pij * self.step_v[j];
                if i != j {
                    hs[j] += pij * self.step_v[i];
                }
            }
        }
        for i in 0..nb {
            self.resid[i] -= self.grad_old[i] + hs[i];
        }
        let y = &self.resid[..nb];
        let cap = self.cfg.sqp.hessian_reg_max;
        if damped_bfgs(&mut self.curv, self.curv_set, &self.step_v, y, cap, ms, r) {
            self.curv_set = true;
        }
    }

    /// KKT residual at ζ₀ = (0, current slacks) with the last QP's multipliers.
    fn kkt(&mut self) -> KktResidual {
        let nb = self.qp.layout.n_blocks;
        let n = self.map.n_loads();
        let ne = eta_len(n);
        let nss = self.qp.layout.slacks_per_step();
        self.zeta0[..nb].fill(0.0);
        for k in 0..self.cfg.horizon_steps {
            let off = nb + k * nss;
            violations(
                &self.cfg,
                self.steps.ts_lo_at(k),
                &self.lin.eta[k * ne..(k + 1) * ne],
                n,
                &mut self.zeta0[off..off + nss],
            );
        }
        let z = self.qp_solver.z();
        self.qp.stationarity(&self.zeta0, z, &mut self.resid);
        self.qp.row_slack(&self.zeta0, &mut self.row_slack);
        let stationarity = self.resid.iter().fold(0.0f64, |m, r| m.max(r.abs()));
        let complementarity =
            self.row_slack.iter().zip(z).fold(0.0f64, |m, (s, zi)| m.max((s * zi).abs()));
        let feasibility = self.lin.defect.iter().fold(0.0f64, |m, d| m.max(d.abs()));
        let scale = self.qp.q.iter().fold(1.0f64, |m, q| m.max(q.abs()));
        KktResidual { stationarity, feasibility, complementarity, scale }
    }

    /// The full-space step Δx from Δv: Δx_k = g_k + G_k Δv (Δx_0 = 0), the linearised
    /// shooting constraints Δx_{k+1} = A_k Δx_k + b_k Δv_{j(k)} + d_k solved by the condensing.
    fn expand_step(&mut self) {
        self.cond.expand(&self.dv, &mut self.dx);
    }

    /// One QP solve on the assembled data.
    pub(crate) fn solve_qp(&mut self, time_limit_s: f64) -> QpOutcome {
        self.qp_solver.screening = self.cfg.sqp.qp_screening;
        self.qp_solver.method = self.cfg.sqp.qp_solver;
        self.qp_solver.solve(&self.qp, time_limit_s)
    }

    /// The convergence test: the KKT residual at the iterate with the last QP's multipliers,
    /// and whether it is within the tolerances.
    fn convergence_test(&mut self) -> (KktResidual, bool) {
        let kkt = self.kkt();
        let s = &self.cfg.sqp;
        let tol = s.kkt_tol * kkt.scale;
        let converged =
            kkt.stationarity <= tol && kkt.complementarity <= tol && kkt.feasibility <= s.feas_tol;
        (kkt, converged)
    }

    /// Keeps the reduced Lagrangian gradient at the iterate with the new QP's multipliers for
    /// the next curvature update.
    fn keep_lagrangian_gradient(&mut self) {
        let nb = self.qp.layout.n_blocks;
        self.lagrangian_gradient();
        self.grad_old.copy_from_slice(&self.resid[..nb]);
    }

    /// Runs the SQP from the current iterate (v, xs) until a status is reached.
    pub(crate) fn run<M: SequenceModel + ?Sized>(
        &mut self,
        model: &M,
        start: Instant,
    ) -> SqpResult {
        let s = self.cfg.sqp.clone();
        let deadline = Deadline::new(start, Duration::from_secs_f64(s.time_budget_s));
        let nb = self.qp.layout.n_blocks;
        let mut timings = PhaseTimings::default();
        Self::project_hard(&self.cfg, self.last_t0s, &mut self.v);
        self.pending_pair = false;
        let t = Instant::now();
        let mut cur = self.evaluate_current(model);
        timings.simulation_s += t.elapsed().as_secs_f64();
        let mut mu = 0.0f64;
        let mut reg = s.hessian_reg_min;
        let mut kkt = KktResidual::default();
        let mut status = SolveStatus::MaxIterations;
        let mut iterations = 0;
        let mut have_multipliers = false;
        let mut soc_solves = 0usize;
        while iterations < s.max_iterations {
            if deadline.passed() {
                status = SolveStatus::TimeBudget;
                break;
            }
            let t = Instant::now();
            self.linearise(model);
            timings.jacobians_s += t.elapsed().as_secs_f64();
            let t = Instant::now();
            self.condense(reg);
            timings.condensing_s += t.elapsed().as_secs_f64();
            // After a full step the previous QP's multipliers estimate those at the new
            // iterate; if they already satisfy the KKT conditions, no further QP is needed.
            if have_multipliers {
                let converged;
                (kkt, converged) = self.convergence_test();
                if converged {
                    status = SolveStatus::Converged;
                    break;
                }
            }
            let t = Instant::now();
            let outcome = self.solve_qp(deadline.remaining_s());
            timings.qp_s += t.elapsed().as_secs_f64();
            iterations += 1;
            if let Some(failed) = outcome.failure() {
                status = failed;
                break;
            }
            let converged;
            (kkt, converged) = self.convergence_test();
            if converged {
                status = SolveStatus::Converged;
                break;
            }
            if s.quasi_newton {
                self.keep_lagrangian_gradient();
            }
            let merit = self.step_merit(&cur, &mut mu);
            let t = Instant::now();
            let accepted = self.line_search(model, merit, &deadline, &mut timings, &mut soc_solves);
            timings.simulation_s += t.elapsed().as_secs_f64();
            match accepted {
                Some((pv, alpha)) => {
                    std::mem::swap(&mut self.v, &mut self.v_trial);
                    std::mem::swap(&mut self.xs, &mut self.xs_trial);
                    std::mem::swap(&mut self.ys, &mut self.ys_trial);
                    cur = pv;
                    for j in 0..nb {
                        self.step_v[j] = self.v[j] - self.v_trial[j];
                    }
                    self.pending_pair = s.quasi_newton;
                    have_multipliers = alpha == 1.0;
                    reg = if alpha == 1.0 {
                        (reg * 0.1).max(s.hessian_reg_min)
                    } else {
                        (reg * 10.0).min(s.hessian_reg_max)
                    };
                }
                None => {
                    have_multipliers = false;
                    if deadline.passed() {
                        status = SolveStatus::TimeBudget;
                        break;
                    }
                    if reg >= s.hessian_reg_max {
                        status = SolveStatus::LineSearchFailed;
                        break;
                    }
                    reg = (reg * 100.0).min(s.hessian_reg_max);
                }
            }
        }
        SqpResult {
            status,
            iterations,
            qp_solves: iterations + soc_solves,
            kkt,
            objective: cur.objective,
            timings,
        }
    }
}

impl QpOutcome {
    /// The SQP status a failed QP ends the run with (`None` when solved).
    fn failure(self) -> Option<SolveStatus> {
        match self {
            QpOutcome::Solved => None,
            QpOutcome::Infeasible => Some(SolveStatus::Infeasible),
            QpOutcome::TimeLimit => Some(SolveStatus::TimeBudget),
            QpOutcome::Failed => Some(SolveStatus::QpFailed),
        }
    }
}
