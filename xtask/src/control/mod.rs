//! `cargo xtask control`: the closed-loop day (CONTRACT §3, §6; paper `sec:results`, issue 6).
//!
//! The plant is the `dhs_sim::Simulator` of the network; the controller is either the
//! rule-based policy (constant T0s) or the economic NMPC (`nmpc::Controller`) on an identified
//! model loaded from a model directory (CONTRACT §5) and used in physical units. The run:
//!
//! 1. pre-run: the plant starts in the steady state of the day's first sample and is driven
//!    for `prerun.steps` samples at `prerun.t0s_c` over the day profile; the observer follows
//!    (washout of the model state from zero);
//! 2. test day, for k = 0..steps: the NMPC gets the observer's x̂(k|k−1), the last applied T0s,
//!    the price and the demand forecast over its horizon (day samples k..k+N−1, wrapping to the
//!    day's start) and returns T0s(k) (the rule-based policy returns its constant); the plant
//!    runs sample k with T0s(k) and the true demands; the observer is updated with the applied
//!    input, the measured demands and (EKF) the measured outputs;
//! 3. the indexes of [`metrics`] on the plant's samples, `summary.json` and `trajectory.csv`
//!    (written atomically).

mod metrics;
mod observer;
mod prediction;
mod scenario;

#[cfg(test)]
mod tests;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use dhs_graph::Network;
use dhs_sim::{Outputs, Simulator, output_columns};
use nmpc::{Controller, SignalMap, SolveInput};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rnn_core::{ModelFile, ModelKind, SequenceModel};
use serde_json::json;

use crate::fsutil::{read_text, write_atomic};
use metrics::{DayMetrics, MetricParams, StepSample, day_metrics};
use observer::Observer;
use prediction::{PredictionError, PredictionLog, prediction_error};
pub(crate) use scenario::{DayProfile, ForecastKind, ObserverKind, Scenario};

/// Which controller runs the day.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum ControllerKind {
    /// Economic NMPC on the identified model (`--model`).
    Nmpc,
    /// Constant supply temperature `rule.t0s_c`.
    Rule,
}

/// Options of `cargo xtask control`.
#[derive(clap::Args)]
pub(crate) struct ControlArgs {
    /// Network description (TOML, CONTRACT §2).
    #[arg(long)]
    network: PathBuf,
    /// Scenario TOML (e.g. `configs/control/aroma_day.toml`).
    #[arg(long)]
    scenario: PathBuf,
    /// Controller.
    #[arg(long, value_enum)]
    controller: ControllerKind,
    /// Model directory (`model.json` + `model.safetensors`, CONTRACT §5); required for nmpc.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Output directory: `summary.json` and `trajectory.csv`.
    #[arg(long)]
    out: PathBuf,
}

/// A model loaded from a directory, in physical units, with what the loop needs to know.
pub(crate) struct LoadedModel {
    /// The model (inputs and outputs in physical units).
    pub(crate) model: Box<dyn SequenceModel>,
    /// Input names (model order).
    pub(crate) inputs: Vec<String>,
    /// Output names (model order).
    pub(crate) outputs: Vec<String>,
    /// Training std of every output (model order), the EKF's measurement scales.
    pub(crate) output_std: Vec<f64>,
    /// Short description for the summary, e.g. `gru (54 states)`.
    pub(crate) description: String,
    /// Sample time of the model, s.
    pub(crate) tau_s: f64,
}

/// Loads `DIR/model.json` and `DIR/model.safetensors` through `pi_rnn::Model::load` (every
/// kind: the PI models and the standard GRU/LSTM), wrapped with the file's statistics so that
/// the controller works in physical units.
pub(crate) fn load_model(dir: &Path) -> anyhow::Result<LoadedModel> {
    let json_path = dir.join("model.json");
    let st_path = dir.join("model.safetensors");
    let text = read_text(&json_path)?;
    let file =
        ModelFile::from_json_str(&text).with_context(|| format!("{}", json_path.display()))?;
    let bytes =
        std::fs::read(&st_path).with_context(|| format!("{}: cannot read", st_path.display()))?;
    let (_, m) =
        pi_rnn::Model::load(&text, &bytes).with_context(|| format!("{}", dir.display()))?;
    let model: Box<dyn SequenceModel> =
        Box::new(m.into_physical(&file).with_context(|| format!("{}", dir.display()))?);
    let output_std = file.normalization(&file.outputs)?.std().to_vec();
    let d = model.dims();
    Ok(LoadedModel {
        description: format!("{} ({} states) from {}", kind_name(file.kind), d.n_x, dir.display()),
        model,
        inputs: file.inputs,
        outputs: file.outputs,
        output_std,
        tau_s: file.tau_s,
    })
}

/// The `model.json` spelling of a model kind.
fn kind_name(kind: ModelKind) -> &'static str {
    match kind {
        ModelKind::Gru => "gru",
        ModelKind::Lstm => "lstm",
        ModelKind::PiGru => "pi_gru",
        ModelKind::PiLstm => "pi_lstm",
    }
}

/// One plant signal a model output is measured as.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum PlantSignal {
    T0r,
    Q0,
    P0,
    PLoss,
    Ts(usize),
    Tc(usize),
    Qc(usize),
}

impl PlantSignal {
    fn parse(name: &str, load_ids: &[u32]) -> Option<PlantSignal> {
        let load = |id: &str| load_ids.iter().position(|l| l.to_string() == id);
        match name {
            "T0r" => Some(PlantSignal::T0r),
            "q0" => Some(PlantSignal::Q0),
            "P0" => Some(PlantSignal::P0),
            "P_loss" => Some(PlantSignal::PLoss),
            _ => {
                let (kind, id) = name.split_once('_')?;
                let i = load(id)?;
                match kind {
                    "Ts" => Some(PlantSignal::Ts(i)),
                    "Tc" => Some(PlantSignal::Tc(i)),
                    "qc" => Some(PlantSignal::Qc(i)),
                    _ => None,
                }
            }
        }
    }

    fn value(self, out: &Outputs) -> f64 {
        match self {
            PlantSignal::T0r => out.t0r_c,
            PlantSignal::Q0 => out.q0_kg_s,
            PlantSignal::P0 => out.p0_kw,
            PlantSignal::PLoss => out.p_loss_kw,
            PlantSignal::Ts(i) => out.ts_c[i],
            PlantSignal::Tc(i) => out.tc_c[i],
            PlantSignal::Qc(i) => out.qc_kg_s[i],
        }
    }
}

/// The model's view of the plant: where its inputs and outputs come from.
struct ModelWiring {
    map: SignalMap,
    /// Plant load index of each demand in `map.u_demand` order.
    demand_load: Vec<usize>,
    /// Plant signal of each model output.
    outputs: Vec<PlantSignal>,
}

impl ModelWiring {
    fn new(m: &LoadedModel, load_ids: &[u32]) -> anyhow::Result<ModelWiring> {
        let map = SignalMap::from_names(&m.inputs, &m.outputs).context("model signals")?;
        let mut demand_load = Vec::new();
        for &ui in &map.u_demand {
            let name = &m.inputs[ui];
            let i = name
                .strip_prefix("P_")
                .and_then(|id| load_ids.iter().position(|l| l.to_string() == id))
                .with_context(|| format!("model input `{name}`: not a load of the network"))?;
            demand_load.push(i);
        }
        if demand_load.len() != load_ids.len() {
            bail!(
                "the model has {} demand inputs, the network {} loads",
                demand_load.len(),
                load_ids.len()
            );
        }
        let outputs = m
            .outputs
            .iter()
            .map(|n| {
                PlantSignal::parse(n, load_ids)
                    .with_context(|| format!("model output `{n}`: not a plant signal"))
            })
            .collect::<anyhow::Result<_>>()?;
        Ok(ModelWiring { map, demand_load, outputs })
    }

    fn input(&self, t0s: f64, demand_plant: &[f64], u: &mut [f64]) {
        u[self.map.u_t0s] = t0s;
        for (&ui, &i) in self.map.u_demand.iter().zip(&self.demand_load) {
            u[ui] = demand_plant[i];
        }
    }

    fn measured(&self, out: &Outputs, y: &mut [f64]) {
        for (v, s) in y.iter_mut().zip(&self.outputs) {
            *v = s.value(out);
        }
    }
}

/// One row of the trajectory.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct StepRecord {
    /// The plant's outputs of the sample.
    pub(crate) out: Outputs,
    /// Price of the sample, €/MWh.
    pub(crate) price_eur_mwh: f64,
    /// Applied T0s, °C.
    pub(crate) t0s_c: f64,
    /// Plan's block values of T0s, °C (empty for the rule).
    pub(crate) plan_blocks_t0s_c: Vec<f64>,
    /// Solver status (`rule` for the rule-based policy).
    pub(crate) status: String,
    /// Fallback applied, if any.
    pub(crate) fallback: Option<String>,
    /// SQP iterations.
    pub(crate) iterations: usize,
    /// QP solves (iterations plus second-order corrections).
    pub(crate) qp_solves: usize,
    /// Interior-point iterations of clarabel over those QPs.
    pub(crate) qp_ip_iterations: usize,
    /// Clarabel solves over those QPs (working-set rounds) and the soft rows they held.
    pub(crate) qp_rounds: usize,
    pub(crate) qp_soft_rows: usize,
    /// Solve time, s.
    pub(crate) solve_s: f64,
}

/// The outcome of [`run_day`].
#[derive(Debug, Clone)]
pub(crate) struct DayRun {
    /// One record per sample of the test day.
    pub(crate) records: Vec<StepRecord>,
    /// Plant stored heat at the start of the test day, kJ.
    pub(crate) stored_start_kj: f64,
    /// The indexes.
    pub(crate) metrics: DayMetrics,
    /// Skipped EKF updates.
    pub(crate) ekf_skipped: usize,
    /// The model's prediction error along the applied trajectory (NMPC only).
    pub(crate) prediction: Option<PredictionError>,
    /// Clarabel solver objects built and in-place data updates over the day (NMPC only).
    pub(crate) qp_builds_updates: (usize, usize),
}

/// Runs the pre-run and the test day. `model` is required for the NMPC.
pub(crate) fn run_day(
    network: &Network,
    sc: &Scenario,
    profile: &DayProfile,
    controller: ControllerKind,
    model: Option<&LoadedModel>,
    progress: &dyn Fn(usize, f64),
) -> anyhow::Result<DayRun> {
    let load_ids: Vec<u32> = network.load_ids().iter().map(|id| id.0).collect();
    if profile.n_loads != load_ids.len() {
        bail!("day profile has {} loads, the network {}", profile.n_loads, load_ids.len());
    }
    let steps_per_day = sc.nmpc.steps_per_day;
    if profile.len() != steps_per_day {
        bail!(
            "the day has {} samples of {} s but `nmpc.steps_per_day` = {steps_per_day}",
            profile.len(),
            sc.tau_s
        );
    }
    let mut sim = Simulator::new(network, sc.sim).context("plant")?;
    let n_loads = load_ids.len();
    // The NMPC pieces.
    let mut nmpc_parts = match controller {
        ControllerKind::Rule => None,
        ControllerKind::Nmpc => {
            let m = model.context("--controller nmpc needs --model DIR")?;
            if (m.tau_s - sc.tau_s).abs() > 1e-9 {
                bail!("model tau_s = {} s differs from the scenario's {} s", m.tau_s, sc.tau_s);
            }
            let wiring = ModelWiring::new(m, &load_ids)?;
            let ctl = Controller::new(m.model.as_ref(), sc.nmpc.clone(), wiring.map.clone())
                .context("NMPC")?;
            let obs = match sc.observer.kind {
                ObserverKind::OpenLoop => Observer::open_loop(m.model.as_ref()),
                ObserverKind::Ekf => Observer::ekf(
                    m.model.as_ref(),
                    &m.output_std,
                    sc.observer.ekf_measurement_std,
                    sc.observer.ekf_process_std,
                    sc.observer.ekf_initial_std,
                ),
            };
            Some((m, wiring, ctl, obs))
        }
    };
    let (n_u, n_y) = model.map_or((0, 0), |m| (m.model.dims().n_u, m.model.dims().n_y));
    let mut u = vec![0.0; n_u];
    let mut y = vec![0.0; n_y];
    // Pre-run.
    let t_pre = sc.prerun.t0s_c;
    sim.init_steady(t_pre, profile.demand(0)).context("plant initialisation")?;
    for k in 0..sc.prerun.steps {
        let d = profile.demand(k);
        let out = sim.step(t_pre, d).with_context(|| format!("pre-run sample {k}"))?;
        if let Some((m, w, _, obs)) = nmpc_parts.as_mut() {
            w.input(t_pre, d, &mut u);
            w.measured(out, &mut y);
            obs.update(m.model.as_ref(), &u, &y);
        }
    }
    let stored_start_kj = sim.outputs().stored_heat_kj;
    // Test day.
    let horizon = sc.nmpc.horizon_steps;
    let mut rng = ChaCha8Rng::seed_from_u64(sc.seed);
    let mut price_h = vec![0.0; horizon];
    let mut demand_h = vec![0.0; horizon * n_loads];
    let mut last_t0s = t_pre;
    let mut records = Vec::with_capacity(sc.steps);
    let mut pred_log = nmpc_parts
        .as_ref()
        .map(|(m, ..)| {
            let d = m.model.dims();
            PredictionLog::new(d.n_x, d.n_u, d.n_y)
        })
        .unwrap_or_default();
    let mut samples = Vec::with_capacity(sc.steps);
    let mut cost_so_far = 0.0;
    for k in 0..sc.steps {
        let day_step = k % steps_per_day;
        let record_base = |t0s: f64| StepRecord {
            out: Outputs::default(),
            price_eur_mwh: profile.price(k),
            t0s_c: t0s,
            plan_blocks_t0s_c: Vec::new(),
            status: "rule".into(),
            fallback: None,
            iterations: 0,
            qp_solves: 0,
            qp_ip_iterations: 0,
            qp_rounds: 0,
            qp_soft_rows: 0,
            solve_s: 0.0,
        };
        let mut rec = match nmpc_parts.as_mut() {
            None => record_base(sc.rule.t0s_c),
            Some((m, w, ctl, obs)) => {
                for j in 0..horizon {
                    price_h[j] = profile.price(k + j);
                    let d = profile.demand(k + j);
                    for (slot, &i) in w.demand_load.iter().enumerate() {
                        let e = match sc.forecast.kind {
                            ForecastKind::Perfect => 0.0,
                            ForecastKind::Multiplicative => {
                                sc.forecast.relative_std * standard_normal(&mut rng)
                            }
                        };
                        demand_h[j * n_loads + slot] = (d[i] * (1.0 + e)).max(0.0);
                    }
                }
                let input = SolveInput {
                    x0: obs.state(),
                    last_t0s_c: last_t0s,
                    price_eur_mwh: &price_h,
                    demand_kw: &demand_h,
                    day_step,
                };
                let ip_before = ctl.qp_interior_point_iterations();
                let (rounds_before, rows_before) = ctl.qp_rounds_and_soft_rows();
                let rep = ctl
                    .solve(m.model.as_ref(), &input)
                    .with_context(|| format!("NMPC at sample {k}"))?;
                let mut r = record_base(rep.applied_t0s_c);
                r.plan_blocks_t0s_c = rep.plan_blocks_t0s_c.clone();
                r.status = format!("{:?}", rep.status);
                r.fallback = rep.fallback.map(|f| format!("{f:?}"));
                r.iterations = rep.iterations;
                r.qp_solves = rep.qp_solves;
                r.qp_ip_iterations = ctl.qp_interior_point_iterations() - ip_before;
                let (rounds, rows) = ctl.qp_rounds_and_soft_rows();
                r.qp_rounds = rounds - rounds_before;
                r.qp_soft_rows = rows - rows_before;
                r.solve_s = rep.solve_time_s;
                r
            }
        };
        let d = profile.demand(k);
        let out = sim.step(rec.t0s_c, d).with_context(|| format!("plant at sample {k}"))?;
        if let Some((m, w, _, obs)) = nmpc_parts.as_mut() {
            w.input(rec.t0s_c, d, &mut u);
            w.measured(out, &mut y);
            pred_log.push(obs.state(), &u, &y);
            obs.update(m.model.as_ref(), &u, &y);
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
            ts_min_c: sc.nmpc.ts_min_at(day_step),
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
    let metrics = day_metrics(&samples, &params, stored_start_kj, sim.outputs().stored_heat_kj);
    let ekf_skipped = nmpc_parts.as_ref().map_or(0, |(_, _, _, o)| o.skipped_updates());
    let prediction = nmpc_parts.as_ref().map(|(m, w, _, _)| {
        prediction_error(m.model.as_ref(), &pred_log, horizon, &w.map.y_ts, w.map.y_t0r)
    });
    let qp_builds_updates =
        nmpc_parts.as_ref().map_or((0, 0), |(_, _, c, _)| (c.qp_builds(), c.qp_in_place_updates()));
    Ok(DayRun { records, stored_start_kj, metrics, ekf_skipped, prediction, qp_builds_updates })
}

/// A standard normal draw (Box-Muller on two uniforms).
fn standard_normal(rng: &mut ChaCha8Rng) -> f64 {
    use rand::Rng;
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// `summary.json` (CONTRACT §6 keys first, then the extra indexes).
pub(crate) fn summary_json(
    run: &DayRun,
    controller: ControllerKind,
    model: &str,
    seed: u64,
    scenario_hash: &str,
) -> serde_json::Value {
    let solve: Vec<f64> = run.records.iter().map(|r| r.solve_s).collect();
    let mean_solve = solve.iter().sum::<f64>() / solve.len().max(1) as f64;
    let max_solve = solve.iter().copied().fold(0.0, f64::max);
    let mut statuses: BTreeMap<String, usize> = BTreeMap::new();
    for r in &run.records {
        *statuses.entry(r.status.clone()).or_default() += 1;
    }
    let fallbacks = run.records.iter().filter(|r| r.fallback.is_some()).count();
    let m = &run.metrics;
    let total_iterations: usize = run.records.iter().map(|r| r.iterations).sum();
    let total_qp_solves: usize = run.records.iter().map(|r| r.qp_solves).sum();
    let total_ip: usize = run.records.iter().map(|r| r.qp_ip_iterations).sum();
    let total_rounds: usize = run.records.iter().map(|r| r.qp_rounds).sum();
    let total_soft_rows: usize = run.records.iter().map(|r| r.qp_soft_rows).sum();
    json!({
        "cost_eur": m.cost_eur,
        "mean_solve_s": mean_solve,
        "max_solve_s": max_solve,
        "mean_loss_kw": m.mean_loss_kw,
        "violation_kh": m.violation_kh,
        "heat_mwh": m.heat_mwh,
        "controller": match controller { ControllerKind::Nmpc => "nmpc", ControllerKind::Rule => "rule" },
        "model": model,
        "mean_ground_loss_kw": m.mean_ground_loss_kw,
        "ground_loss_mwh": m.ground_loss_mwh,
        "delivered_mwh": m.delivered_mwh,
        "demand_mwh": m.demand_mwh,
        "unmet_mwh": m.unmet_mwh,
        "stored_heat_start_mwh": run.stored_start_kj / 3.6e6,
        "stored_heat_change_mwh": m.stored_heat_change_mwh,
        "energy_residual_mwh": m.energy_residual_mwh,
        "cost_corrected_eur": m.cost_corrected_eur,
        "violation_ts_low_kh": m.violation_ts_low_kh,
        "violation_ts_high_kh": m.violation_ts_high_kh,
        "violation_t0r_kh": m.violation_t0r_kh,
        "max_ts_shortfall_k": m.max_ts_shortfall_k,
        "cost_split_eur": {
            "delivered": m.cost_delivered_eur,
            "ground_loss": m.cost_ground_loss_eur,
            "storage_timing": m.cost_storage_timing_eur,
            "storage_net": m.cost_storage_net_eur,
        },
        "fallbacks": fallbacks,
        "statuses": statuses,
        "sqp_iterations": total_iterations,
        "qp_solves": total_qp_solves,
        "qp_ip_iterations": total_ip,
        "qp_solver_builds": run.qp_builds_updates.0,
        "qp_in_place_updates": run.qp_builds_updates.1,
        "qp_clarabel_solves": total_rounds,
        "qp_mean_soft_rows": if total_rounds > 0 { total_soft_rows as f64 / total_rounds as f64 } else { 0.0 },
        "ekf_skipped_updates": run.ekf_skipped,
        "prediction": run.prediction.as_ref().map_or(serde_json::Value::Null, PredictionError::to_json),
        "steps": run.records.len(),
        "seed": seed,
        "scenario_hash": scenario_hash,
    })
}

/// `trajectory.csv`: the plant's CONTRACT §4 columns, then the controller's.
pub(crate) fn trajectory_csv(network: &Network, run: &DayRun, tau_s: f64) -> String {
    let mut s = output_columns(network).join(",");
    s.push_str(
        ",price_eur_mwh,mean_P0,mean_P_loss,delivered,unmet,stored_heat_kwh,\
         T0s_plan,status,fallback,iterations,solve_s\n",
    );
    for (k, r) in run.records.iter().enumerate() {
        let o = &r.out;
        let _ = write!(s, "{}", k as f64 * tau_s);
        let _ = write!(s, ",{:.4}", r.t0s_c);
        for p in &o.demand_kw {
            let _ = write!(s, ",{p:.4}");
        }
        let _ = write!(s, ",{:.4},{:.4},{:.4},{:.4}", o.t0r_c, o.q0_kg_s, o.p0_kw, o.p_loss_kw);
        for i in 0..o.ts_c.len() {
            let _ = write!(s, ",{:.4},{:.4},{:.4}", o.ts_c[i], o.tc_c[i], o.qc_kg_s[i]);
        }
        let plan: Vec<String> = r.plan_blocks_t0s_c.iter().map(|v| format!("{v:.3}")).collect();
        let _ = writeln!(
            s,
            ",{},{:.4},{:.4},{:.4},{:.4},{:.4},{},{},{},{},{:.6}",
            r.price_eur_mwh,
            o.mean_p0_kw,
            o.mean_p_loss_kw,
            o.mean_load_kw,
            o.mean_unmet_kw,
            o.stored_heat_kj / 3600.0,
            plan.join(";"),
            r.status,
            r.fallback.as_deref().unwrap_or(""),
            r.iterations,
            r.solve_s
        );
    }
    s
}

pub(crate) fn run(args: ControlArgs) -> anyhow::Result<()> {
    control_day(&args.network, &args.scenario, args.controller, args.model.as_deref(), &args.out)
        .map(|_| ())
}

/// One closed-loop day: reads the network, scenario and model, runs the day and writes
/// `out/summary.json` and `out/trajectory.csv`. Returns the summary.
pub(crate) fn control_day(
    network_path: &Path,
    scenario_path: &Path,
    controller: ControllerKind,
    model_dir: Option<&Path>,
    out: &Path,
) -> anyhow::Result<serde_json::Value> {
    let args = ControlArgs {
        network: network_path.to_path_buf(),
        scenario: scenario_path.to_path_buf(),
        controller,
        model: model_dir.map(Path::to_path_buf),
        out: out.to_path_buf(),
    };
    let network = crate::csvio::read_network(&args.network)?;
    let sc_text = read_text(&args.scenario)?;
    let sc = Scenario::parse(&args.scenario, &sc_text)?;
    let day_path = args.scenario.parent().unwrap_or(Path::new(".")).join(&sc.day);
    let day_text = read_text(&day_path).context("scenario field `day`")?;
    let load_ids: Vec<u32> = network.load_ids().iter().map(|id| id.0).collect();
    let design: Vec<f64> = network.loads().map(|(_, s)| s.design_power_kw).collect();
    let profile = DayProfile::parse(&day_text, &load_ids, &design, sc.steps_per_hour())
        .with_context(|| format!("{}", day_path.display()))?;
    let model = match (&args.model, args.controller) {
        (Some(dir), ControllerKind::Nmpc) => Some(load_model(dir)?),
        (None, ControllerKind::Nmpc) => bail!("--controller nmpc needs --model DIR"),
        (_, ControllerKind::Rule) => None,
    };
    let bar = indicatif::ProgressBar::new(sc.steps as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix} [{bar:40}] {pos}/{len} samples, {elapsed} ({eta} left) {msg}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar.set_prefix(format!("{:?}", args.controller).to_lowercase());
    let start = Instant::now();
    let run = run_day(&network, &sc, &profile, args.controller, model.as_ref(), &|k, cost| {
        bar.set_position(k as u64);
        bar.set_message(format!("{cost:.1} EUR"));
    })?;
    bar.finish_and_clear();
    let hash = crate::hash::hash_hex(&[sc_text.as_bytes(), day_text.as_bytes()]);
    let model_desc = model.as_ref().map_or("none".to_string(), |m| m.description.clone());
    let mut summary = summary_json(&run, args.controller, &model_desc, sc.seed, &hash);
    summary["wall_s"] = json!(start.elapsed().as_secs_f64());
    summary["observer"] = json!(match sc.observer.kind {
        ObserverKind::OpenLoop => "open_loop",
        ObserverKind::Ekf => "ekf",
    });
    summary["forecast"] = json!(match sc.forecast.kind {
        ForecastKind::Perfect => "perfect".to_string(),
        ForecastKind::Multiplicative => format!("multiplicative({})", sc.forecast.relative_std),
    });
    let text = serde_json::to_string_pretty(&summary)? + "\n";
    write_atomic(
        &args.out.join("trajectory.csv"),
        trajectory_csv(&network, &run, sc.tau_s).as_bytes(),
    )?;
    write_atomic(&args.out.join("summary.json"), text.as_bytes())?;
    let m = &run.metrics;
    eprintln!(
        "{}: cost {:.2} EUR (corrected for storage {:.2} EUR), stored heat {:+.3} MWh, \
         mean loss {:.1} kW, violation {:.3} K h, mean solve {:.3} s -> {}",
        summary["controller"].as_str().unwrap_or(""),
        m.cost_eur,
        m.cost_corrected_eur,
        m.stored_heat_change_mwh,
        m.mean_loss_kw,
        m.violation_kh,
        summary["mean_solve_s"].as_f64().unwrap_or(0.0),
        args.out.display()
    );
    Ok(summary)
}
