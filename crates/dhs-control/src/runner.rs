//! [`run_day`]: the pre-run and the test day of a closed loop, sample by sample.

use std::time::Instant;

use dhs_graph::Network;
use dhs_sim::{Outputs, Simulator};
use nmpc::{Fallback, QpStats, SolveStatus};
use rnn_core::SequenceModel;

use crate::error::{ControlError, field_err};
use crate::forecast::HorizonForecast;
use crate::heating_curve::HeatingCurve;
use crate::margins::{MarginSummary, margin_summary};
use crate::metrics::{DayMetrics, MetricParams, StepSample, day_metrics};
use crate::prediction::PredictionError;
use crate::profile::DayProfile;
use crate::scenario::{ObserverKind, Scenario};
use crate::step::{NmpcController, Observation, RulePolicy, StepInput, StepPolicy};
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
    /// The scenario's heating curve ([`crate::HeatingCurve`]).
    HeatingCurve,
    /// The economic NMPC on a model.
    Nmpc(&'a ControlModel),
}

impl Policy<'_> {
    /// `rule`, `heating_curve` or `nmpc`.
    pub fn name(&self) -> &'static str {
        match self {
            Policy::Rule => "rule",
            Policy::HeatingCurve => "heating_curve",
            Policy::Nmpc(_) => "nmpc",
        }
    }
}

/// How a sample's T0s was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepStatus {
    /// The rule-based policy.
    Rule,
    /// The heating curve.
    HeatingCurve,
    /// The NMPC's solve ended with this status.
    Solver(SolveStatus),
}

impl StepStatus {
    /// `rule`, `heating_curve`, or the solver status's name (`Converged`, `MaxIterations`, ...).
    pub fn label(&self) -> String {
        match self {
            StepStatus::Rule => "rule".to_string(),
            StepStatus::HeatingCurve => "heating_curve".to_string(),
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
    /// The day's indexes, computed on the plant (over every sample of a run of several
    /// days).
    pub metrics: DayMetrics,
    /// For a run of more than one day (`steps > nmpc.steps_per_day`): the indexes of each day
    /// (the last one possibly partial), the storage correction at that day's mean price.
    pub days: Vec<DayMetrics>,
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

/// Runs the pre-run and the test day of `scenario` on the plant of `network` with a built-in
/// policy ([`run_day_with`] and, for the NMPC, an [`NmpcController`] with its diagnostics).
///
/// 1. Pre-run: the plant starts in the steady state of the pre-run's first sample and is
///    driven for `prerun.steps` samples at `prerun.t0s_c` over the profile; the observer
///    follows (washout of the model state from zero).
/// 2. Test day, for k = 0..steps: the NMPC gets the observer's x̂(k|k−1), the last applied T0s,
///    the price, the demand forecast and the lower bound of the load supply temperatures
///    over its horizon (samples k..k+N−1 of the profile, wrapping) and returns T0s(k) (the
///    rule-based policy returns its constant, the heating curve its value at the outdoor
///    temperature). With an offset-free observer the NMPC predicts
///    on the model plus the estimated output disturbances ([`nmpc::OutputOffset`]); with any
///    observer the bound it gets for each load is the schedule plus that load's back-off
///    ([`ts_backoff`]) and, with `backoff.adaptive`, its adaptive margin at each horizon
///    step ([`crate::ts_margins`]). The plant runs sample k with T0s(k) and the true demands; the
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
    let load_ids = check_day(network, sc, profile)?;
    let mut run = match policy {
        Policy::Rule => {
            run_day_with(network, sc, profile, &mut RulePolicy { t0s_c: sc.rule.t0s_c }, progress)?
        }
        Policy::HeatingCurve => {
            run_day_with(network, sc, profile, &mut HeatingCurve::from_scenario(sc)?, progress)?
        }
        Policy::Nmpc(m) => {
            let mut c = NmpcController::new(m, sc, &load_ids)?.with_prediction_log();
            let mut run = run_day_with(network, sc, profile, &mut c, progress)?;
            run.ekf_skipped = c.observer().skipped_updates();
            run.prediction = c.prediction_error();
            run.ts_backoff_by_load = c.ts_backoff_by_load();
            run.ts_margins = margin_summary(sc, m, c.wiring(), c.margins())?;
            run
        }
    };
    run.wall_s = start.elapsed().as_secs_f64();
    Ok(run)
}

/// Checks the scenario and that the day fits the network and the scenario's clock; the
/// network's load ids (ascending).
fn check_day(
    network: &Network,
    sc: &Scenario,
    profile: &DayProfile,
) -> Result<Vec<u32>, ControlError> {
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
    let Some(days) = profile.days(steps_per_day) else {
        return Err(field_err(
            "nmpc.steps_per_day",
            format!(
                "{steps_per_day}, but the profile has {} samples of {} s, not a whole number \
                 of days",
                profile.len(),
                sc.tau_s
            ),
        ));
    };
    // A profile of several days is a period: the run must stay inside it (a one-day profile
    // repeats).
    let needed = sc.first_day + sc.steps.div_ceil(steps_per_day);
    if days > 1 && needed > days {
        return Err(field_err(
            "steps",
            format!(
                "{} samples from day {} need days {}..{} of the profile, which has {days} days",
                sc.steps,
                sc.first_day,
                sc.first_day,
                needed - 1
            ),
        ));
    }
    if days == 1 && sc.first_day > 0 {
        return Err(field_err("first_day", "a profile of one day has only day 0"));
    }
    Ok(load_ids)
}

/// [`run_day`] with any [`StepPolicy`]: the pre-run, observed by the policy, then the test
/// day, decided by it sample by sample. The policy gets the price, the scenario's demand
/// forecast and the bound schedule over [`StepPolicy::horizon_steps`] samples (wrapping past
/// the day's end), and the sample's outdoor temperature when the day has one. `DayRun`'s
/// NMPC diagnostics (`prediction`, `ts_backoff_by_load`, `ekf_skipped`) are left empty: they
/// are the [`NmpcController`]'s to give.
pub fn run_day_with(
    network: &Network,
    sc: &Scenario,
    profile: &DayProfile,
    policy: &mut dyn StepPolicy,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<DayRun, ControlError> {
    let start = Instant::now();
    let load_ids = check_day(network, sc, profile)?;
    let steps_per_day = sc.ts_min.steps_per_day;
    let mut sim = Simulator::new(network, sc.sim).map_err(ControlError::PlantSetup)?;
    // Pre-run.
    let t_pre = sc.prerun.t0s_c;
    // The test starts at sample k0 of the profile; the pre-run runs over the samples before
    // it (from the profile's start, over its first samples: the day before a one-day profile
    // is that day).
    let k0 = sc.first_day * steps_per_day;
    let pre_start = if k0 == 0 { 0 } else { k0 + profile.len() - sc.prerun.steps % profile.len() };
    if let Some(t) = profile.t_ground_c(pre_start) {
        sim.set_ground_temperature_c(t).map_err(ControlError::PlantSetup)?;
    }
    sim.init_steady(t_pre, profile.demand(pre_start)).map_err(ControlError::PlantSetup)?;
    for k in 0..sc.prerun.steps {
        let d = profile.demand(pre_start + k);
        let plant_err = |source| ControlError::Plant { phase: "pre-run", sample: k, source };
        if let Some(t) = profile.t_ground_c(pre_start + k) {
            sim.set_ground_temperature_c(t).map_err(plant_err)?;
        }
        let out = sim.step(t_pre, d).map_err(plant_err)?;
        policy.observe(&Observation { sample: None, t0s_c: t_pre, outputs: out, demand_kw: d })?;
    }
    let stored_start_kj = sim.outputs().stored_heat_kj;
    // Test day.
    let horizon = policy.horizon_steps();
    let n_loads = load_ids.len();
    let plant_order: Vec<usize> = (0..n_loads).collect();
    let mut forecast = HorizonForecast::new(sc, profile, &load_ids)?;
    let mut price_h = vec![0.0; horizon];
    let mut demand_h = vec![0.0; horizon * n_loads];
    let mut ts_min_h = vec![0.0; horizon];
    let mut records = Vec::with_capacity(sc.steps);
    let mut samples = Vec::with_capacity(sc.steps);
    let mut cost_so_far = 0.0;
    let mut stored_at_day_start = vec![stored_start_kj];
    for k in 0..sc.steps {
        let day_step = k % steps_per_day;
        if k > 0 && day_step == 0 {
            stored_at_day_start.push(sim.outputs().stored_heat_kj);
        }
        for (j, v) in price_h.iter_mut().enumerate() {
            *v = profile.price(k0 + k + j);
        }
        forecast
            .fill(profile, k0 + k, horizon, &plant_order, &mut demand_h)
            .map_err(|e| ControlError::Policy { sample: k, reason: e.to_string() })?;
        sc.ts_min.fill(day_step, &mut ts_min_h);
        let input = StepInput {
            sample: k,
            price_eur_mwh: &price_h,
            demand_kw: &demand_h,
            ts_min_c: &ts_min_h,
            t_out_c: profile.t_out_c(k0 + k),
        };
        let dec = policy.decide(&input)?;
        if !dec.t0s_c.is_finite() {
            return Err(ControlError::Policy {
                sample: k,
                reason: format!("`{}` chose T0s = {:?}", policy.name(), dec.t0s_c),
            });
        }
        let d = profile.demand(k0 + k);
        let plant_err = |source| ControlError::Plant { phase: "test-day", sample: k, source };
        if let Some(t) = profile.t_ground_c(k0 + k) {
            sim.set_ground_temperature_c(t).map_err(plant_err)?;
        }
        let out = sim.step(dec.t0s_c, d).map_err(plant_err)?;
        policy.observe(&Observation {
            sample: Some(k),
            t0s_c: dec.t0s_c,
            outputs: out,
            demand_kw: d,
        })?;
        let rec = StepRecord {
            out: out.clone(),
            price_eur_mwh: profile.price(k0 + k),
            ts_min_c: sc.ts_min.at(day_step),
            t0s_c: dec.t0s_c,
            plan_blocks_t0s_c: dec.plan_blocks_t0s_c,
            status: dec.status,
            fallback: dec.fallback,
            iterations: dec.iterations,
            qp_solves: dec.qp_solves,
            qp: dec.qp,
            solve_s: dec.solve_s,
            ts_disturbance_k: dec.ts_disturbance_k,
        };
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
        // The storage correction's price: the day's mean for a one-day profile, the mean over
        // the samples run for a period.
        mean_price_eur_mwh: if profile.len() == steps_per_day {
            profile.mean_price()
        } else {
            (k0..k0 + sc.steps).map(|k| profile.price(k)).sum::<f64>() / sc.steps as f64
        },
    };
    let stored_end_kj = sim.outputs().stored_heat_kj;
    let metrics = day_metrics(&samples, &params, stored_start_kj, stored_end_kj);
    // Per day of a run longer than a day: each day's indexes with its own mean price.
    let mut days = Vec::new();
    if sc.steps > steps_per_day {
        stored_at_day_start.push(stored_end_kj);
        for (d, chunk) in samples.chunks(steps_per_day).enumerate() {
            let first = k0 + d * steps_per_day;
            let mean_price = (first..first + chunk.len()).map(|k| profile.price(k)).sum::<f64>()
                / chunk.len() as f64;
            let p = MetricParams { mean_price_eur_mwh: mean_price, ..params };
            days.push(day_metrics(chunk, &p, stored_at_day_start[d], stored_at_day_start[d + 1]));
        }
    }
    Ok(DayRun {
        days,
        records,
        stored_start_kj,
        stored_end_kj,
        metrics,
        ekf_skipped: 0,
        prediction: None,
        wall_s: start.elapsed().as_secs_f64(),
        ts_backoff_by_load: Vec::new(),
        ts_margins: None,
    })
}
