//! [`DaySummary`]: the `summary.json` of a closed-loop day (`docs/formats.md` §6), typed, and
//! [`trajectory_csv`], the text of `trajectory.csv`.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use dhs_graph::Network;
use serde::{Deserialize, Serialize};

use crate::margins::MarginSummary;
use crate::prediction::PredictionSummary;
use crate::runner::{DayRun, Policy};
use crate::scenario::{ForecastKind, MeasurementNoise, Scenario};

/// C_p split by where the heat went (`crate::metrics`), €.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CostSplit {
    /// Heat delivered to the loads.
    pub delivered: f64,
    /// Ground losses.
    pub ground_loss: f64,
    /// Timing of the stored heat, Σ (c_el − mean) Ṡ τs / η.
    pub storage_timing: f64,
    /// The day's net change of stored heat.
    pub storage_net: f64,
}

/// The indexes of a closed-loop day and how the controller got there (`summary.json`,
/// `docs/formats.md` §6); every index is computed on the plant, never on the model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DaySummary {
    /// Production cost C_p, €.
    pub cost_eur: f64,
    /// Mean NMPC solve time, s (0 for the rule).
    pub mean_solve_s: f64,
    /// Longest NMPC solve, s.
    pub max_solve_s: f64,
    /// The paper's P_loss: mean of station power minus demand, kW.
    pub mean_loss_kw: f64,
    /// Plant constraint violation, K·h.
    pub violation_kh: f64,
    /// Heat produced at the station, MWh.
    pub heat_mwh: f64,
    /// `nmpc` or `rule`.
    pub controller: String,
    /// The model's description, `none` for the rule.
    pub model: String,
    /// Mean ground loss, kW.
    pub mean_ground_loss_kw: f64,
    /// Ground loss, MWh.
    pub ground_loss_mwh: f64,
    /// Heat delivered to the loads, MWh.
    pub delivered_mwh: f64,
    /// Heat demanded by the loads, MWh.
    pub demand_mwh: f64,
    /// Demand not delivered, MWh.
    pub unmet_mwh: f64,
    /// Heat stored in the network's water at the start of the test day, MWh.
    pub stored_heat_start_mwh: f64,
    /// Stored heat at the end minus at the start, MWh.
    pub stored_heat_change_mwh: f64,
    /// heat − delivered − ground loss − stored change, MWh (≈ 0: the plant conserves energy).
    pub energy_residual_mwh: f64,
    /// C_p corrected for the stored-heat change at the day's mean price / η, €.
    pub cost_corrected_eur: f64,
    /// Violation of the load supply temperatures below their lower bound, K·h.
    pub violation_ts_low_kh: f64,
    /// Violation of the load supply temperatures above their upper bound, K·h.
    pub violation_ts_high_kh: f64,
    /// Violation of the return temperature bounds, K·h.
    pub violation_t0r_kh: f64,
    /// Largest shortfall of any load supply temperature below its bound, K.
    pub max_ts_shortfall_k: f64,
    /// C_p by where the heat went.
    pub cost_split_eur: CostSplit,
    /// Samples whose applied T0s was a fallback.
    pub fallbacks: usize,
    /// Samples per solver status (`rule` for the rule-based policy).
    pub statuses: BTreeMap<String, usize>,
    /// SQP iterations over the day.
    pub sqp_iterations: usize,
    /// QP solves over the day.
    pub qp_solves: usize,
    /// Interior-point iterations over the day (clarabel's and the structured method's).
    pub qp_ip_iterations: usize,
    /// Clarabel solver objects built.
    pub qp_solver_builds: usize,
    /// Clarabel solves that updated the solver in place.
    pub qp_in_place_updates: usize,
    /// Clarabel solves (working-set rounds).
    pub qp_clarabel_solves: usize,
    /// Mean soft rows per working-set solve.
    pub qp_mean_soft_rows: f64,
    /// Working-set solves of the structured method (`[nmpc.sqp] qp_solver = "structured"`;
    /// absent in summaries written before the method existed: 0).
    #[serde(default)]
    pub qp_structured_solves: usize,
    /// Structured solves that failed and were solved again by clarabel.
    #[serde(default)]
    pub qp_structured_fallbacks: usize,
    /// Skipped EKF measurement updates.
    pub ekf_skipped_updates: usize,
    /// The model's prediction error along the applied trajectory (`null` for the rule; the
    /// key must be present).
    #[serde(deserialize_with = "present_or_null")]
    pub prediction: Option<PredictionSummary>,
    /// Samples of the test day.
    pub steps: usize,
    /// The scenario's seed.
    pub seed: u64,
    /// Content hash of the scenario and day texts (computed by the caller).
    pub scenario_hash: String,
    /// Wall-clock time of the run, s.
    pub wall_s: f64,
    /// `open_loop`, `ekf`, `offset_free` or `ekf_offset_free`.
    pub observer: String,
    /// `perfect` or `multiplicative(σ)`.
    pub forecast: String,
    /// Tightening of the NMPC's lower Ts bound common to every load, K (0 when absent).
    #[serde(default)]
    pub backoff_ts_min_k: f64,
    /// The level of the model's validation-error quantile in the back-off (`null` when none).
    #[serde(default)]
    pub backoff_model_quantile: Option<f64>,
    /// The whole back-off of each load's lower Ts bound, K, by load (ascending id; empty for
    /// the rule-based policy).
    #[serde(default)]
    pub backoff_ts_by_load_k: Vec<f64>,
    /// The adaptive margins on top of that back-off (`backoff.adaptive`; `null` or absent
    /// without them).
    #[serde(default)]
    pub ts_margins: Option<MarginSummary>,
    /// Measurement noise on the observer's outputs (zero when absent).
    #[serde(default)]
    pub noise: MeasurementNoise,
    /// Mean over the test day and the loads of the offset-free observer's supply-temperature
    /// disturbance estimate, K (`null` for the other observers and the rule).
    #[serde(default)]
    pub mean_ts_disturbance_k: Option<f64>,
    /// Per day of a run of several days (absent for one day): the day's indexes
    /// ([`DayRow`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub days: Vec<DayRow>,
}

/// One day of a run of several days (`summary.json`'s `days`, `days.csv`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DayRow {
    /// Day of the run, from 0.
    pub day: usize,
    /// Samples of the day (the last day of a run may be partial).
    pub steps: usize,
    /// Electricity cost, €.
    pub cost_eur: f64,
    /// Cost with the day's change of stored heat valued at its mean price, €.
    pub cost_corrected_eur: f64,
    /// Heat supplied by the station, MWh.
    pub heat_mwh: f64,
    /// Change of the network's stored heat over the day, MWh.
    pub stored_heat_change_mwh: f64,
    /// Violation of every plant constraint, K·h.
    pub violation_kh: f64,
    /// Violation of the loads' lower supply-temperature bound, K·h.
    pub violation_ts_low_kh: f64,
    /// Largest shortfall of a load's supply temperature below its bound, K.
    pub max_ts_shortfall_k: f64,
    /// Mean and largest solve time of the day, s.
    pub mean_solve_s: f64,
    /// Largest solve time, s.
    pub max_solve_s: f64,
    /// Samples whose solve fell back to the shifted plan or the rule.
    pub fallbacks: usize,
}

impl DayRow {
    /// The header of `days.csv`.
    pub const CSV_HEADER: &'static str = "day,steps,cost_eur,cost_corrected_eur,heat_mwh,\
        stored_heat_change_mwh,violation_kh,violation_ts_low_kh,max_ts_shortfall_k,\
        mean_solve_s,max_solve_s,fallbacks";

    /// The rows of `run`'s days of `steps_per_day` samples (empty for a run of one day).
    pub fn of_run(run: &DayRun, steps_per_day: usize) -> Vec<DayRow> {
        run.days
            .iter()
            .zip(run.records.chunks(steps_per_day.max(1)))
            .enumerate()
            .map(|(day, (m, recs))| DayRow {
                day,
                steps: recs.len(),
                cost_eur: m.cost_eur,
                cost_corrected_eur: m.cost_corrected_eur,
                heat_mwh: m.heat_mwh,
                stored_heat_change_mwh: m.stored_heat_change_mwh,
                violation_kh: m.violation_kh,
                violation_ts_low_kh: m.violation_ts_low_kh,
                max_ts_shortfall_k: m.max_ts_shortfall_k,
                mean_solve_s: recs.iter().map(|r| r.solve_s).sum::<f64>() / recs.len() as f64,
                max_solve_s: recs.iter().map(|r| r.solve_s).fold(0.0, f64::max),
                fallbacks: recs.iter().filter(|r| r.fallback.is_some()).count(),
            })
            .collect()
    }

    /// `days.csv`: [`DayRow::CSV_HEADER`] and a row per day.
    pub fn csv(rows: &[DayRow]) -> String {
        let mut out = String::from(DayRow::CSV_HEADER) + "\n";
        for r in rows {
            let _ = writeln!(
                out,
                "{},{},{},{},{},{},{},{},{},{},{},{}",
                r.day,
                r.steps,
                r.cost_eur,
                r.cost_corrected_eur,
                r.heat_mwh,
                r.stored_heat_change_mwh,
                r.violation_kh,
                r.violation_ts_low_kh,
                r.max_ts_shortfall_k,
                r.mean_solve_s,
                r.max_solve_s,
                r.fallbacks
            );
        }
        out
    }
}

/// An optional value whose key must be present: `null` is `None`, a missing key an error.
pub(crate) fn present_or_null<'de, D, T>(d: D) -> Result<Option<T>, D::Error>
where
    D: serde::Deserializer<'de>,
    T: Deserialize<'de>,
{
    Option::<T>::deserialize(d)
}

impl DaySummary {
    /// The summary of `run` under `scenario` with `policy`; `scenario_hash` identifies the
    /// scenario's text (the caller hashes what it read).
    pub fn new(run: &DayRun, sc: &Scenario, policy: Policy<'_>, scenario_hash: &str) -> DaySummary {
        let n = run.records.len();
        let mean_solve_s = run.records.iter().map(|r| r.solve_s).sum::<f64>() / n.max(1) as f64;
        let max_solve_s = run.records.iter().map(|r| r.solve_s).fold(0.0, f64::max);
        let mut statuses = BTreeMap::new();
        for r in &run.records {
            *statuses.entry(r.status.label()).or_default() += 1;
        }
        let qp = run.qp_totals();
        let m = &run.metrics;
        DaySummary {
            cost_eur: m.cost_eur,
            mean_solve_s,
            max_solve_s,
            mean_loss_kw: m.mean_loss_kw,
            violation_kh: m.violation_kh,
            heat_mwh: m.heat_mwh,
            controller: policy.name().to_string(),
            model: match policy {
                Policy::Rule | Policy::HeatingCurve => "none".to_string(),
                Policy::Nmpc(cm) => cm.description.clone(),
            },
            mean_ground_loss_kw: m.mean_ground_loss_kw,
            ground_loss_mwh: m.ground_loss_mwh,
            delivered_mwh: m.delivered_mwh,
            demand_mwh: m.demand_mwh,
            unmet_mwh: m.unmet_mwh,
            stored_heat_start_mwh: run.stored_start_kj / 3.6e6,
            stored_heat_change_mwh: m.stored_heat_change_mwh,
            energy_residual_mwh: m.energy_residual_mwh,
            cost_corrected_eur: m.cost_corrected_eur,
            violation_ts_low_kh: m.violation_ts_low_kh,
            violation_ts_high_kh: m.violation_ts_high_kh,
            violation_t0r_kh: m.violation_t0r_kh,
            max_ts_shortfall_k: m.max_ts_shortfall_k,
            cost_split_eur: CostSplit {
                delivered: m.cost_delivered_eur,
                ground_loss: m.cost_ground_loss_eur,
                storage_timing: m.cost_storage_timing_eur,
                storage_net: m.cost_storage_net_eur,
            },
            fallbacks: run.records.iter().filter(|r| r.fallback.is_some()).count(),
            statuses,
            sqp_iterations: run.records.iter().map(|r| r.iterations).sum(),
            qp_solves: run.records.iter().map(|r| r.qp_solves).sum(),
            qp_ip_iterations: qp.interior_point_iterations,
            qp_solver_builds: qp.solver_builds,
            qp_in_place_updates: qp.in_place_updates,
            qp_clarabel_solves: qp.clarabel_solves,
            qp_mean_soft_rows: qp.mean_soft_rows(),
            qp_structured_solves: qp.structured_solves,
            qp_structured_fallbacks: qp.structured_fallbacks,
            ekf_skipped_updates: run.ekf_skipped,
            prediction: run.prediction.as_ref().map(|p| p.summary()),
            steps: n,
            seed: sc.seed,
            scenario_hash: scenario_hash.to_string(),
            wall_s: run.wall_s,
            observer: sc.observer.kind.name().to_string(),
            forecast: match sc.forecast.kind {
                ForecastKind::Perfect => "perfect".to_string(),
                ForecastKind::Multiplicative => {
                    format!("multiplicative({})", sc.forecast.relative_std)
                }
                ForecastKind::Model => {
                    let f = &sc.forecast;
                    let e = f.model_weather_error();
                    format!(
                        "model(fit_days={}, weather_seed={}, sigma_k={}..{}, correlation={})",
                        f.fit_days.unwrap_or_default(),
                        f.weather_seed.unwrap_or(sc.seed),
                        e.sigma_1h_k,
                        e.sigma_24h_k,
                        e.correlation
                    )
                }
            },
            backoff_ts_min_k: sc.backoff.ts_min_k,
            backoff_model_quantile: sc.backoff.model_quantile,
            backoff_ts_by_load_k: run.ts_backoff_by_load.clone(),
            ts_margins: run.ts_margins.clone(),
            noise: sc.noise,
            mean_ts_disturbance_k: {
                let d: Vec<f64> = run
                    .records
                    .iter()
                    .flat_map(|r| r.ts_disturbance_k.iter().copied().filter(|v| v.is_finite()))
                    .collect();
                (!d.is_empty()).then(|| d.iter().sum::<f64>() / d.len() as f64)
            },
            days: DayRow::of_run(run, sc.ts_min.steps_per_day),
        }
    }
}

/// `trajectory.csv` (`docs/formats.md` §6): the plant's columns of §4, then the price, the
/// sample means of station power, ground loss, delivered and unmet heat (kW), the stored
/// heat (kWh), the plan's block values of T0s (`;`-separated), the solver status, the
/// fallback, the SQP iterations and the solve time (s). One row per test-day sample k:
/// `time_s = k τs`, the T0s and demands applied from k τs to (k + 1) τs and the plant values at
/// (k + 1) τs, the time convention of `simulate` and `generate-data` (`docs/formats.md` §4).
pub fn trajectory_csv(network: &Network, run: &DayRun, tau_s: f64) -> String {
    let mut s = dhs_sim::output_columns(network).join(",");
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
            r.status.label(),
            r.fallback.map(|f| format!("{f:?}")).unwrap_or_default(),
            r.iterations,
            r.solve_s
        );
    }
    s
}
