//! Stage 4 of `reproduce-paper`: the control day (paper Section 5.2 "Control results",
//! Table 6): the study's control cases on the plant with the first seed's models of the grid,
//! their figure and their section of `results.md`.
//!
//! Each case is a unit of the artefact store that runs `cargo xtask control`'s day
//! ([`crate::control::control_day`], over `dhs_control::run_day`) with the profile's number of
//! samples; its `summary.json` is the library's typed [`ControlSummary`].

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use dhs_graph::Network;

use serde::Serialize;

use super::code::{Stage, key, text_hash};
use super::grid::Planned;
use super::stages::csv_columns;
use super::study::{self, PaperControl, Study};
use super::{Inputs, Run, shown};
use crate::control::ScenarioFiles;
use crate::figures::{Panel, Series, timeseries_svg};
use crate::fsutil::{read_text, write_atomic};
use dhs_control::Scenario;

/// A control day's `summary.json`: the typed summary of the `dhs-control` library (every key
/// must be present; `prediction` may be `null`), read by the store like every unit summary.
pub(crate) type ControlSummary = dhs_control::DaySummary;

/// The inputs of a closed-loop day (a control case, or a robustness day): content hashes of
/// the network, scenario and day texts, the grid unit of the NMPC's model (its directory
/// name: stage, seed and key, so a moved results directory keeps its days), the profile's
/// steps and the case's or variant's settings.
#[derive(Serialize)]
pub(crate) struct DaySpec<'a> {
    pub(crate) profile: &'a str,
    pub(crate) network: String,
    pub(crate) scenario: String,
    pub(crate) day: String,
    pub(crate) model_unit: Option<String>,
    pub(crate) steps: Option<usize>,
    pub(crate) case: Option<CaseSpec>,
    pub(crate) variant: Option<&'a super::study::RobustnessVariant>,
}

/// A control case's settings in a [`DaySpec`].
#[derive(Serialize)]
pub(crate) struct CaseSpec {
    label: String,
    observer: Option<dhs_control::ObserverKind>,
    rule_t0s_c: Option<f64>,
    p0_form: Option<nmpc::PowerForm>,
    /// The scenario's back-off dropped (`control_no_margin`); absent from the key when false.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    no_margin: bool,
}

impl<'a> DaySpec<'a> {
    /// The day of the study's scenario (texts `scenario_text`, `day_text`) with the model of
    /// the grid unit of directory name `model_unit` (none: the rule-based policy).
    pub(crate) fn new(
        study: &'a Study,
        scenario_text: &str,
        day_text: &str,
        model_unit: Option<String>,
        steps: Option<usize>,
    ) -> DaySpec<'a> {
        DaySpec {
            profile: study.profile.name,
            network: text_hash(&study.network_text),
            scenario: text_hash(scenario_text),
            day: text_hash(day_text),
            model_unit,
            steps,
            case: None,
            variant: None,
        }
    }
}

/// One controller of the control day and its summary.
pub(crate) struct ControlRun {
    pub(crate) label: String,
    /// Grid entry of the NMPC's model; `None` for the rule-based policy.
    pub(crate) model: Option<String>,
    pub(crate) summary: ControlSummary,
    /// The unit's directory (`trajectory.csv`).
    pub(crate) dir: PathBuf,
}

/// The study's scenario and its day, read and checked against the network.
pub(crate) fn read_scenario(study: &Study, network: &Network) -> anyhow::Result<ScenarioFiles> {
    let mut files = crate::control::read_scenario(&study.scenario_path, network)?;
    files.day_path = study::normalise(&files.day_path);
    Ok(files)
}

/// One planned control case: its position in the study, its unit and the grid unit of its
/// model (none: the rule-based policy).
pub(crate) struct ControlJob {
    pub(crate) case: usize,
    pub(crate) unit: String,
    pub(crate) key: u64,
    pub(crate) model: Option<Planned>,
}

/// The units of stage 4: every control case whose model the grid plans (its first seed's
/// unit), with the scenario's and day's texts `texts`.
pub(crate) fn plan(study: &Study, texts: &[String; 2], grid: &[Planned]) -> Vec<ControlJob> {
    let steps = study.profile.control_steps;
    let mut jobs = Vec::new();
    for (c, case) in study.control.iter().enumerate() {
        let model = match &case.model {
            Some(name) => {
                let first = study
                    .entry(name)
                    .and_then(|m| grid.iter().filter(|p| p.model == m).min_by_key(|p| p.seed));
                match first {
                    Some(p) => Some(p.clone()),
                    None => continue,
                }
            }
            None => None,
        };
        let spec = DaySpec {
            case: Some(CaseSpec {
                label: case.label.clone(),
                observer: study.control_observer,
                rule_t0s_c: case.t0s_c,
                p0_form: case.p0_form,
                no_margin: study.control_no_margin,
            }),
            ..DaySpec::new(
                study,
                &texts[0],
                &texts[1],
                model.as_ref().map(Planned::dir_name),
                steps,
            )
        };
        // Named by the model (or "rule"); a second case of the same model (another P0 form
        // or rule temperature) gets its position in the study, so every unit name is unique.
        let mut unit = format!("control-{}", case.model.as_deref().unwrap_or("rule"));
        if jobs.iter().any(|j: &ControlJob| j.unit == unit) {
            unit = format!("{unit}-case{c}");
        }
        jobs.push(ControlJob { case: c, unit, key: key(Stage::Control, &spec), model });
    }
    jobs
}

/// Stage 4: the control day: the study's control cases (for AROMA: NMPC with PI-GRU30, NMPC
/// with GRU54, ... and the rule-based policy) on the plant, with the first seed's models of
/// the grid.
pub(crate) fn stage_control(
    run: &mut Run,
    study: &Study,
    inputs: &Inputs,
    planned: &[ControlJob],
    docs: &Path,
) -> anyhow::Result<Vec<ControlRun>> {
    let ScenarioFiles { scenario: sc, profile, .. } = read_scenario(study, &inputs.network)?;
    let steps = study.profile.control_steps;
    let mut runs = Vec::new();
    for job in planned {
        let case = &study.control[job.case];
        let unit_dir = job.model.as_ref().map(|p| run.store.dir(&p.unit, p.key));
        let stage = &job.unit;
        let controller = if case.model.is_some() {
            crate::control::ControllerKind::Nmpc
        } else {
            crate::control::ControllerKind::Rule
        };
        let unit = run.unit(Stage::Control, stage, job.key, |dir| {
            let adjust = crate::control::Adjust {
                steps,
                observer: study.control_observer,
                rule_t0s_c: case.t0s_c,
                p0_form: case.p0_form,
                backoff_ts_min_k: study.control_no_margin.then_some(0.0),
                ..Default::default()
            };
            crate::control::control_day(
                &study.network_path,
                &study.scenario_path,
                controller,
                unit_dir.as_deref(),
                &adjust,
                dir,
            )
        })?;
        runs.push(ControlRun {
            label: case.label.clone(),
            model: case.model.clone(),
            summary: unit.summary,
            dir: unit.dir,
        });
    }
    let figures = docs.join("figures");
    control_figures(
        &runs,
        &inputs.network,
        &sc,
        &figures.join(study.figure_file("control_day.svg")),
    )?;
    inputs_figure(
        &inputs.network,
        &sc,
        &profile,
        &figures.join(study.figure_file("control_inputs.svg")),
    )?;
    Ok(runs)
}

/// Columns of a trajectory CSV by name, against the hour of the day.
fn trajectory_columns(path: &Path, names: &[&str], tau_s: f64) -> anyhow::Result<Vec<Series>> {
    let cols = csv_columns(&read_text(path)?, names).with_context(|| shown(path))?;
    Ok(cols
        .into_iter()
        .zip(names)
        .map(|(col, name)| Series {
            name: name.to_string(),
            points: col.into_iter().map(|(k, v)| (k as f64 * tau_s / 3600.0, v)).collect(),
            bound: false,
        })
        .collect())
}

fn control_figures(
    runs: &[ControlRun],
    net: &Network,
    sc: &Scenario,
    file: &Path,
) -> anyhow::Result<()> {
    let steps = runs.iter().map(|r| r.summary.steps).max().unwrap_or(0);
    let hour = |k: usize| k as f64 * sc.tau_s / 3600.0;
    let bound = |v: &dyn Fn(usize) -> f64| -> Vec<(f64, f64)> {
        (0..=steps).map(|k| (hour(k), v(k))).collect()
    };
    let nm = &sc.nmpc;
    let bound_rule = &sc.ts_min;
    let mut t0s = Vec::new();
    for r in runs {
        let mut col = trajectory_columns(&r.dir.join("trajectory.csv"), &["T0s"], sc.tau_s)?;
        t0s.push(Series { name: r.label.clone(), ..col.remove(0) });
    }
    t0s.push(Series {
        name: format!("bounds {} / {} °C", nm.t0s_min_c, nm.t0s_max_c),
        points: bound(&|_| nm.t0s_min_c),
        bound: true,
    });
    t0s.push(Series { name: String::new(), points: bound(&|_| nm.t0s_max_c), bound: true });
    let mut panels = vec![Panel {
        title: "station supply temperature T0s over the control day".into(),
        x_label: "hour of the day".into(),
        y_label: "°C".into(),
        series: t0s,
    }];
    if let Some(first) = runs.first() {
        let names: Vec<String> = net.load_ids().iter().map(|id| format!("Ts_{id}")).collect();
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        let mut series = trajectory_columns(&first.dir.join("trajectory.csv"), &names, sc.tau_s)?;
        series.push(Series {
            name: format!(
                "lower bound {} / {} °C",
                bound_rule.ts_min_night_c, bound_rule.ts_min_day_c
            ),
            points: bound(&|k| bound_rule.at(k)),
            bound: true,
        });
        series.push(Series {
            name: format!("upper bound {} °C", nm.ts_max_c),
            points: bound(&|_| nm.ts_max_c),
            bound: true,
        });
        panels.push(Panel {
            title: format!("load supply temperatures Ts_i, {}", first.label),
            x_label: "hour of the day".into(),
            y_label: "°C".into(),
            series,
        });
    }
    let svg = timeseries_svg(&panels)?;
    write_atomic(file, svg.as_bytes())
}

/// `figures/control_inputs.svg`: the control day's inputs from the scenario's day profile,
/// every load's demand and the electricity price against the hour of the day (the paper's
/// Figure 9, "NMPC inputs").
fn inputs_figure(
    net: &Network,
    sc: &Scenario,
    profile: &dhs_control::DayProfile,
    file: &Path,
) -> anyhow::Result<()> {
    let hour = |k: usize| k as f64 * sc.tau_s / 3600.0;
    let demands = net
        .load_ids()
        .iter()
        .enumerate()
        .map(|(i, id)| Series {
            name: dhs_signals::Signal::P(id.0).to_string(),
            points: (0..profile.len()).map(|k| (hour(k), profile.demand(k)[i])).collect(),
            bound: false,
        })
        .collect();
    let price = Series {
        name: "electricity price".into(),
        points: (0..profile.len()).map(|k| (hour(k), profile.price(k))).collect(),
        bound: false,
    };
    let panels = [
        Panel {
            title: "thermal demands of the control day".into(),
            x_label: "hour of the day".into(),
            y_label: "kW".into(),
            series: demands,
        },
        Panel {
            title: "electricity price of the control day".into(),
            x_label: "hour of the day".into(),
            y_label: "€/MWh".into(),
            series: vec![price],
        },
    ];
    let svg = timeseries_svg(&panels)?;
    write_atomic(file, svg.as_bytes())
}

/// The observer as the report names it.
pub(crate) fn observer_label(kind: dhs_control::ObserverKind) -> &'static str {
    match kind {
        dhs_control::ObserverKind::OpenLoop => "open-loop",
        dhs_control::ObserverKind::Ekf => "EKF",
        dhs_control::ObserverKind::OffsetFree => "offset-free",
        dhs_control::ObserverKind::EkfOffsetFree => "offset-free EKF",
    }
}

/// The paper's C_p / t_avg / P_loss of one controller, in brackets after its label.
fn paper_bracket(p: &PaperControl) -> Option<String> {
    if let Some(cost) = p.cost_eur {
        let solve = p.mean_solve_s.map_or("–".to_string(), |t| format!("{t:.0} s"));
        let loss = p.loss_kw.map_or("–".to_string(), |l| format!("{l:.1} kW"));
        return Some(format!(" [{cost:.1} € / {solve} / {loss}]"));
    }
    p.iteration_s.map(|t| format!(" [intractable: about {t:.0} s per iteration]"))
}

/// Section 4 of `results.md`.
pub(crate) fn control_section(s: &mut String, study: &Study, runs: &[ControlRun]) {
    if runs.is_empty() {
        return;
    }
    let has_paper = study.paper.is_some();
    let _ = writeln!(s, "## 4. The control day\n");
    let network = match crate::csvio::read_network(&study.network_path) {
        Ok(n) => n,
        Err(e) => {
            let _ = writeln!(s, "(network unreadable: {e})\n");
            return;
        }
    };
    match read_scenario(study, &network) {
        Ok(ScenarioFiles { scenario: sc, day_path, .. }) => {
            let steps = runs.iter().map(|r| r.summary.steps).max().unwrap_or(0);
            let _ = writeln!(
                s,
                "{} steps of {} s on the `dhs-sim` plant (`{}`, the day `{}`), after {} steps of \
                 rule-based operation; NMPC with N = {}, N_b = {}, {} observer, {} demand \
                 forecast, models of the grid's first seed. Metrics are computed on the \
                 plant.{}\n",
                steps,
                sc.tau_s,
                shown(&study.scenario_path),
                shown(&day_path),
                sc.prerun.steps,
                sc.nmpc.horizon_steps,
                sc.nmpc.block_steps,
                observer_label(study.control_observer.unwrap_or(sc.observer.kind)),
                match sc.forecast.kind {
                    dhs_control::ForecastKind::Perfect => "perfect",
                    dhs_control::ForecastKind::Multiplicative => "multiplicative-error",
                    dhs_control::ForecastKind::Model => "day-ahead forecaster",
                },
                if has_paper {
                    " The paper's numbers in brackets (Table 6) come from its own plant and day, \
                     so compare orderings and relative savings, not euros."
                } else {
                    ""
                }
            );
        }
        Err(e) => {
            let _ = writeln!(s, "(scenario unreadable: {e})\n");
        }
    }
    let _ = writeln!(
        s,
        "| controller | C_p [€] | t_avg [s] | max solve [s] | P_loss [kW] | ground loss [kW] | stored heat change [MWh] | C_p corrected for storage [€] | violation [K·h] | max T_s shortfall [K] |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    for r in runs {
        let m = &r.summary;
        let paper = study.paper_control(r.model.as_deref()).and_then(paper_bracket);
        let _ = writeln!(
            s,
            "| {}{} | {:.2} | {:.3} | {:.3} | {:.1} | {:.1} | {:+.3} | {:.2} | {:.3} | {:.2} |",
            r.label,
            paper.unwrap_or_default(),
            m.cost_eur,
            m.mean_solve_s,
            m.max_solve_s,
            m.mean_loss_kw,
            m.mean_ground_loss_kw,
            m.stored_heat_change_mwh,
            m.cost_corrected_eur,
            m.violation_kh,
            m.max_ts_shortfall_k,
        );
    }
    for rule in runs.iter().filter(|r| r.model.is_none()) {
        savings(s, study, runs, rule, &policy_name(runs, rule));
    }
    saving_sources(s, runs);
    let shortfalls: Vec<String> = runs
        .iter()
        .filter(|r| r.model.is_some())
        .map(|r| {
            let k = r.summary.max_ts_shortfall_k;
            format!(
                "{} {k:.2} K ({})",
                r.label,
                if k <= TS_SHORTFALL_TOLERANCE_K { "within" } else { "beyond" }
            )
        })
        .collect();
    if !shortfalls.is_empty() {
        let _ = writeln!(
            s,
            "Largest load supply temperature below its bound on the plant: {}. The NMPC's \
             bounds on T_s are soft and enforced on the model's prediction, so a model error \
             shows up as a small shortfall on the plant (the next table gives each model's \
             error along the day); the tolerance is {TS_SHORTFALL_TOLERANCE_K} K.\n",
            shortfalls.join("; "),
        );
    }
    prediction_table(s, runs);
    let _ = writeln!(s, "![control day](figures/{})\n", study.figure_file("control_day.svg"));
    let _ = writeln!(
        s,
        "The day's inputs{}: every load's demand and the electricity price.\n\n\
         ![control-day inputs](figures/{})\n",
        if has_paper { " (the paper's Figure 9, \"NMPC inputs\")" } else { "" },
        study.figure_file("control_inputs.svg")
    );
}

/// How the text names the rule-based run `rule`: "the rule-based policy" when it is the only
/// one, else by its label.
fn policy_name(runs: &[ControlRun], rule: &ControlRun) -> String {
    if runs.iter().filter(|r| r.model.is_none()).count() == 1 {
        "the rule-based policy".to_string()
    } else {
        format!("the {} policy", rule.label)
    }
}

/// Each NMPC's cost against the rule-based policy, with the paper's savings and the
/// perfect-model reference where the study gives them.
fn savings(s: &mut String, study: &Study, runs: &[ControlRun], rule: &ControlRun, against: &str) {
    let base = rule.summary.cost_eur;
    let base_c = rule.summary.cost_corrected_eur;
    let reference = study.perfect_model_saving_pct;
    let lines: Vec<String> = runs
        .iter()
        .filter(|r| r.model.is_some())
        .map(|r| {
            let (c, cc) = (r.summary.cost_eur, r.summary.cost_corrected_eur);
            format!(
                "{}: {:+.2} % ({:+.2} % after correcting for the heat drawn from storage{})",
                r.label,
                100.0 * (c / base - 1.0),
                100.0 * (cc / base_c - 1.0),
                reference.map_or(String::new(), |p| format!(
                    ", {:.0} % of the perfect-model reference's {p} % on this day",
                    100.0 * (1.0 - cc / base_c) / (-p / 100.0)
                ))
            )
        })
        .collect();
    if lines.is_empty() {
        return;
    }
    let paper_rule = study.paper_control(None).and_then(|p| p.cost_eur);
    let paper_savings: Vec<String> = runs
        .iter()
        .filter(|r| r.model.is_some())
        .filter_map(|r| {
            let cost = study.paper_control(r.model.as_deref())?.cost_eur?;
            Some(format!("{:+.1} % for {}", 100.0 * (cost / paper_rule? - 1.0), r.label))
        })
        .collect();
    let paper = if paper_savings.is_empty() {
        String::new()
    } else {
        format!(
            " The paper reports {} on its plant (Table 6); part of such a saving is heat drawn \
             from the network's storage by the end of the day, which the corrected column \
             removes.",
            paper_savings.join(" and ")
        )
    };
    let reference_note = if reference.is_some() {
        " The perfect-model reference optimised hourly values of T0s offline with an \
         energy-neutral end; the NMPC re-plans at every 5-minute sample and applies its first \
         value, so T0s can move 12 times an hour and a corrected saving above 100 % of the \
         reference is possible (we have not rerun the reference at that resolution)."
    } else {
        ""
    };
    let _ = writeln!(s, "\nCost against {against}: {}.{paper}{reference_note}\n", lines.join("; "));
}

/// Where each NMPC's cost differs from the (first) rule-based policy's, by the parts of
/// `summary.json` `cost_split_eur` (plant energy balance; `control::metrics` doc).
fn saving_sources(s: &mut String, runs: &[ControlRun]) {
    let Some(rule) = runs.iter().find(|r| r.model.is_none()) else { return };
    let against = policy_name(runs, rule);
    let mut lines = Vec::new();
    for r in runs.iter().filter(|r| r.model.is_some()) {
        let (a, b) = (&r.summary.cost_split_eur, &rule.summary.cost_split_eur);
        let (g, t, n, del) = (
            a.ground_loss - b.ground_loss,
            a.storage_timing - b.storage_timing,
            a.storage_net - b.storage_net,
            a.delivered - b.delivered,
        );
        let dg_kw = r.summary.mean_ground_loss_kw - rule.summary.mean_ground_loss_kw;
        lines.push(format!(
            "{}: {:+.2} € total = ground losses {g:+.2} € ({dg_kw:+.1} kW on average) + timing of \
             the stored heat {t:+.2} € + net heat drawn from storage {n:+.2} € + delivered heat \
             {del:+.2} €",
            r.label,
            g + t + n + del
        ));
    }
    if !lines.is_empty() {
        let _ = writeln!(
            s,
            "Where the difference of cost against {against} comes from, by the \
             plant's energy balance P0 = delivered + ground loss + change of stored heat, each \
             valued at the price of its sample (`cost_split_eur` in `summary.json`; timing = \
             heat stored while cheap and drawn while expensive, relative to the day's mean \
             price): {}.\n",
            lines.join("; ")
        );
    }
}

/// The models' prediction error along the applied trajectory (`summary.json` `prediction`).
fn prediction_table(s: &mut String, runs: &[ControlRun]) {
    let rows: Vec<(&ControlRun, &dhs_control::PredictionSummary)> =
        runs.iter().filter_map(|r| Some((r, r.summary.prediction.as_ref()?))).collect();
    let Some((_, first)) = rows.first() else { return };
    let steps: Vec<String> = first.horizon_steps.iter().map(usize::to_string).collect();
    let _ = writeln!(
        s,
        "Prediction error of each NMPC's model along the day it controlled: from every sample \
         the model runs from the state estimate the NMPC got, with the inputs actually applied \
         and the true demands, and its outputs after j steps are compared with the plant's \
         (all loads pooled; bias = model − plant, so a positive T_s bias means the model \
         expects warmer supply than the plant delivers and its NMPC under-heats).\n"
    );
    let steps = steps.join(" / ");
    let _ = writeln!(
        s,
        "| model | T_s RMS [K] after {steps} steps | T_s bias [K] after {steps} steps | T0r RMS over the horizon [K] |\n|---|---|---|---|"
    );
    let cells = |v: &[Option<f64>], sign: bool| -> String {
        v.iter()
            .map(|x| match x {
                Some(x) if sign => format!("{x:+.2}"),
                Some(x) => format!("{x:.2}"),
                None => "–".into(),
            })
            .collect::<Vec<_>>()
            .join(" / ")
    };
    for (r, p) in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} |",
            r.label,
            cells(&p.ts_rms_k, false),
            cells(&p.ts_bias_k, true),
            p.t0r_rms_horizon_k.map_or("–".to_string(), |x| format!("{x:.2}"))
        );
    }
    let _ = writeln!(s);
}

/// Largest shortfall of a load supply temperature below its lower bound on the plant that the
/// control day accepts ("no plant violation of the 70/65 °C supply bounds beyond a documented
/// tolerance"), K.
const TS_SHORTFALL_TOLERANCE_K: f64 = 0.5;
