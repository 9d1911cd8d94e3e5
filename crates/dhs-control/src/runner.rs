//! [`run_day`]: the pre-run and the test day of a closed loop, sample by sample.

use std::time::Instant;

use dhs_graph::Network;
use dhs_sim::{Outputs, Simulator};
use nmpc::{
    Controller, Fallback, Observer, OutputOffset, QpStats, SolveInput, SolveStatus, TsMargins,
};
use rnn_core::SequenceModel;

use crate::error::{ControlError, field_err};
use crate::forecast::DemandForecast;
use crate::margins::{MarginSummary, margin_summary, ts_margins};
use crate::metrics::{DayMetrics, MetricParams, StepSample, day_metrics};
use crate::noise::NoiseSource;
use crate::prediction::{PredictionError, PredictionLog, prediction_error};
use crate::profile::DayProfile;
use crate::scenario::{ObserverKind, Scenario};
use crate::wiring::ModelWiring;

/// A model for the NMPC in physical units, with the names of its signals (`docs/formats.md`
/// §5) and what the observer needs to know of it.
pub struct ControlModel {
    /// The model: inputs and outputs in physical units.
    pub model: Box<dyn SequenceModel>,
    /// Input names, model order (`T0s`, `P_<id>`).
    pub inputs: Vec<String>,
    /// Output names, model order (`T0r`, `q0`, `Ts_<id>`, ...).
    pub outputs: Vec<String>,
    /// Scale of every output (model order; the training std), the filters' measurement
    /// scales.
    pub output_std: Vec<f64>,
    /// Sample time of the model, s.
    pub tau_s: f64,
    /// Short description for reports, e.g. `pi_gru (30 states)`.
    pub description: String,
    /// The quantiles of the model's prediction error on its validation block (`model.json`'s
    /// `validation_error`), from which `backoff.model_quantile` sizes the back-off.
    pub validation_error: Option<pi_rnn::ErrorQuantiles>,
}

impl std::fmt::Debug for ControlModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ControlModel")
            .field("dims", &self.model.dims())
            .field("inputs", &self.inputs)
            .field("outputs", &self.outputs)
            .field("tau_s", &self.tau_s)
            .field("description", &self.description)
            .finish()
    }
}

impl ControlModel {
    /// Loads a model from `model.json` text and `model.safetensors` bytes (every kind: the PI
    /// models and the standard GRU/LSTM), in physical units with the file's statistics.
    pub fn from_model_files(
        model_json: &str,
        safetensors: &[u8],
    ) -> Result<ControlModel, ControlError> {
        Ok(ControlModel::from_loaded(pi_rnn::LoadedModel::from_bytes(model_json, safetensors)?)?)
    }

    /// A model loaded by `pi-rnn` ([`pi_rnn::LoadedModel`]), with its training std as the
    /// output scales.
    pub fn from_loaded(loaded: pi_rnn::LoadedModel) -> Result<ControlModel, pi_rnn::PiRnnError> {
        let output_std = loaded.normalization(loaded.outputs())?.std().to_vec();
        let (inputs, outputs) = (loaded.inputs().to_vec(), loaded.outputs().to_vec());
        let (kind, tau_s) = (loaded.kind(), loaded.tau_s());
        let validation_error = loaded.validation_error().cloned();
        let model = loaded.into_model();
        let n_x = model.dims().n_x;
        Ok(ControlModel {
            model: Box::new(model),
            inputs,
            outputs,
            output_std,
            tau_s,
            description: format!("{} ({n_x} states)", kind_name(kind)),
            validation_error,
        })
    }

    /// A freshly identified model ([`pi_rnn::identify`]), in physical units.
    pub fn from_identified(id: &pi_rnn::Identified) -> Result<ControlModel, ControlError> {
        ControlModel::from_model_files(&id.model_json()?, &id.safetensors()?)
    }
}

/// The `model.json` spelling of a model kind.
fn kind_name(kind: pi_rnn::ModelKind) -> &'static str {
    match kind {
        pi_rnn::ModelKind::Gru => "gru",
        pi_rnn::ModelKind::Lstm => "lstm",
        pi_rnn::ModelKind::PiGru => "pi_gru",
        pi_rnn::ModelKind::PiLstm => "pi_lstm",
        pi_rnn::ModelKind::Arx => "arx",
        pi_rnn::ModelKind::Oe => "oe",
        pi_rnn::ModelKind::Ss => "ss",
    }
}

/// Which controller runs the day.
#[derive(Debug, Clone, Copy)]
pub enum Policy<'a> {
    /// The rule-based policy: the scenario's constant T0s.
    Rule,
    /// The economic NMPC on a model.
    Nmpc(&'a ControlModel),
}

impl Policy<'_> {
    /// `rule` or `nmpc`.
    pub fn name(&self) -> &'static str {
        match self {
            Policy::Rule => "rule",
            Policy::Nmpc(_) => "nmpc",
        }
    }
}

/// How a sample's T0s was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepStatus {
    /// The rule-based policy.
    Rule,
    /// The NMPC's solve ended with this status.
    Solver(SolveStatus),
}

impl StepStatus {
    /// `rule`, or the solver status's name (`Converged`, `MaxIterations`, ...).
    pub fn label(&self) -> String {
        match self {
            StepStatus::Rule => "rule".to_string(),
            StepStatus::Solver(s) => format!("{s:?}"),
        }
    }
}

/// One sample of the test day.
#[derive(Debug, Clone, PartialEq)]
pub struct StepRecord {
    /// The plant's outputs of the sample: the values at its end, (k + 1) τs, and the means
    /// over it (the time convention of `docs/formats.md` §4).
    pub out: Outputs,
    /// Price of the sample, €/MWh.
    pub price_eur_mwh: f64,
    /// Lower bound of the load supply temperatures at the sample, °C.
    pub ts_min_c: f64,
    /// Applied T0s, °C.
    pub t0s_c: f64,
    /// The plan's block values of T0s, °C (empty for the rule).
    pub plan_blocks_t0s_c: Vec<f64>,
    /// How T0s was chosen.
    pub status: StepStatus,
    /// The fallback applied instead of the solution, if any.
    pub fallback: Option<Fallback>,
    /// SQP iterations.
    pub iterations: usize,
    /// QP solves (iterations plus second-order corrections).
    pub qp_solves: usize,
    /// Clarabel work of the solve.
    pub qp: QpStats,
    /// Solve time, s.
    pub solve_s: f64,
    /// The offset-free observer's estimate of the supply-temperature disturbances that the
    /// NMPC predicted with (one per load, plant order, K; empty for the other observers and
    /// the rule).
    pub ts_disturbance_k: Vec<f64>,
}

/// The outcome of [`run_day`].
#[derive(Debug, Clone)]
pub struct DayRun {
    /// One record per sample of the test day.
    pub records: Vec<StepRecord>,
    /// Plant stored heat at the start of the test day, kJ.
    pub stored_start_kj: f64,
    /// Plant stored heat at its end, kJ.
    pub stored_end_kj: f64,
    /// The day's indexes, computed on the plant.
    pub metrics: DayMetrics,
    /// Skipped EKF measurement updates (pre-run and test day).
    pub ekf_skipped: usize,
    /// The model's prediction error along the applied trajectory (NMPC only).
    pub prediction: Option<PredictionError>,
    /// Wall-clock time of the pre-run and the test day, s.
    pub wall_s: f64,
    /// The back-off of each load's lower Ts bound, K, by load (ascending id; empty for the
    /// rule-based policy).
    pub ts_backoff_by_load: Vec<f64>,
    /// The adaptive margins added to that back-off (`None` without `backoff.adaptive` and
    /// for the rule-based policy).
    pub ts_margins: Option<MarginSummary>,
}

impl DayRun {
    /// The QP work summed over the day.
    pub fn qp_totals(&self) -> QpStats {
        self.records.iter().fold(QpStats::default(), |a, r| QpStats {
            clarabel_solves: a.clarabel_solves + r.qp.clarabel_solves,
            soft_rows: a.soft_rows + r.qp.soft_rows,
            interior_point_iterations: a.interior_point_iterations + r.qp.interior_point_iterations,
            solver_builds: a.solver_builds + r.qp.solver_builds,
            in_place_updates: a.in_place_updates + r.qp.in_place_updates,
            structured_solves: a.structured_solves + r.qp.structured_solves,
            structured_fallbacks: a.structured_fallbacks + r.qp.structured_fallbacks,
        })
    }
}

/// The NMPC's parts during a day.
struct NmpcParts<'a> {
    m: &'a ControlModel,
    wiring: ModelWiring,
    ctl: Controller,
    obs: Observer,
    noise: Option<NoiseSource>,
    /// The observer's measurement: the true outputs plus the scenario's noise.
    y_meas: Vec<f64>,
    /// Back-off of each load's lower Ts bound per horizon step, K ([`ts_margins`]).
    margins: TsMargins,
}

impl NmpcParts<'_> {
    /// The model's input `u` and the plant's true outputs `y` (model order) of a sample.
    fn sample(&self, t0s: f64, demand: &[f64], out: &Outputs, u: &mut [f64], y: &mut [f64]) {
        self.wiring.input(t0s, demand, u);
        self.wiring.measured(out, y);
    }

    /// The observer's update with the applied input and the true outputs, measured with the
    /// scenario's noise, if any.
    fn observe(&mut self, u: &[f64], y: &[f64]) -> Result<(), nmpc::NmpcError> {
        self.y_meas.copy_from_slice(y);
        if let Some(n) = self.noise.as_mut() {
            n.apply(&mut self.y_meas);
        }
        let (model, obs) = (self.m.model.as_ref(), &self.obs);
        self.margins.observe(model, obs.state(), obs.disturbance(), u, &self.y_meas)?;
        self.obs.update(self.m.model.as_ref(), u, &self.y_meas)
    }
}

/// The back-off of each load's lower Ts bound in the controller's order (`y_ts` of the signal
/// map), K: `backoff.ts_min_k` plus, with `backoff.model_quantile = p`, `max(0, Q_p)` of the
/// model's validation error for that output ([`pi_rnn::ErrorQuantiles`]): the free-run
/// statistic with the open-loop observer, the horizon statistic with the others (they correct
/// the prediction from the measurements).
pub fn ts_backoff(
    sc: &Scenario,
    m: &ControlModel,
    wiring: &ModelWiring,
) -> Result<Vec<f64>, ControlError> {
    let b = &sc.backoff;
    let y_ts = &wiring.signal_map().y_ts;
    let Some(p) = b.model_quantile else {
        return Ok(vec![b.ts_min_k; y_ts.len()]);
    };
    let q = m.validation_error.as_ref().ok_or_else(|| ControlError::Model {
        reason: "`backoff.model_quantile` needs the model's `validation_error`, which its \
                 model.json does not record"
            .into(),
    })?;
    let statistic = match sc.observer.kind {
        ObserverKind::OpenLoop => pi_rnn::ErrorStatistic::FreeRun,
        _ => pi_rnn::ErrorStatistic::Horizon,
    };
    y_ts.iter()
        .map(|&j| {
            let name = &m.outputs[j];
            let v = q.quantile(statistic, name, p).ok_or_else(|| ControlError::Model {
                reason: format!(
                    "`validation_error` of model.json has no quantile at level {p} for `{name}` \
                     (levels {:?})",
                    q.levels
                ),
            })?;
            Ok(b.ts_min_k + v.max(0.0))
        })
        .collect()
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

/// Runs the pre-run and the test day of `scenario` on the plant of `network`.
///
/// 1. Pre-run: the plant starts in the steady state of the day's first sample and is driven
///    for `prerun.steps` samples at `prerun.t0s_c` over the day profile; the observer follows
///    (washout of the model state from zero).
/// 2. Test day, for k = 0..steps: the NMPC gets the observer's x̂(k|k−1), the last applied T0s,
///    the price, the demand forecast and the lower bound of the load supply temperatures
///    over its horizon (samples k..k+N−1 of the day, wrapping) and returns T0s(k) (the
///    rule-based policy returns its constant). With an offset-free observer the NMPC predicts
///    on the model plus the estimated output disturbances ([`nmpc::OutputOffset`]); with any
///    observer the bound it gets for each load is the schedule plus that load's back-off
///    ([`ts_backoff`]) and, with `backoff.adaptive`, its adaptive margin at each horizon
///    step ([`ts_margins`]). The plant runs sample k with T0s(k) and the true demands; the
///    observer is updated with the applied input, the measured demands and the measured
///    outputs (with the scenario's measurement noise, if any). Before each observer update
///    (pre-run and test day) the adaptive margins compare their lead predictions with the
///    measurement and adapt ([`nmpc::TsMargins::observe`]); their miss counts restart with
///    the test day.
/// 3. The indexes of [`crate::metrics`] on the plant's samples, and (NMPC) the model's
///    prediction error along the applied trajectory.
///
/// `progress(k, cost)` is called after every test-day sample with the samples done and the
/// cost so far (€).
pub fn run_day(
    network: &Network,
    sc: &Scenario,
    profile: &DayProfile,
    policy: Policy<'_>,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<DayRun, ControlError> {
    let start = Instant::now();
    sc.validate()?;
    let load_ids: Vec<u32> = network.load_ids().iter().map(|id| id.0).collect();
    if profile.n_loads() != load_ids.len() {
        return Err(ControlError::Day {
            row: None,
            reason: format!(
                "the day has {} loads, the network {}",
                profile.n_loads(),
                load_ids.len()
            ),
        });
    }
    let steps_per_day = sc.ts_min.steps_per_day;
    if profile.len() != steps_per_day {
        return Err(field_err(
            "nmpc.steps_per_day",
            format!("{steps_per_day}, but the day has {} samples of {} s", profile.len(), sc.tau_s),
        ));
    }
    let mut sim = Simulator::new(network, sc.sim).map_err(ControlError::PlantSetup)?;
    let nmpc_err = |sample: Option<usize>| move |source| ControlError::Nmpc { sample, source };
    let mut parts = match policy {
        Policy::Rule => None,
        Policy::Nmpc(m) => {
            if (m.tau_s - sc.tau_s).abs() > 1e-9 {
                return Err(ControlError::Model {
                    reason: format!(
                        "tau_s = {} s differs from the scenario's {} s",
                        m.tau_s, sc.tau_s
                    ),
                });
            }
            let wiring = ModelWiring::new(&m.inputs, &m.outputs, &load_ids)?;
            let ctl =
                Controller::new(m.model.as_ref(), sc.nmpc.clone(), wiring.signal_map().clone())
                    .map_err(nmpc_err(None))?;
            let obs = observer(sc, m).map_err(nmpc_err(None))?;
            let noise = NoiseSource::new(&sc.noise, &wiring, sc.seed);
            let y_meas = vec![0.0; m.model.dims().n_y];
            let margins = ts_margins(sc, m, &wiring)?;
            Some(NmpcParts { m, wiring, ctl, obs, noise, y_meas, margins })
        }
    };
    let (n_u, n_y) = parts.as_ref().map_or((0, 0), |p| {
        let d = p.m.model.dims();
        (d.n_u, d.n_y)
    });
    let mut u = vec![0.0; n_u];
    let mut y = vec![0.0; n_y];
    let zero_offset = vec![0.0; n_y];
    // Pre-run.
    let t_pre = sc.prerun.t0s_c;
    sim.init_steady(t_pre, profile.demand(0)).map_err(ControlError::PlantSetup)?;
    for k in 0..sc.prerun.steps {
        let d = profile.demand(k);
        let out = sim.step(t_pre, d).map_err(|source| ControlError::Plant {
            phase: "pre-run",
            sample: k,
            source,
        })?;
        if let Some(p) = parts.as_mut() {
            p.sample(t_pre, d, out, &mut u, &mut y);
            p.observe(&u, &y).map_err(nmpc_err(None))?;
        }
    }
    let stored_start_kj = sim.outputs().stored_heat_kj;
    if let Some(p) = parts.as_mut() {
        p.margins.reset_counts();
    }
    // Test day.
    let horizon = sc.nmpc.horizon_steps;
    let n_loads = load_ids.len();
    let mut forecast = DemandForecast::new(sc.forecast, sc.seed);
    let mut price_h = vec![0.0; horizon];
    let mut demand_h = vec![0.0; horizon * n_loads];
    let mut ts_min_h = vec![0.0; horizon];
    let mut ts_min_loads = vec![0.0; horizon * n_loads];
    let mut last_t0s = t_pre;
    let mut records = Vec::with_capacity(sc.steps);
    let mut pred_log = parts
        .as_ref()
        .map(|p| {
            let d = p.m.model.dims();
            PredictionLog::new(d.n_x, d.n_u, d.n_y)
        })
        .unwrap_or_default();
    let mut samples = Vec::with_capacity(sc.steps);
    let mut cost_so_far = 0.0;
    for k in 0..sc.steps {
        let day_step = k % steps_per_day;
        let mut rec = StepRecord {
            out: Outputs::default(),
            price_eur_mwh: profile.price(k),
            ts_min_c: sc.ts_min.at(day_step),
            t0s_c: sc.rule.t0s_c,
            plan_blocks_t0s_c: Vec::new(),
            status: StepStatus::Rule,
            fallback: None,
            iterations: 0,
            qp_solves: 0,
            qp: QpStats::default(),
            solve_s: 0.0,
            ts_disturbance_k: Vec::new(),
        };
        if let Some(p) = parts.as_mut() {
            for (j, v) in price_h.iter_mut().enumerate() {
                *v = profile.price(k + j);
            }
            forecast.fill(profile, k, horizon, p.wiring.demand_loads(), &mut demand_h);
            sc.ts_min.fill(day_step, &mut ts_min_h);
            p.margins.tighten(&ts_min_h, &mut ts_min_loads).map_err(nmpc_err(Some(k)))?;
            let input = SolveInput {
                x0: p.obs.state(),
                last_t0s_c: last_t0s,
                price_eur_mwh: &price_h,
                demand_kw: &demand_h,
                ts_min_c: &ts_min_loads,
            };
            let offset = p.obs.disturbance().unwrap_or(&zero_offset);
            let pred = OutputOffset::new(p.m.model.as_ref(), offset).map_err(nmpc_err(Some(k)))?;
            let rep = p.ctl.solve(&pred, &input).map_err(nmpc_err(Some(k)))?;
            if let Some(dist) = p.obs.disturbance() {
                rec.ts_disturbance_k = p.wiring.ts_by_load(dist);
            }
            rec.t0s_c = rep.applied_t0s_c;
            rec.status = StepStatus::Solver(rep.status);
            rec.fallback = rep.fallback;
            rec.iterations = rep.iterations;
            rec.qp_solves = rep.qp_solves;
            rec.qp = rep.qp;
            rec.solve_s = rep.solve_time_s;
            rec.plan_blocks_t0s_c = rep.plan_blocks_t0s_c;
        }
        let d = profile.demand(k);
        let out = sim.step(rec.t0s_c, d).map_err(|source| ControlError::Plant {
            phase: "test-day",
            sample: k,
            source,
        })?;
        if let Some(p) = parts.as_mut() {
            // The log holds x̂(k|k−1) and d̂ as the NMPC got them and the plant's true outputs.
            p.sample(rec.t0s_c, d, out, &mut u, &mut y);
            pred_log.push(p.obs.state(), p.obs.disturbance().unwrap_or(&zero_offset), &u, &y);
            p.observe(&u, &y).map_err(nmpc_err(Some(k)))?;
        }
        last_t0s = rec.t0s_c;
        rec.out = out.clone();
        let s = StepSample {
            price_eur_mwh: rec.price_eur_mwh,
            p0_kw: out.mean_p0_kw,
            demand_kw: d.iter().sum(),
            delivered_kw: out.mean_load_kw,
            ground_loss_kw: out.mean_p_loss_kw,
            unmet_kw: out.mean_unmet_kw,
            t0r_c: out.t0r_c,
            ts_c: out.ts_c.clone(),
            ts_min_c: rec.ts_min_c,
        };
        cost_so_far += s.price_eur_mwh * s.p0_kw / 1000.0 * sc.tau_s / 3600.0 / sc.nmpc.eta;
        samples.push(s);
        records.push(rec);
        progress(k + 1, cost_so_far);
    }
    let params = MetricParams {
        tau_s: sc.tau_s,
        eta: sc.nmpc.eta,
        ts_max_c: sc.nmpc.ts_max_c,
        t0r_min_c: sc.nmpc.t0r_min_c,
        t0r_max_c: sc.nmpc.t0r_max_c,
        mean_price_eur_mwh: profile.mean_price(),
    };
    let stored_end_kj = sim.outputs().stored_heat_kj;
    let metrics = day_metrics(&samples, &params, stored_start_kj, stored_end_kj);
    let ekf_skipped = parts.as_ref().map_or(0, |p| p.obs.skipped_updates());
    let prediction = parts.as_ref().map(|p| {
        let map = p.wiring.signal_map();
        prediction_error(p.m.model.as_ref(), &pred_log, horizon, &map.y_ts, map.y_t0r)
    });
    let ts_backoff_by_load = parts.as_ref().map_or_else(Vec::new, |p| {
        let mut by_output = vec![f64::NAN; n_y];
        for (&j, &b) in p.wiring.signal_map().y_ts.iter().zip(&p.margins.state().fixed_k) {
            by_output[j] = b;
        }
        p.wiring.ts_by_load(&by_output)
    });
    let ts_margins = match &parts {
        Some(p) => margin_summary(sc, p.m, &p.wiring, &p.margins)?,
        None => None,
    };
    Ok(DayRun {
        records,
        stored_start_kj,
        stored_end_kj,
        metrics,
        ekf_skipped,
        prediction,
        wall_s: start.elapsed().as_secs_f64(),
        ts_backoff_by_load,
        ts_margins,
    })
}
