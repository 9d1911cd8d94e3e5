//! The optimal-control problem's parameters ([`NmpcConfig`], [`SqpSettings`]) and the map from
//! the model's input/output vectors to the physical signals the problem uses ([`SignalMap`]).

use serde::{Deserialize, Serialize};

use crate::error::NmpcError;

/// Longest prediction horizon, samples (a week at 300 s is 2016).
pub(crate) const MAX_HORIZON_STEPS: usize = 4032;
/// The water temperatures every temperature of the controller lies in, °C: liquid between
/// freezing and boiling at 16 bar (the range of `dhs_graph::limits`, which is not a
/// dependency of this crate).
const WATER_C: [f64; 2] = [0.0, 200.0];

/// Parameters of the economic NMPC problem (`eq:mpc`) and of its solver.
///
/// The problem's defaults are the paper's values (Table 5, `tab:NMPC_param`: horizon,
/// blocking, sample time, η, c_t, T* and the bounds); the slack weights, c_w, the fallback and
/// the SQP settings are this implementation's. Units: °C, K, kW, s, €.
/// Deserialised from the `[nmpc]` table of a control scenario; missing fields take their
/// defaults. The time-varying lower bound of the load supply temperatures is not part of the
/// configuration: it is an input of every solve ([`crate::SolveInput::ts_min_c`]), and
/// [`DayNightBound`] produces the paper's schedule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NmpcConfig {
    /// Prediction horizon N in steps. Default 72 (6 h at τs = 300 s).
    pub horizon_steps: usize,
    /// Input-blocking length N_b in steps: T0s is constant on each block of N_b steps
    /// (`eq:blocking`, blocks counted from the first step of the horizon; the last block is
    /// shorter when N_b does not divide N). Default 6, giving 12 free values of T0s.
    pub block_steps: usize,
    /// Sampling period τs in s. Default 300.
    pub tau_s: f64,
    /// Heating-station efficiency η (heat-pump COP, thermal over electric power), dimensionless.
    /// Default 2.5.
    pub eta: f64,
    /// Specific heat of water c_w in J/(kg K), used in P0 = c_w q0 (T0s − T0r). Default 4186.
    pub c_w_j_kgk: f64,
    /// How the OCP computes the station's heat power P0 from the model's outputs, in the cost
    /// and its soft bounds. Default [`PowerForm::Station`], the paper's.
    pub p0_form: PowerForm,
    /// Terminal weight c_t in €/K² on Σ_i (Ts_i(N) − T*)². Default 10.
    pub terminal_weight_eur_per_k2: f64,
    /// Terminal reference T* of the load supply temperatures in °C. Default 75.
    pub t_star_c: f64,
    /// Hard lower bound of the station supply temperature T0s in °C. Default 65.
    pub t0s_min_c: f64,
    /// Hard upper bound of T0s in °C. Default 85.
    pub t0s_max_c: f64,
    /// Hard bound on |ΔT0s| in K between consecutive blocks and between the last applied input
    /// and the first block. Default 5.
    pub dt0s_max_k: f64,
    /// Soft lower bound of the return temperature T0r in °C. Default 40.
    pub t0r_min_c: f64,
    /// Soft upper bound of T0r in °C. Default 70.
    pub t0r_max_c: f64,
    /// Soft lower bound of the station heat power P0 in kW. Default 100 (0.1 MW).
    pub p0_min_kw: f64,
    /// Soft upper bound of P0 in kW. Default 10000 (10 MW).
    pub p0_max_kw: f64,
    /// Soft upper bound of every load supply temperature Ts_i in °C. Default 85.
    pub ts_max_c: f64,
    /// Linear penalty of a temperature slack in € per K per step. Default 1000 (as in the CasADi comparison script).
    pub slack_temp_linear_eur_per_k: f64,
    /// Quadratic penalty of a temperature slack in € per K² per step. Default 100.
    pub slack_temp_quadratic_eur_per_k2: f64,
    /// Linear penalty of a power slack in € per MW per step. Default 1000 (as in the CasADi comparison script).
    pub slack_power_linear_eur_per_mw: f64,
    /// Quadratic penalty of a power slack in € per MW² per step. Default 100.
    pub slack_power_quadratic_eur_per_mw2: f64,
    /// Rule-based T0s in °C applied when a solve fails and there is no previous plan (clipped to
    /// the hard bounds and the rate limit from the last applied input); also the cold-start guess.
    /// Default 75.
    pub fallback_t0s_c: f64,
    /// SQP settings.
    pub sqp: SqpSettings,
}

impl Default for NmpcConfig {
    fn default() -> NmpcConfig {
        NmpcConfig {
            horizon_steps: 72,
            block_steps: 6,
            tau_s: 300.0,
            eta: 2.5,
            c_w_j_kgk: 4186.0,
            p0_form: PowerForm::Station,
            terminal_weight_eur_per_k2: 10.0,
            t_star_c: 75.0,
            t0s_min_c: 65.0,
            t0s_max_c: 85.0,
            dt0s_max_k: 5.0,
            t0r_min_c: 40.0,
            t0r_max_c: 70.0,
            p0_min_kw: 100.0,
            p0_max_kw: 10_000.0,
            ts_max_c: 85.0,
            slack_temp_linear_eur_per_k: 1000.0,
            slack_temp_quadratic_eur_per_k2: 100.0,
            slack_power_linear_eur_per_mw: 1000.0,
            slack_power_quadratic_eur_per_mw2: 100.0,
            fallback_t0s_c: 75.0,
            sqp: SqpSettings::default(),
        }
    }
}

/// The station heat power P0 of the OCP as a function of the model's outputs.
///
/// Both forms are the same quantity on the plant; they differ in which model errors reach the
/// cost's gradient in T0s. On a district the true gradient is small: at a fixed demand, a
/// hotter supply costs only its extra pipe losses and the heat it stores, a few kW per K
/// against a station power of MW, less than a model's error in q0 (T0s − T0r).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PowerForm {
    /// P0 = c_w q0 (T0s − T0r) (`eq:P0`), from the model's station outputs.
    #[default]
    Station,
    /// The supply network's energy balance: P0 = Σ_i P_i + c_w Σ_i qc_i (T0s − Ts_i), the
    /// demand (known to the NMPC, delivered by every substation's controller) plus the heat the
    /// supply pipes lose or store between the station and the loads, from the loads' predicted
    /// flows and supply temperatures (mass balance: q0 = Σ_i qc_i). The return network's
    /// losses and storage are left out, a nearly constant term. Needs the models' `qc_<id>`
    /// outputs ([`SignalMap::y_qc`]).
    SupplyBalance,
}

/// Settings of the SQP iteration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SqpSettings {
    /// Maximum number of SQP iterations (QP solves) per call. Default 50.
    pub max_iterations: usize,
    /// Relative KKT tolerance: converged when the stationarity and complementarity residuals are
    /// below `kkt_tol · max(1, ‖q‖∞)` (q the QP gradient, €/K) and the defects below `feas_tol`.
    /// Default 1e-6.
    pub kkt_tol: f64,
    /// Tolerance on the multiple-shooting defects ‖x(k+1) − f(x(k), u(k))‖∞, in state units.
    /// Default 1e-6.
    pub feas_tol: f64,
    /// Wall-clock budget of one solve in s; exceeded means status `TimeBudget` and the fallback
    /// input. Default 30.
    pub time_budget_s: f64,
    /// Initial and smallest Levenberg regularisation ρ in €/K² added to the QP Hessian of the
    /// blocked inputs (a step regulariser: it does not move the fixed point). Default 1e-3.
    pub hessian_reg_min: f64,
    /// Largest regularisation in €/K². Default 1e4.
    pub hessian_reg_max: f64,
    /// Armijo constant σ of the merit line search. Default 1e-4.
    pub armijo: f64,
    /// Backtracking factor of the line search. Default 0.5.
    pub backtrack: f64,
    /// Smallest step length before the line search gives up. Default 1e-6.
    pub min_step: f64,
    /// Whether the QP Hessian of Δv adds a damped-BFGS curvature correction to Gauss-Newton
    /// (learned from the reduced Lagrangian gradients of the accepted steps and kept across
    /// warm-started solves; the crate doc explains why). Default true; false gives plain
    /// Gauss-Newton with the linearised economic term.
    pub quasi_newton: bool,
    /// Whether the line search's trial points take their states from a model roll-out along
    /// the step (`x_{k+1} = f(x_k, u_k) − (1 − α) d_k`, tangent to the linearised step Δx at
    /// α = 0, free of the second-order defects that make the l1 merit reject full steps, the
    /// Maratos effect) instead of the linear update x + αΔx. Default true.
    pub rollout_trial: bool,
    /// Whether a full step that the merit rejects because it violates soft bounds the
    /// linearisation kept is retried once with a second-order correction (a second QP whose
    /// soft-row bounds are shifted by the signals' nonlinearity along the step) before
    /// backtracking. Default true.
    pub second_order_correction: bool,
    /// Whether each QP is solved on a working set of its soft rows (those near their bound,
    /// grown by the rows the solution violates until none is) instead of all of them. The
    /// result is the same QP minimiser (the crate doc explains why); clarabel's KKT system
    /// shrinks with the rows left out. Default true.
    pub qp_screening: bool,
    /// The method that solves each (working-set) QP. Default [`QpMethod::Clarabel`].
    pub qp_solver: QpMethod,
}

/// The method behind the SQP's QPs ([`SqpSettings::qp_solver`]). Both solve the same convex QP
/// to the same tolerances; they differ in speed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QpMethod {
    /// Clarabel's interior-point method on the sparse KKT system of all rows and variables.
    #[default]
    Clarabel,
    /// A primal-dual interior-point method (Mehrotra's predictor-corrector) that eliminates the
    /// slacks, one per soft row, and solves a dense system in the blocked inputs only: each
    /// iteration costs O(rows · n_b²) instead of a sparse factorisation that grows with the
    /// working set. A QP it does not solve (the iteration limit, a system that is not positive
    /// definite) is solved again by clarabel.
    Structured,
}

impl Default for SqpSettings {
    fn default() -> SqpSettings {
        SqpSettings {
            max_iterations: 50,
            kkt_tol: 1e-6,
            feas_tol: 1e-6,
            time_budget_s: 30.0,
            hessian_reg_min: 1e-3,
            hessian_reg_max: 1e4,
            armijo: 1e-4,
            backtrack: 0.5,
            min_step: 1e-6,
            quasi_newton: true,
            rollout_trial: true,
            second_order_correction: true,
            qp_screening: true,
            qp_solver: QpMethod::Clarabel,
        }
    }
}

pub(crate) fn positive(field: &'static str, value: f64) -> Result<(), NmpcError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(NmpcError::InvalidConfig {
            field,
            reason: format!("must be finite and > 0, got {value}"),
        })
    }
}

fn non_negative(field: &'static str, value: f64) -> Result<(), NmpcError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(NmpcError::InvalidConfig {
            field,
            reason: format!("must be finite and >= 0, got {value}"),
        })
    }
}

fn ordered(field: &'static str, lo: f64, hi: f64) -> Result<(), NmpcError> {
    if lo.is_finite() && hi.is_finite() && lo <= hi {
        Ok(())
    } else {
        Err(NmpcError::InvalidConfig {
            field,
            reason: format!("needs finite min <= max, got [{lo}, {hi}]"),
        })
    }
}

impl NmpcConfig {
    /// Checks every field; the error names the first offending one.
    pub fn validate(&self) -> Result<(), NmpcError> {
        if self.horizon_steps == 0 {
            return Err(NmpcError::InvalidConfig {
                field: "horizon_steps",
                reason: "must be >= 1".into(),
            });
        }
        if self.horizon_steps > MAX_HORIZON_STEPS {
            return Err(NmpcError::InvalidConfig {
                field: "horizon_steps",
                reason: format!(
                    "{} is above the limit {MAX_HORIZON_STEPS} (the condensed QP is dense in the \
                     horizon: memory grows with its square)",
                    self.horizon_steps
                ),
            });
        }
        for (field, t) in [
            ("t0s_min_c", self.t0s_min_c),
            ("t0s_max_c", self.t0s_max_c),
            ("t0r_min_c", self.t0r_min_c),
            ("t0r_max_c", self.t0r_max_c),
            ("ts_max_c", self.ts_max_c),
            ("fallback_t0s_c", self.fallback_t0s_c),
        ] {
            if !(WATER_C[0]..=WATER_C[1]).contains(&t) {
                return Err(NmpcError::InvalidConfig {
                    field,
                    reason: format!("{t} C: must be a water temperature in [0, 200] C"),
                });
            }
        }
        if self.sqp.max_iterations > 10_000 {
            return Err(NmpcError::InvalidConfig {
                field: "sqp.max_iterations",
                reason: format!("{} is above the limit 10000", self.sqp.max_iterations),
            });
        }
        if self.block_steps == 0 || self.block_steps > self.horizon_steps {
            return Err(NmpcError::InvalidConfig {
                field: "block_steps",
                reason: format!("must be in 1..={}, got {}", self.horizon_steps, self.block_steps),
            });
        }
        positive("tau_s", self.tau_s)?;
        positive("eta", self.eta)?;
        positive("c_w_j_kgk", self.c_w_j_kgk)?;
        non_negative("terminal_weight_eur_per_k2", self.terminal_weight_eur_per_k2)?;
        if !self.t_star_c.is_finite() {
            return Err(NmpcError::InvalidConfig {
                field: "t_star_c",
                reason: "must be finite".into(),
            });
        }
        ordered("t0s_min_c/t0s_max_c", self.t0s_min_c, self.t0s_max_c)?;
        positive("dt0s_max_k", self.dt0s_max_k)?;
        ordered("t0r_min_c/t0r_max_c", self.t0r_min_c, self.t0r_max_c)?;
        ordered("p0_min_kw/p0_max_kw", self.p0_min_kw, self.p0_max_kw)?;
        if !self.ts_max_c.is_finite() {
            return Err(NmpcError::InvalidConfig {
                field: "ts_max_c",
                reason: "must be finite".into(),
            });
        }
        non_negative("slack_temp_linear_eur_per_k", self.slack_temp_linear_eur_per_k)?;
        positive("slack_temp_quadratic_eur_per_k2", self.slack_temp_quadratic_eur_per_k2)?;
        non_negative("slack_power_linear_eur_per_mw", self.slack_power_linear_eur_per_mw)?;
        positive("slack_power_quadratic_eur_per_mw2", self.slack_power_quadratic_eur_per_mw2)?;
        if !self.fallback_t0s_c.is_finite() {
            return Err(NmpcError::InvalidConfig {
                field: "fallback_t0s_c",
                reason: "must be finite".into(),
            });
        }
        let s = &self.sqp;
        if s.max_iterations == 0 {
            return Err(NmpcError::InvalidConfig {
                field: "sqp.max_iterations",
                reason: "must be >= 1".into(),
            });
        }
        positive("sqp.kkt_tol", s.kkt_tol)?;
        positive("sqp.feas_tol", s.feas_tol)?;
        non_negative("sqp.time_budget_s", s.time_budget_s)?;
        positive("sqp.hessian_reg_min", s.hessian_reg_min)?;
        ordered("sqp.hessian_reg_min/sqp.hessian_reg_max", s.hessian_reg_min, s.hessian_reg_max)?;
        if !(s.armijo > 0.0 && s.armijo < 0.5) {
            return Err(NmpcError::InvalidConfig {
                field: "sqp.armijo",
                reason: format!("must be in (0, 0.5), got {}", s.armijo),
            });
        }
        if !(s.backtrack > 0.0 && s.backtrack < 1.0) {
            return Err(NmpcError::InvalidConfig {
                field: "sqp.backtrack",
                reason: format!("must be in (0, 1), got {}", s.backtrack),
            });
        }
        if !(s.min_step > 0.0 && s.min_step < 1.0) {
            return Err(NmpcError::InvalidConfig {
                field: "sqp.min_step",
                reason: format!("must be in (0, 1), got {}", s.min_step),
            });
        }
        Ok(())
    }

    /// Number of blocks (free values of T0s): ⌈N / N_b⌉.
    pub fn n_blocks(&self) -> usize {
        self.horizon_steps.div_ceil(self.block_steps)
    }
}

/// The paper's schedule of the soft lower bound of the load supply temperatures (Table
/// 5, `tab:NMPC_param`): `ts_min_day_c` from 07:00 to 19:00, `ts_min_night_c` otherwise, on a
/// day of `steps_per_day` samples. It produces the per-step bound that every solve takes
/// ([`crate::SolveInput::ts_min_c`]); the controller itself knows no clock.
///
/// Units: °C; steps are 0-based samples of the day (step s covers `[s τs, (s + 1) τs)`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DayNightBound {
    /// Bound during the day steps, °C. Default 70.
    pub ts_min_day_c: f64,
    /// Bound outside the day steps, °C. Default 65.
    pub ts_min_night_c: f64,
    /// First step of the day (0-based, inclusive) with the day bound. Default 84 (07:00 at
    /// τs = 300 s).
    pub day_first_step: usize,
    /// Last step (inclusive) with the day bound. Default 228 (19:00).
    pub day_last_step: usize,
    /// Steps per day: horizon step k of a solve starting at step-of-day s has step-of-day
    /// (s + k) mod this. Default 288.
    pub steps_per_day: usize,
}

impl Default for DayNightBound {
    fn default() -> DayNightBound {
        DayNightBound {
            ts_min_day_c: 70.0,
            ts_min_night_c: 65.0,
            day_first_step: 84,
            day_last_step: 228,
            steps_per_day: 288,
        }
    }
}

impl DayNightBound {
    /// Checks the fields (and that both bounds are at most `ts_max_c`, the upper bound of the
    /// problem they are used with); the error names the first offending one.
    pub fn validate(&self, ts_max_c: f64) -> Result<(), NmpcError> {
        ordered("ts_min_day_c/ts_max_c", self.ts_min_day_c, ts_max_c)?;
        ordered("ts_min_night_c/ts_max_c", self.ts_min_night_c, ts_max_c)?;
        if self.steps_per_day > 86_400 {
            return Err(NmpcError::InvalidConfig {
                field: "steps_per_day",
                reason: format!("{} is above the limit 86400 (1 s samples)", self.steps_per_day),
            });
        }
        for (field, t) in
            [("ts_min_day_c", self.ts_min_day_c), ("ts_min_night_c", self.ts_min_night_c)]
        {
            if !(WATER_C[0]..=WATER_C[1]).contains(&t) {
                return Err(NmpcError::InvalidConfig {
                    field,
                    reason: format!("{t} C: must be a water temperature in [0, 200] C"),
                });
            }
        }
        if self.steps_per_day == 0 {
            return Err(NmpcError::InvalidConfig {
                field: "steps_per_day",
                reason: "must be >= 1".into(),
            });
        }
        if self.day_first_step > self.day_last_step || self.day_last_step >= self.steps_per_day {
            return Err(NmpcError::InvalidConfig {
                field: "day_first_step/day_last_step",
                reason: format!(
                    "needs first <= last < steps_per_day = {}, got {}..={}",
                    self.steps_per_day, self.day_first_step, self.day_last_step
                ),
            });
        }
        Ok(())
    }

    /// The bound at a step of the day (taken modulo `steps_per_day`), °C.
    pub fn at(&self, step_of_day: usize) -> f64 {
        let s = step_of_day % self.steps_per_day.max(1);
        if (self.day_first_step..=self.day_last_step).contains(&s) {
            self.ts_min_day_c
        } else {
            self.ts_min_night_c
        }
    }

    /// Writes the bound of the horizon starting at `first_step_of_day` into `out` (one value
    /// per horizon step).
    pub fn fill(&self, first_step_of_day: usize, out: &mut [f64]) {
        for (k, v) in out.iter_mut().enumerate() {
            *v = self.at(first_step_of_day + k);
        }
    }

    /// The bound of a horizon of `n_steps` steps starting at `first_step_of_day`.
    pub fn horizon(&self, first_step_of_day: usize, n_steps: usize) -> Vec<f64> {
        let mut v = vec![0.0; n_steps];
        self.fill(first_step_of_day, &mut v);
        v
    }
}

/// Where the problem's signals sit in the model's input and output vectors.
///
/// Per `docs/formats.md` §5 the model inputs are `[T0s, P_1..P_n]` and the outputs
/// `[T0r, q0, Ts_1, Tc_1, qc_1, ...]` ([`SignalMap::contract`]); other orders are given as data
/// (for instance from a model's `model.json` through [`SignalMap::from_names`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SignalMap {
    /// Index of T0s (°C) in the input vector.
    pub u_t0s: usize,
    /// Indices of the load demands P_i (kW) in the input vector; the demand forecast is given
    /// in this order. Together with `u_t0s` they must cover every input exactly once.
    pub u_demand: Vec<usize>,
    /// Index of the return temperature T0r (°C) in the output vector.
    pub y_t0r: usize,
    /// Index of the station mass flow q0 (kg/s) in the output vector.
    pub y_q0: usize,
    /// Indices of the load supply temperatures Ts_i (°C) in the output vector (any order; the
    /// bounds and the terminal cost apply to all of them).
    pub y_ts: Vec<usize>,
    /// Indices of the load flows qc_i (kg/s) in the output vector, in the order of `y_ts`, or
    /// empty when the model has none; [`PowerForm::SupplyBalance`] needs them.
    pub y_qc: Vec<usize>,
}

impl SignalMap {
    /// The `docs/formats.md` §5 layout for `n_loads` loads: inputs `[T0s, P_1..P_n]`, outputs
    /// `[T0r, q0, (Ts_i, Tc_i, qc_i) for each load]`.
    pub fn contract(n_loads: usize) -> SignalMap {
        SignalMap {
            u_t0s: 0,
            u_demand: (1..=n_loads).collect(),
            y_t0r: 0,
            y_q0: 1,
            y_ts: (0..n_loads).map(|i| 2 + 3 * i).collect(),
            y_qc: (0..n_loads).map(|i| 4 + 3 * i).collect(),
        }
    }

    /// Builds the map from column names (`model.json` `inputs`/`outputs`): `T0s`, `P_<id>`,
    /// `T0r`, `q0`, `Ts_<id>`, `qc_<id>`. Demands keep the order of the inputs; every `P_<id>`
    /// needs a matching `Ts_<id>`; `y_qc` is filled when every load has a `qc_<id>`.
    pub fn from_names<S: AsRef<str>>(inputs: &[S], outputs: &[S]) -> Result<SignalMap, NmpcError> {
        use dhs_signals::Signal;
        let find = |names: &[S], want: Signal| {
            let want = want.to_string();
            names.iter().position(|n| n.as_ref() == want)
        };
        let missing = |s: Signal| NmpcError::MissingSignal { name: s.to_string() };
        let u_t0s = find(inputs, Signal::T0s).ok_or_else(|| missing(Signal::T0s))?;
        let y_t0r = find(outputs, Signal::T0r).ok_or_else(|| missing(Signal::T0r))?;
        let y_q0 = find(outputs, Signal::Q0).ok_or_else(|| missing(Signal::Q0))?;
        let mut u_demand = Vec::new();
        let mut y_ts = Vec::new();
        let mut y_qc = Vec::new();
        for (i, name) in inputs.iter().enumerate() {
            let name = name.as_ref();
            if i == u_t0s {
                continue;
            }
            let Some(id) = Signal::demand_id(name) else {
                return Err(NmpcError::UnknownSignal { name: name.to_string() });
            };
            let j = find(outputs, Signal::Ts(id)).ok_or_else(|| missing(Signal::Ts(id)))?;
            u_demand.push(i);
            y_ts.push(j);
            y_qc.push(find(outputs, Signal::Qc(id)));
        }
        let y_qc = y_qc.into_iter().collect::<Option<Vec<usize>>>().unwrap_or_default();
        Ok(SignalMap { u_t0s, u_demand, y_t0r, y_q0, y_ts, y_qc })
    }

    /// Number of loads n.
    pub fn n_loads(&self) -> usize {
        self.u_demand.len()
    }

    /// Checks the indices against the model dimensions.
    pub fn validate(&self, n_u: usize, n_y: usize) -> Result<(), NmpcError> {
        if self.u_demand.len() + 1 != n_u {
            return Err(NmpcError::DimensionMismatch {
                what: "model inputs (T0s plus one per demand)",
                expected: self.u_demand.len() + 1,
                got: n_u,
            });
        }
        if self.y_ts.len() != self.u_demand.len() {
            return Err(NmpcError::DimensionMismatch {
                what: "supply-temperature outputs (one per demand)",
                expected: self.u_demand.len(),
                got: self.y_ts.len(),
            });
        }
        let mut seen = vec![false; n_u];
        for (what, &i) in std::iter::once(("u_t0s", &self.u_t0s))
            .chain(self.u_demand.iter().map(|i| ("u_demand", i)))
        {
            if i >= n_u {
                return Err(NmpcError::SignalIndex { what, index: i, len: n_u });
            }
            if seen[i] {
                return Err(NmpcError::DuplicateSignal { what, index: i });
            }
            seen[i] = true;
        }
        if !self.y_qc.is_empty() && self.y_qc.len() != self.y_ts.len() {
            return Err(NmpcError::DimensionMismatch {
                what: "load-flow outputs (none, or one per demand)",
                expected: self.y_ts.len(),
                got: self.y_qc.len(),
            });
        }
        for (what, &i) in [("y_t0r", &self.y_t0r), ("y_q0", &self.y_q0)]
            .into_iter()
            .chain(self.y_ts.iter().map(|i| ("y_ts", i)))
            .chain(self.y_qc.iter().map(|i| ("y_qc", i)))
        {
            if i >= n_y {
                return Err(NmpcError::SignalIndex { what, index: i, len: n_y });
            }
        }
        Ok(())
    }
}
