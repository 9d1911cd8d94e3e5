//! The closed loop one sample at a time: [`StepPolicy`], the interface of every supervisory
//! policy (the constant rule, the heating curve, the NMPC of [`NmpcController`], or a user's
//! own), and the values it is given and returns each sample.
//!
//! A sample k runs in two calls: [`StepPolicy::decide`] at its start, with the forecasts over
//! the policy's horizon, returns the T0s to apply; [`StepPolicy::observe`] at its end gets the
//! applied T0s and the plant's measurements. The pre-run only observes. [`crate::run_day`] is
//! a loop of these two calls around the plant; a runtime beside a SCADA makes the same calls
//! with the measured values.

use dhs_sim::Outputs;
use nmpc::{
    Controller, Fallback, MarginState, Observer, ObserverState, OutputOffset, QpStats, SolveInput,
    TsMargins, WarmStart,
};
use serde::{Deserialize, Serialize};

use crate::error::ControlError;
use crate::margins::ts_margins;
use crate::noise::NoiseSource;
use crate::prediction::{PredictionError, PredictionLog, prediction_error};
use crate::runner::{ControlModel, StepStatus};
use crate::scenario::{ObserverKind, Scenario};
use crate::wiring::ModelWiring;

#[cfg(test)]
mod tests;

/// What a policy is told at the start of a sample.
#[derive(Debug, Clone, Copy)]
pub struct StepInput<'a> {
    /// The sample of the test day (0-based).
    pub sample: usize,
    /// Price of each sample of the horizon, €/MWh (length [`StepPolicy::horizon_steps`]).
    pub price_eur_mwh: &'a [f64],
    /// Demand forecast over the horizon, kW, row-major samples × loads (ascending id).
    pub demand_kw: &'a [f64],
    /// Lower bound of every load's supply temperature at each sample of the horizon, °C
    /// (the scenario's schedule, before any back-off).
    pub ts_min_c: &'a [f64],
    /// Outdoor temperature of the sample, °C, when the day profile has one.
    pub t_out_c: Option<f64>,
}

/// What a policy learns at the end of a sample.
#[derive(Debug, Clone, Copy)]
pub struct Observation<'a> {
    /// The sample of the test day, or `None` in the pre-run.
    pub sample: Option<usize>,
    /// The T0s applied over the sample, °C.
    pub t0s_c: f64,
    /// The plant's outputs of the sample (values at its end, means over it).
    pub outputs: &'a Outputs,
    /// The loads' demands over the sample, kW (ascending id).
    pub demand_kw: &'a [f64],
}

/// A policy's choice for a sample, with what it did to reach it.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// T0s to apply, °C.
    pub t0s_c: f64,
    /// How T0s was chosen.
    pub status: StepStatus,
    /// The fallback applied instead of the solution, if any.
    pub fallback: Option<Fallback>,
    /// SQP iterations (0 without a solver).
    pub iterations: usize,
    /// QP solves.
    pub qp_solves: usize,
    /// QP work.
    pub qp: QpStats,
    /// Solve time, s.
    pub solve_s: f64,
    /// The plan's block values of T0s, °C (empty without a plan).
    pub plan_blocks_t0s_c: Vec<f64>,
    /// The estimated supply-temperature disturbances the decision used, K, one per load
    /// (empty without an offset-free observer).
    pub ts_disturbance_k: Vec<f64>,
}

impl Decision {
    /// A decision of a policy without a solver.
    pub fn direct(t0s_c: f64, status: StepStatus) -> Decision {
        Decision {
            t0s_c,
            status,
            fallback: None,
            iterations: 0,
            qp_solves: 0,
            qp: QpStats::default(),
            solve_s: 0.0,
            plan_blocks_t0s_c: Vec::new(),
            ts_disturbance_k: Vec::new(),
        }
    }
}

/// A supervisory policy of the station's supply temperature, driven one sample at a time.
pub trait StepPolicy {
    /// Short name for reports (`rule`, `heating_curve`, `nmpc`, ...).
    fn name(&self) -> &str;

    /// Samples of forecast the policy needs in [`StepInput`] (0: none).
    fn horizon_steps(&self) -> usize {
        0
    }

    /// The T0s for the sample starting now.
    fn decide(&mut self, input: &StepInput<'_>) -> Result<Decision, ControlError>;

    /// The outcome of the sample that just ended (also called for every pre-run sample).
    fn observe(&mut self, obs: &Observation<'_>) -> Result<(), ControlError> {
        let _ = obs;
        Ok(())
    }
}

/// The rule-based policy of the paper: a constant T0s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RulePolicy {
    /// The constant T0s, °C.
    pub t0s_c: f64,
}

impl StepPolicy for RulePolicy {
    fn name(&self) -> &str {
        "rule"
    }

    fn decide(&mut self, _: &StepInput<'_>) -> Result<Decision, ControlError> {
        Ok(Decision::direct(self.t0s_c, StepStatus::Rule))
    }
}

/// The NMPC with its observer, disturbance estimate, back-off and warm start: the NMPC of
/// the paper as a [`StepPolicy`].
///
/// Its whole state between samples is a [`ControllerState`] ([`NmpcController::save_state`],
/// [`NmpcController::restore_state`]); a controller restored from it continues exactly.
pub struct NmpcController<'a> {
    m: &'a ControlModel,
    wiring: ModelWiring,
    ctl: Controller,
    obs: Observer,
    /// The scenario's measurement noise on the outputs the observer sees (simulated
    /// sensors; none beside a real plant).
    noise: Option<NoiseSource>,
    /// Back-off of each load's lower Ts bound per horizon step, K ([`ts_margins`]).
    margins: TsMargins,
    /// Whether the test has started (the margins' miss counts restart with it).
    test_started: bool,
    last_t0s_c: f64,
    u: Vec<f64>,
    y: Vec<f64>,
    y_meas: Vec<f64>,
    zero_offset: Vec<f64>,
    /// Demand forecast in the controller's demand order, horizon × loads.
    demand_h: Vec<f64>,
    /// Lower Ts bound per horizon sample and load, with the back-off.
    ts_min_loads: Vec<f64>,
    log: Option<PredictionLog>,
}

impl std::fmt::Debug for NmpcController<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NmpcController")
            .field("model", &self.m.description)
            .field("last_t0s_c", &self.last_t0s_c)
            .finish_non_exhaustive()
    }
}

/// Everything an [`NmpcController`] carries from one sample to the next, for a state file:
/// the observer's estimate and variances, the solver's warm start, the last applied T0s, the
/// back-off and the position of the simulated measurement noise. It names the model it
/// belongs to (description, signal names and dimensions), checked on restore.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerState {
    /// Version of this layout (1).
    pub format: u32,
    /// The model's description (`pi_gru (30 states)`).
    pub model: String,
    /// The model's input names.
    pub inputs: Vec<String>,
    /// The model's output names.
    pub outputs: Vec<String>,
    /// Model states n_x.
    pub n_x: usize,
    /// The last applied T0s, °C.
    pub last_t0s_c: f64,
    /// The observer.
    pub observer: ObserverState,
    /// The SQP's warm start.
    pub warm_start: WarmStart,
    /// The back-off of the loads' lower Ts bounds: fixed, or with the adaptive margins.
    pub margins: MarginState,
    /// Whether the test had started (decisions made).
    pub test_started: bool,
    /// Words drawn from the measurement-noise generator, in decimal (`None` without noise).
    pub noise_words: Option<String>,
}

/// The layout version [`ControllerState::format`] of this code.
const STATE_FORMAT: u32 = 1;

fn state_err(reason: impl Into<String>) -> ControlError {
    ControlError::State { reason: reason.into() }
}

impl<'a> NmpcController<'a> {
    /// The NMPC of scenario `sc` on model `m` for a plant with the loads `load_ids`
    /// (ascending): the model wired to the plant's signals, the scenario's observer,
    /// back-off and measurement noise, and `prerun.t0s_c` as the last applied T0s.
    pub fn new(
        m: &'a ControlModel,
        sc: &Scenario,
        load_ids: &[u32],
    ) -> Result<NmpcController<'a>, ControlError> {
        if (m.tau_s - sc.tau_s).abs() > 1e-9 {
            return Err(ControlError::Model {
                reason: format!("tau_s = {} s differs from the scenario's {} s", m.tau_s, sc.tau_s),
            });
        }
        let nmpc_err = |source| ControlError::Nmpc { sample: None, source };
        let wiring = ModelWiring::new(&m.inputs, &m.outputs, load_ids)?;
        let ctl = Controller::new(m.model.as_ref(), sc.nmpc.clone(), wiring.signal_map().clone())
            .map_err(nmpc_err)?;
        let obs = observer(sc, m).map_err(nmpc_err)?;
        let noise = NoiseSource::new(&sc.noise, &wiring, sc.seed);
        let margins = ts_margins(sc, m, &wiring)?;
        let d = m.model.dims();
        let (horizon, n) = (sc.nmpc.horizon_steps, load_ids.len());
        Ok(NmpcController {
            m,
            wiring,
            ctl,
            obs,
            noise,
            margins,
            test_started: false,
            last_t0s_c: sc.prerun.t0s_c,
            u: vec![0.0; d.n_u],
            y: vec![0.0; d.n_y],
            y_meas: vec![0.0; d.n_y],
            zero_offset: vec![0.0; d.n_y],
            demand_h: vec![0.0; horizon * n],
            ts_min_loads: vec![0.0; horizon * n],
            log: None,
        })
    }

    /// Logs x̂(k|k−1), d̂, the applied input and the true outputs of every test-day sample,
    /// for [`NmpcController::prediction_error`] (memory grows by a state per sample).
    pub fn with_prediction_log(mut self) -> NmpcController<'a> {
        let d = self.m.model.dims();
        self.log = Some(PredictionLog::new(d.n_x, d.n_u, d.n_y));
        self
    }

    /// The model wiring.
    pub fn wiring(&self) -> &ModelWiring {
        &self.wiring
    }

    /// The observer.
    pub fn observer(&self) -> &Observer {
        &self.obs
    }

    /// The back-off of each load's lower Ts bound, K, by load (ascending id).
    pub fn ts_backoff_by_load(&self) -> Vec<f64> {
        let mut by_output = vec![f64::NAN; self.y.len()];
        for (&j, &b) in self.wiring.signal_map().y_ts.iter().zip(&self.margins.state().fixed_k) {
            by_output[j] = b;
        }
        self.wiring.ts_by_load(&by_output)
    }

    /// The back-off of the loads' lower Ts bounds (fixed, or with the adaptive margins).
    pub fn margins(&self) -> &TsMargins {
        &self.margins
    }

    /// Saved margins rebuilt, when they are of this controller's kind: the same loads, and
    /// adaptive (with the same model dimensions, supply-temperature rows and horizon) exactly
    /// when this controller's are.
    fn restored_margins(&self, saved: &MarginState) -> Result<TsMargins, ControlError> {
        let now = self.margins.state();
        let same = saved.fixed_k.len() == now.fixed_k.len()
            && match (&saved.adaptive, &now.adaptive) {
                (None, None) => true,
                (Some(a), Some(b)) => {
                    a.dims == b.dims && a.ts_rows == b.ts_rows && a.horizon == b.horizon
                }
                _ => false,
            };
        if !same {
            return Err(state_err(format!(
                "`margins` are of another controller ({} loads, {}; this one: {} loads, {})",
                saved.fixed_k.len(),
                if saved.adaptive.is_some() { "adaptive" } else { "fixed" },
                now.fixed_k.len(),
                if now.adaptive.is_some() { "adaptive" } else { "fixed" },
            )));
        }
        TsMargins::from_state(saved.clone()).map_err(|e| state_err(format!("margins: {e}")))
    }

    /// The model's prediction error along the logged samples ([`crate::prediction_error`]);
    /// `None` without [`NmpcController::with_prediction_log`].
    pub fn prediction_error(&self) -> Option<PredictionError> {
        let log = self.log.as_ref()?;
        let map = self.wiring.signal_map();
        let horizon = self.ctl.config().horizon_steps;
        Some(prediction_error(self.m.model.as_ref(), log, horizon, &map.y_ts, map.y_t0r))
    }

    /// The controller's state between samples.
    pub fn save_state(&self) -> ControllerState {
        ControllerState {
            format: STATE_FORMAT,
            model: self.m.description.clone(),
            inputs: self.m.inputs.clone(),
            outputs: self.m.outputs.clone(),
            n_x: self.m.model.dims().n_x,
            last_t0s_c: self.last_t0s_c,
            observer: self.obs.snapshot(),
            warm_start: self.ctl.warm_start(),
            margins: self.margins.state().clone(),
            test_started: self.test_started,
            noise_words: self.noise.as_ref().map(|n| n.words_drawn().to_string()),
        }
    }

    /// Continues from a state saved by a controller of the same model and scenario. A state
    /// of another model (description, signals, n_x), layout or shape is an error and changes
    /// nothing.
    pub fn restore_state(&mut self, s: &ControllerState) -> Result<(), ControlError> {
        if s.format != STATE_FORMAT {
            return Err(state_err(format!(
                "format {} (this version reads {STATE_FORMAT})",
                s.format
            )));
        }
        let m = self.m;
        if s.model != m.description
            || s.inputs != m.inputs
            || s.outputs != m.outputs
            || s.n_x != m.model.dims().n_x
        {
            return Err(state_err(format!(
                "saved for the model `{}` ({} inputs, {} outputs, {} states), the controller \
                 runs `{}` ({} inputs, {} outputs, {} states)",
                s.model,
                s.inputs.len(),
                s.outputs.len(),
                s.n_x,
                m.description,
                m.inputs.len(),
                m.outputs.len(),
                m.model.dims().n_x
            )));
        }
        if !s.last_t0s_c.is_finite() {
            return Err(state_err("`last_t0s_c` is not finite"));
        }
        let margins = self.restored_margins(&s.margins)?;
        let words = match (&s.noise_words, &self.noise) {
            (None, None) => None,
            (Some(w), Some(_)) => Some(w.parse::<u128>().map_err(|_| {
                state_err(format!("`noise_words` = {w:?} is not a non-negative integer"))
            })?),
            (Some(_), None) => return Err(state_err("saved with measurement noise, run without")),
            (None, Some(_)) => return Err(state_err("saved without measurement noise, run with")),
        };
        // Check both solver parts before changing either.
        let mut obs = self.obs.clone();
        obs.restore(&s.observer).map_err(|e| state_err(format!("observer: {e}")))?;
        self.ctl
            .restore_warm_start(&s.warm_start)
            .map_err(|e| state_err(format!("solver: {e}")))?;
        self.obs = obs;
        self.last_t0s_c = s.last_t0s_c;
        self.margins = margins;
        self.test_started = s.test_started;
        if let (Some(n), Some(w)) = (self.noise.as_mut(), words) {
            n.set_words_drawn(w);
        }
        Ok(())
    }
}

impl StepPolicy for NmpcController<'_> {
    fn name(&self) -> &str {
        "nmpc"
    }

    fn horizon_steps(&self) -> usize {
        self.ctl.config().horizon_steps
    }

    /// The NMPC gets the observer's x̂(k|k−1), the last applied T0s, the price, the demand
    /// forecast and, for each load, the bound plus its back-off; with an offset-free
    /// observer it predicts on the model plus the estimated output disturbances
    /// ([`nmpc::OutputOffset`]).
    fn decide(&mut self, input: &StepInput<'_>) -> Result<Decision, ControlError> {
        let k = input.sample;
        let nmpc_err = |source| ControlError::Nmpc { sample: Some(k), source };
        let horizon = self.horizon_steps();
        let slots = self.wiring.demand_loads();
        let n = slots.len();
        if input.price_eur_mwh.len() != horizon
            || input.ts_min_c.len() != horizon
            || input.demand_kw.len() != horizon * n
        {
            return Err(ControlError::Model {
                reason: format!(
                    "the step input has {} prices, {} bounds and {} demands for a horizon of \
                     {horizon} samples and {n} loads",
                    input.price_eur_mwh.len(),
                    input.ts_min_c.len(),
                    input.demand_kw.len()
                ),
            });
        }
        for j in 0..horizon {
            let plant = &input.demand_kw[j * n..(j + 1) * n];
            for (slot, &i) in slots.iter().enumerate() {
                self.demand_h[j * n + slot] = plant[i];
            }
        }
        if !self.test_started {
            self.margins.reset_counts();
            self.test_started = true;
        }
        self.margins.tighten(input.ts_min_c, &mut self.ts_min_loads).map_err(nmpc_err)?;
        let solve_input = SolveInput {
            x0: self.obs.state(),
            last_t0s_c: self.last_t0s_c,
            price_eur_mwh: input.price_eur_mwh,
            demand_kw: &self.demand_h,
            ts_min_c: &self.ts_min_loads,
        };
        let offset = self.obs.disturbance().unwrap_or(&self.zero_offset);
        let pred = OutputOffset::new(self.m.model.as_ref(), offset).map_err(nmpc_err)?;
        let rep = self.ctl.solve(&pred, &solve_input).map_err(nmpc_err)?;
        Ok(Decision {
            t0s_c: rep.applied_t0s_c,
            status: StepStatus::Solver(rep.status),
            fallback: rep.fallback,
            iterations: rep.iterations,
            qp_solves: rep.qp_solves,
            qp: rep.qp,
            solve_s: rep.solve_time_s,
            plan_blocks_t0s_c: rep.plan_blocks_t0s_c,
            ts_disturbance_k: self
                .obs
                .disturbance()
                .map_or_else(Vec::new, |d| self.wiring.ts_by_load(d)),
        })
    }

    /// The observer's update with the applied input, the measured demands and the measured
    /// outputs (with the scenario's measurement noise, if any).
    fn observe(&mut self, o: &Observation<'_>) -> Result<(), ControlError> {
        self.wiring.input(o.t0s_c, o.demand_kw, &mut self.u);
        self.wiring.measured(o.outputs, &mut self.y);
        if o.sample.is_some()
            && let Some(log) = self.log.as_mut()
        {
            // x̂(k|k−1) and d̂ as the NMPC got them, and the plant's true outputs.
            log.push(
                self.obs.state(),
                self.obs.disturbance().unwrap_or(&self.zero_offset),
                &self.u,
                &self.y,
            );
        }
        self.y_meas.copy_from_slice(&self.y);
        if let Some(n) = self.noise.as_mut() {
            n.apply(&mut self.y_meas);
        }
        let nmpc_err = |source| ControlError::Nmpc { sample: o.sample, source };
        let (model, obs) = (self.m.model.as_ref(), &self.obs);
        self.margins
            .observe(model, obs.state(), obs.disturbance(), &self.u, &self.y_meas)
            .map_err(nmpc_err)?;
        self.obs.update(model, &self.u, &self.y_meas).map_err(nmpc_err)?;
        self.last_t0s_c = o.t0s_c;
        Ok(())
    }
}

/// The observer of the scenario for `m`.
fn observer(sc: &Scenario, m: &ControlModel) -> Result<Observer, nmpc::NmpcError> {
    let (model, scale, o) = (m.model.as_ref(), &m.output_std, &sc.observer);
    match o.kind {
        ObserverKind::OpenLoop => Ok(Observer::open_loop(model)),
        ObserverKind::Ekf => Observer::ekf(model, scale, &o.ekf),
        ObserverKind::OffsetFree => {
            Observer::offset_free(model, scale, o.ekf.measurement_std, &o.disturbance)
        }
        ObserverKind::EkfOffsetFree => {
            Observer::offset_free_ekf(model, scale, &o.ekf, &o.disturbance)
        }
    }
}
