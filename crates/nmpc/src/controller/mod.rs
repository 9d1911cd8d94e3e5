//! [`Controller`]: the receding-horizon entry type. It owns the SQP workspace and the clarabel
//! solver, warm-starts each solve from the previous one shifted by a step, and falls back to
//! the shifted previous plan (or the rule-based value) when a solve fails or runs out of time.

#[cfg(test)]
mod tests;

use std::time::Instant;

use rnn_core::{ModelDims, SequenceModel};

use crate::config::{NmpcConfig, PowerForm, SignalMap, SqpSettings};
use crate::error::NmpcError;
use crate::problem::{ObjectiveParts, SolveInput};
use crate::qp::QpStats;
use crate::sqp::{KktResidual, PhaseTimings, SolveStatus, WarmParts, Workspace, clamp_last};

/// What the controller applied instead of the solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fallback {
    /// The previous plan shifted by one step (clipped to the hard bounds and rate limit).
    ShiftedPlan,
    /// The rule-based value `fallback_t0s_c` (clipped likewise), there being no previous plan.
    RuleBased,
}

/// The outcome of one [`Controller::solve`].
#[derive(Debug, Clone, PartialEq)]
pub struct SolveReport {
    /// How the SQP ended.
    pub status: SolveStatus,
    /// The T0s to apply now, in °C.
    pub applied_t0s_c: f64,
    /// `Some` when the applied value is not the solution's first input.
    pub fallback: Option<Fallback>,
    /// SQP iterations (one linearisation and QP each).
    pub iterations: usize,
    /// QP solves: the iterations plus the second-order corrections
    /// ([`SqpSettings::second_order_correction`]).
    pub qp_solves: usize,
    /// Objective of the returned iterate, by part, in €.
    pub objective: ObjectiveParts,
    /// KKT residuals with the last QP's multipliers.
    pub kkt: KktResidual,
    /// Time per phase, in s.
    pub timings: PhaseTimings,
    /// Wall-clock time of the whole solve, in s.
    pub solve_time_s: f64,
    /// The clarabel work of this solve's QPs.
    pub qp: QpStats,
    /// The plan's block values of T0s in °C (the solution; after a fallback, the plan that was
    /// applied, or empty when there is none).
    pub plan_blocks_t0s_c: Vec<f64>,
}

/// What a [`Controller`] carries from one solve to the next: its plan, the last iterate's
/// block values and shooting states, and the curvature correction. Saved with
/// [`Controller::warm_start`] and put back with [`Controller::restore_warm_start`], a
/// controller continues exactly where it stopped (the clarabel solver object is rebuilt at
/// the next solve; it holds no state between QPs). It serialises with serde (every value a
/// finite `f64`, read back exactly by a float-roundtrip JSON reader).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WarmStart {
    /// The per-step plan of the last solve (length N).
    plan: Vec<f64>,
    has_plan: bool,
    warm_states: bool,
    workspace: WarmParts,
}

/// The economic NMPC controller over models of `dims`.
///
/// Create it once per model structure and call [`Controller::solve`] every sampling period
/// with the observer's state, the last applied input, and the price and demand forecasts.
#[derive(Debug)]
pub struct Controller {
    pub(crate) ws: Workspace,
    scratch_len: usize,
    /// Per-step plan aligned with the last solve (`plan[0]` was applied), length N.
    plan: Vec<f64>,
    has_plan: bool,
    /// Whether the workspace holds the states of a usable solution to shift.
    warm_states: bool,
    shift_buf: Vec<f64>,
    block_buf: Vec<f64>,
}

impl Controller {
    /// A controller for models with the dimensions and scratch size of `model`.
    pub fn new<M: SequenceModel + ?Sized>(
        model: &M,
        config: NmpcConfig,
        signals: SignalMap,
    ) -> Result<Controller, NmpcError> {
        config.validate()?;
        let dims = model.dims();
        signals.validate(dims.n_u, dims.n_y)?;
        if config.p0_form == PowerForm::SupplyBalance && signals.y_qc.is_empty() {
            return Err(NmpcError::InvalidConfig {
                field: "p0_form",
                reason: "`supply_balance` needs the model's load flows qc_<id> among its outputs"
                    .into(),
            });
        }
        if dims.n_x == 0 {
            return Err(NmpcError::DimensionMismatch {
                what: "model states (n_x >= 1)",
                expected: 1,
                got: 0,
            });
        }
        let n_steps = config.horizon_steps;
        let nb = config.n_blocks();
        let scratch_len = sqp_scratch_len(model, nb);
        Ok(Controller {
            ws: Workspace::new(config, signals, dims, scratch_len),
            scratch_len,
            plan: vec![0.0; n_steps],
            has_plan: false,
            warm_states: false,
            shift_buf: vec![0.0; n_steps],
            block_buf: vec![0.0; nb],
        })
    }

    /// The configuration.
    pub fn config(&self) -> &NmpcConfig {
        &self.ws.cfg
    }

    /// The signal map.
    pub fn signals(&self) -> &SignalMap {
        &self.ws.map
    }

    /// The model dimensions the controller was built for.
    pub fn dims(&self) -> ModelDims {
        self.ws.dims
    }

    /// Replaces the SQP settings (iteration limit, tolerances, time budget); the problem
    /// structure is unchanged.
    pub fn set_sqp_settings(&mut self, sqp: SqpSettings) -> Result<(), NmpcError> {
        let cfg = NmpcConfig { sqp, ..self.ws.cfg.clone() };
        cfg.validate()?;
        self.ws.cfg = cfg;
        Ok(())
    }

    /// Forgets the previous plan and warm start (the next solve is cold).
    pub fn reset(&mut self) {
        self.has_plan = false;
        self.warm_states = false;
    }

    /// The state a later solve starts from ([`WarmStart`]).
    pub fn warm_start(&self) -> WarmStart {
        WarmStart {
            plan: self.plan.clone(),
            has_plan: self.has_plan,
            warm_states: self.warm_states,
            workspace: self.ws.warm_parts(),
        }
    }

    /// Continues from a [`WarmStart`] of a controller of the same horizon, blocking and model
    /// dimensions; a state of another shape, or with a non-finite value, is an error and
    /// changes nothing.
    pub fn restore_warm_start(&mut self, w: &WarmStart) -> Result<(), NmpcError> {
        let (n, nb) = (self.ws.cfg.horizon_steps, self.ws.cfg.n_blocks());
        let (nx, ny) = (self.ws.dims.n_x, self.ws.dims.n_y);
        let p = &w.workspace;
        for (what, expected, got) in [
            ("warm start plan (horizon steps)", n, w.plan.len()),
            ("warm start block values", nb, p.v.len()),
            ("warm start shooting states ((N + 1) n_x)", (n + 1) * nx, p.xs.len()),
            ("warm start outputs (N n_y)", n * ny, p.ys.len()),
            ("warm start curvature (n_b²)", nb * nb, p.curv.len()),
        ] {
            if expected != got {
                return Err(NmpcError::DimensionMismatch { what, expected, got });
            }
        }
        for (what, vals) in [
            ("warm start plan", &w.plan),
            ("warm start block values", &p.v),
            ("warm start shooting states", &p.xs),
            ("warm start outputs", &p.ys),
            ("warm start curvature", &p.curv),
        ] {
            if let Some(index) = vals.iter().position(|v| !v.is_finite()) {
                return Err(NmpcError::NonFinite { what, index });
            }
        }
        if !p.last_t0s.is_finite() {
            return Err(NmpcError::NonFinite { what: "warm start last T0s", index: 0 });
        }
        self.plan.copy_from_slice(&w.plan);
        self.has_plan = w.has_plan;
        self.warm_states = w.warm_states;
        self.ws.restore_warm_parts(p);
        Ok(())
    }

    /// The per-step T0s plan (°C, length N) whose first value was applied last; empty before
    /// the first applied plan.
    pub fn plan_t0s_c(&self) -> &[f64] {
        if self.has_plan { &self.plan } else { &[] }
    }

    /// The model outputs predicted along the last iterate, row-major N × n_y.
    pub fn predicted_outputs(&self) -> &[f64] {
        &self.ws.ys
    }

    /// Whether the clarabel solver accepts in-place data updates.
    pub fn qp_data_update_allowed(&self) -> bool {
        self.ws.qp_solver.is_data_update_allowed()
    }

    fn check_model<M: SequenceModel + ?Sized>(&self, model: &M) -> Result<(), NmpcError> {
        let d = model.dims();
        let want = self.ws.dims;
        for (what, e, g) in [
            ("model n_x", want.n_x, d.n_x),
            ("model n_u", want.n_u, d.n_u),
            ("model n_y", want.n_y, d.n_y),
        ] {
            if e != g {
                return Err(NmpcError::DimensionMismatch { what, expected: e, got: g });
            }
        }
        let needed = sqp_scratch_len(model, self.ws.cfg.n_blocks());
        if needed > self.scratch_len {
            return Err(NmpcError::DimensionMismatch {
                what: "model scratch_len (at most the one at construction)",
                expected: self.scratch_len,
                got: needed,
            });
        }
        Ok(())
    }

    /// Solves the OCP for one sampling instant and returns the input to apply.
    ///
    /// Invalid data (wrong lengths, NaN) is an error and changes nothing; every solver outcome
    /// is a [`SolveStatus`], and an unusable one applies the [`Fallback`].
    pub fn solve<M: SequenceModel + ?Sized>(
        &mut self,
        model: &M,
        input: &SolveInput<'_>,
    ) -> Result<SolveReport, NmpcError> {
        let start = Instant::now();
        self.check_model(model)?;
        let n_steps = self.ws.cfg.horizon_steps;
        input.validate(self.ws.dims.n_x, self.ws.map.n_loads(), n_steps)?;
        let qp_before = self.ws.qp_solver.stats;
        self.ws.load(input);
        self.initial_guess(model);
        let res = self.ws.run(model, start);
        let mut status = res.status;
        if start.elapsed().as_secs_f64() > self.ws.cfg.sqp.time_budget_s {
            status = SolveStatus::TimeBudget;
        }
        let last = self.ws.last_t0s;
        let (applied, fallback) = if status.is_usable() {
            self.ws.blocking.expand(&self.ws.v, &mut self.plan);
            self.has_plan = true;
            self.warm_states = true;
            (self.plan[0], None)
        } else {
            self.warm_states = false;
            if self.has_plan {
                self.shift_buf.copy_from_slice(&self.plan);
                shift_one(&self.shift_buf, &mut self.plan);
                self.plan[0] = clip_to_rate(&self.ws.cfg, last, self.plan[0]);
                (self.plan[0], Some(Fallback::ShiftedPlan))
            } else {
                (
                    clip_to_rate(&self.ws.cfg, last, self.ws.cfg.fallback_t0s_c),
                    Some(Fallback::RuleBased),
                )
            }
        };
        let plan_blocks_t0s_c = if fallback.is_none() {
            self.ws.v.clone()
        } else if self.has_plan {
            let mut b = vec![0.0; self.ws.cfg.n_blocks()];
            self.ws.blocking.compress(&self.plan, &mut b);
            b
        } else {
            Vec::new()
        };
        Ok(SolveReport {
            status,
            applied_t0s_c: applied,
            fallback,
            iterations: res.iterations,
            qp_solves: res.qp_solves,
            objective: res.objective,
            kkt: res.kkt,
            timings: res.timings,
            solve_time_s: start.elapsed().as_secs_f64(),
            qp: self.ws.qp_solver.stats.since(&qp_before),
            plan_blocks_t0s_c,
        })
    }

    /// Warm start: the previous plan and shooting states shifted by one step (the last state
    /// extended by one model step with the new data); cold start: the rule-based value and a
    /// simulation from x0.
    fn initial_guess<M: SequenceModel + ?Sized>(&mut self, model: &M) {
        let ws = &mut self.ws;
        if self.has_plan {
            shift_one(&self.plan, &mut self.shift_buf);
            ws.blocking.compress(&self.shift_buf, &mut self.block_buf);
            ws.v.copy_from_slice(&self.block_buf);
        } else {
            ws.v.fill(ws.cfg.fallback_t0s_c);
        }
        Workspace::project_hard(&ws.cfg, ws.last_t0s, &mut ws.v);
        if self.warm_states {
            let nx = ws.dims.n_x;
            let n_steps = ws.cfg.horizon_steps;
            // x_k <- x_{k+1} for k = 1..N-1, x_N <- f(x_N, u_{N-1}).
            ws.xs.copy_within(2 * nx..(n_steps + 1) * nx, nx);
            ws.extend_last_state(model);
        } else {
            ws.reset_curvature();
            ws.simulate_states(model);
        }
    }
}

/// The scratch the SQP needs from `model` with `n_blocks` blocks: its steps and its
/// directional derivatives along g and the blocks.
fn sqp_scratch_len<M: SequenceModel + ?Sized>(model: &M, n_blocks: usize) -> usize {
    model.scratch_len().max(model.tangent_scratch_len(1 + n_blocks))
}

/// `out[k] = plan[k + 1]`, the last value repeated.
fn shift_one(plan: &[f64], out: &mut [f64]) {
    let n = plan.len();
    out[..n - 1].copy_from_slice(&plan[1..]);
    out[n - 1] = plan[n - 1];
}

/// `value` clipped into the hard box and the rate limit from `last`.
fn clip_to_rate(cfg: &NmpcConfig, last: f64, value: f64) -> f64 {
    let last = clamp_last(cfg, last);
    let lo = cfg.t0s_min_c.max(last - cfg.dt0s_max_k);
    let hi = cfg.t0s_max_c.min(last + cfg.dt0s_max_k);
    value.clamp(lo, hi)
}
