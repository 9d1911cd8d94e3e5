//! Stage 4b of `reproduce-paper`: robustness of the load supply-temperature bound. The control
//! day of the study's scenario for every seed of the `[robustness]` models of the grid, under
//! every variant (for AROMA: the paper's open-loop observer, the EKF, the offset-free
//! observer, the offset-free observer under a demand forecast error or measurement noise, and
//! a back-off of the bound), with the violation, the largest shortfall and the costs per model
//! and variant, spread over seeds.
//!
//! Each (model, seed, variant) is a unit of the artefact store over `cargo xtask control`'s
//! day ([`crate::control::control_day`]); the days run in parallel, one per core.

use std::fmt::Write as _;

use study_runner::execute;

use super::Run;
use super::code::{Stage, key};
use super::control_stage::DaySpec;
use super::control_stage::{ControlSummary, observer_label};
use super::grid::Planned;
use super::study::{Robustness, RobustnessVariant, Study};
use crate::control::Adjust;
use crate::figures::{Panel, Series};
use study_runner::Unit;

/// One day of the robustness study.
pub(crate) struct RobustnessRun {
    /// Grid entry of the model.
    pub(crate) model: usize,
    pub(crate) seed: u64,
    /// Variant index in the study.
    pub(crate) variant: usize,
    pub(crate) summary: ControlSummary,
}

/// The scenario changes of a variant; `data` are the identification data, from which the
/// validation-error quantiles of a model file that does not record them are computed.
fn adjust<'a>(v: &RobustnessVariant, steps: Option<usize>, data: &'a pi_rnn::Table) -> Adjust<'a> {
    Adjust {
        steps,
        observer: Some(v.observer),
        forecast_relative_std: v.forecast_relative_std,
        noise: v.noise,
        backoff_ts_min_k: v.backoff_ts_min_k,
        backoff_model_quantile: v.backoff_model_quantile,
        backoff_adaptive: v.backoff_adaptive,
        rule_t0s_c: None,
        p0_form: None,
        tune_heating_curve: false,
        perfect_forecast: false,
        part: None,
        validation_data: Some(data),
    }
}

/// Stage 4b: every (model, seed, variant) day of the study's `[robustness]`, in parallel
/// (rayon, one day per thread; each day is single-threaded).
pub(crate) fn stage_robustness(
    run: &mut Run,
    study: &Study,
    planned: &[RobustnessJob],
    data_csv: &std::path::Path,
    docs: &std::path::Path,
) -> anyhow::Result<Vec<RobustnessRun>> {
    let Some(rob) = &study.robustness else { return Ok(Vec::new()) };
    let data = crate::train::read_table(data_csv)?;
    let steps = study.profile.robustness_steps;
    let fp = run.fingerprint(Stage::Robustness);
    let dirs: Vec<std::path::PathBuf> =
        planned.iter().map(|j| run.store.dir(&j.model.unit, j.model.key)).collect();
    let jobs: Vec<(&RobustnessJob, &std::path::PathBuf)> = planned.iter().zip(&dirs).collect();
    let units = execute(&jobs, |(job, model_dir)| {
        let adjust = adjust(&rob.variant[job.variant], steps, &data);
        run.store.run(&job.unit, job.key, fp, |dir| {
            crate::control::control_day(
                &study.network_path,
                &study.scenario_path,
                crate::control::ControllerKind::Nmpc,
                Some(model_dir.as_path()),
                &adjust,
                dir,
            )
        })
    })?;
    let mut runs = Vec::with_capacity(planned.len());
    for (job, unit) in planned.iter().zip(units) {
        let unit: Unit<ControlSummary> = unit;
        run.report(&job.unit, &unit);
        let (model, seed, variant) = (job.model.model, job.model.seed, job.variant);
        runs.push(RobustnessRun { model, seed, variant, summary: unit.summary });
    }
    let panels = tradeoff_panels(study, &runs);
    if !panels.is_empty() {
        let path = docs.join("figures").join(study.figure_file(TRADEOFF_FIGURE));
        crate::fsutil::write_atomic(&path, crate::figures::curves_svg(&panels)?.as_bytes())?;
    }
    Ok(runs)
}

/// The file name (before [`Study::figure_file`]) of [`tradeoff_panels`]' figure.
const TRADEOFF_FIGURE: &str = "robustness_tradeoff.svg";

/// One planned robustness day: the grid unit of its model and seed, the variant's position,
/// its unit name and key.
pub(crate) struct RobustnessJob {
    pub(crate) model: Planned,
    pub(crate) variant: usize,
    pub(crate) unit: String,
    pub(crate) key: u64,
}

/// The units of stage 4b: every `[robustness]` model x seed (the grid's planned units, by
/// seed) x variant, in table order, with the scenario's and day's texts `texts`.
pub(crate) fn plan(study: &Study, texts: &[String; 2], grid: &[Planned]) -> Vec<RobustnessJob> {
    let Some(rob) = &study.robustness else { return Vec::new() };
    let steps = study.profile.robustness_steps;
    let mut jobs = Vec::new();
    for name in &rob.models {
        let Some(m) = study.entry(name) else { continue };
        let mut units: Vec<&Planned> = grid.iter().filter(|p| p.model == m).collect();
        units.sort_by_key(|p| p.seed);
        for g in units {
            for (vi, v) in rob.variant.iter().enumerate() {
                let spec = DaySpec {
                    variant: Some(v),
                    ..DaySpec::new(study, &texts[0], &texts[1], Some(g.dir_name()), steps)
                };
                jobs.push(RobustnessJob {
                    model: g.clone(),
                    variant: vi,
                    unit: format!("robustness-{name}-seed{}-v{}", g.seed, vi + 1),
                    key: key(Stage::Robustness, &spec),
                });
            }
        }
    }
    jobs
}

/// Mean, minimum and maximum.
fn spread(v: &[f64]) -> (f64, f64, f64) {
    let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (mean, lo, hi)
}

/// "mean (min–max)" with `d` decimals, or the value alone for one seed.
fn cell(v: &[f64], d: usize) -> String {
    let (mean, lo, hi) = spread(v);
    if v.len() == 1 { format!("{mean:.d$}") } else { format!("{mean:.d$} ({lo:.d$}–{hi:.d$})") }
}

/// Goals of the offset-free NMPC on the committed day: the largest shortfall and the
/// violation of every model at most these (K, K·h), at a storage-corrected cost at most this
/// much above the open-loop day's (%).
const GOAL_SHORTFALL_K: f64 = 0.1;
const GOAL_VIOLATION_KH: f64 = 0.05;
const GOAL_COST_PCT: f64 = 0.2;

/// The goal check of one offset-free variant: days checked, and per model the number of days
/// that miss with a description.
struct GoalCheck {
    variant: usize,
    days: usize,
    misses: Vec<(usize, String)>,
}

/// The reference of a variant's cost: the open-loop NMPC without a margin (as its days
/// ran: the scenario's back-off with the variant's changes) under the same forecast error
/// and noise when the study has that variant, else the one without either.
fn reference_variant(
    rob: &Robustness,
    runs: &[RobustnessRun],
    v: &RobustnessVariant,
) -> Option<usize> {
    let open_loop = |vi: usize| {
        let mut days = runs.iter().filter(|r| r.variant == vi).peekable();
        rob.variant[vi].observer == dhs_control::ObserverKind::OpenLoop
            && days.peek().is_some()
            && days.all(|r| {
                let x = &r.summary;
                x.backoff_ts_min_k == 0.0
                    && x.backoff_model_quantile.is_none()
                    && x.ts_margins.is_none()
            })
    };
    let same = |o: &RobustnessVariant| {
        o.forecast_relative_std == v.forecast_relative_std && o.noise == v.noise
    };
    let plain = |o: &RobustnessVariant| o.forecast_relative_std.is_none() && o.noise.is_none();
    let find = |f: &dyn Fn(&RobustnessVariant) -> bool| {
        (0..rob.variant.len()).find(|&vi| f(&rob.variant[vi]) && open_loop(vi))
    };
    find(&same).or_else(|| find(&plain))
}

/// Storage-corrected cost of each of `rows` (one model and variant) against its reference's
/// day of the same model and seed, %; `None` where that day is missing.
fn relative_costs(
    rob: &Robustness,
    runs: &[RobustnessRun],
    rows: &[&RobustnessRun],
) -> Vec<Option<f64>> {
    rows.iter()
        .map(|r| {
            let base = reference_variant(rob, runs, &rob.variant[r.variant])?;
            let b = runs
                .iter()
                .find(|o| o.variant == base && o.model == r.model && o.seed == r.seed)?;
            Some(100.0 * (r.summary.cost_corrected_eur / b.summary.cost_corrected_eur - 1.0))
        })
        .collect()
}

/// `figures/robustness_tradeoff.svg`: per model, the mean over seeds of the day's violation
/// against its corrected cost relative to the open-loop NMPC, for the offset-free NMPC
/// without forecast error or noise: no margin, a fixed margin, the validation-error quantile
/// over its levels and the adaptive margins over theirs (each a curve in its level).
pub(crate) fn tradeoff_panels(study: &Study, runs: &[RobustnessRun]) -> Vec<Panel> {
    let Some(rob) = &study.robustness else { return Vec::new() };
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let mut panels = Vec::new();
    for name in &rob.models {
        let Some(m) = study.entry(name) else { continue };
        // (family, level, cost %, violation K·h)
        let mut points: Vec<(String, f64, f64, f64)> = Vec::new();
        for (vi, v) in rob.variant.iter().enumerate() {
            let offset_free = v.observer == dhs_control::ObserverKind::OffsetFree;
            if !offset_free || v.forecast_relative_std.is_some() || v.noise.is_some() {
                continue;
            }
            let rows: Vec<&RobustnessRun> =
                runs.iter().filter(|r| r.model == m && r.variant == vi).collect();
            let rel: Vec<f64> = relative_costs(rob, runs, &rows).into_iter().flatten().collect();
            let Some(first) = rows.first() else { continue };
            if rel.len() != rows.len() {
                continue;
            }
            let x = &first.summary;
            let (family, level) = match (&x.ts_margins, x.backoff_model_quantile) {
                (Some(a), _) => ("adaptive margins, level".to_string(), a.level),
                (None, Some(p)) => ("validation-error quantile, p".to_string(), p),
                (None, None) if x.backoff_ts_min_k > 0.0 => {
                    (format!("fixed {} K", x.backoff_ts_min_k), 0.0)
                }
                (None, None) => ("no margin".to_string(), 0.0),
            };
            let violation: Vec<f64> = rows.iter().map(|r| r.summary.violation_kh).collect();
            points.push((family, level, mean(&rel), mean(&violation)));
        }
        points.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
        // One series per family, named with its levels ("adaptive margins, level 0.9, 0.95").
        let mut series: Vec<Series> = Vec::new();
        let mut levels: Vec<Vec<f64>> = Vec::new();
        for (family, level, cost, violation) in points {
            match series.last_mut() {
                Some(last) if last.name == family => {
                    last.points.push((cost, violation));
                    levels.last_mut().expect("one per series").push(level);
                }
                _ => {
                    series.push(Series {
                        name: family,
                        points: vec![(cost, violation)],
                        bound: false,
                    });
                    levels.push(vec![level]);
                }
            }
        }
        for (s, levels) in series.iter_mut().zip(&levels) {
            if s.name.ends_with(", level") || s.name.ends_with(", p") {
                let shown: Vec<String> = levels.iter().map(|l| l.to_string()).collect();
                s.name = format!("{} {}", s.name, shown.join(", "));
            }
        }
        if !series.is_empty() {
            // The goal's corner: the violation and cost limits as bound lines.
            let xs = series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
            let lo = xs.fold(GOAL_COST_PCT, f64::min);
            series.push(Series {
                name: format!("goal: {GOAL_VIOLATION_KH} K·h, +{GOAL_COST_PCT} %"),
                points: vec![(lo, GOAL_VIOLATION_KH), (GOAL_COST_PCT, GOAL_VIOLATION_KH)],
                bound: true,
            });
            series.push(Series {
                name: String::new(),
                points: vec![(GOAL_COST_PCT, 0.0), (GOAL_COST_PCT, GOAL_VIOLATION_KH)],
                bound: true,
            });
            panels.push(Panel {
                title: format!("{}: violation against cost, mean over seeds", study.grid[m].label),
                x_label: "corrected cost vs open-loop NMPC [%]".to_string(),
                y_label: "violation [K·h]".to_string(),
                series,
            });
        }
    }
    panels
}

/// Section 4b of `results.md`.
pub(crate) fn robustness_section(s: &mut String, study: &Study, runs: &[RobustnessRun]) {
    let Some(rob) = &study.robustness else { return };
    if runs.is_empty() {
        return;
    }
    let seeds: std::collections::BTreeSet<u64> = runs.iter().map(|r| r.seed).collect();
    let steps = runs.iter().map(|r| r.summary.steps).max().unwrap_or(0);
    let _ = writeln!(s, "## 4b. Robustness of the supply-temperature bound\n");
    let _ = writeln!(
        s,
        "The control day of section 4 ({steps} samples) for every seed of the grid's models \
         ({} seed(s): {}), under each variant: the observer that gives the NMPC its state, and \
         for the offset-free observer a demand forecast error or noise on the measured \
         outputs, and the margin on the loads' lower T_s bounds (none, fixed, the model's \
         validation-error quantile, or adaptive). The bounds on T_s are soft and enforced on \
         the model's prediction; the offset-free observer adds an integrating disturbance per \
         model output (nmpc crate, module `observer`), so a model's bias is cancelled in the \
         bound. Per model and variant: mean over seeds (min–max). Costs relative to the \
         open-loop NMPC without a margin of the same model and seed, under the same forecast \
         error and noise where the study has that variant, after correcting for storage.\n",
        seeds.len(),
        seeds.iter().map(u64::to_string).collect::<Vec<_>>().join(", ")
    );
    let _ = writeln!(
        s,
        "| model | variant | violation [K·h] | max T_s shortfall [K] | C_p [€] | C_p corrected [€] | corrected vs open loop [%] | mean solve [ms] |\n|---|---|---|---|---|---|---|---|"
    );
    // Per offset-free variant: days checked, and per model the seeds that miss.
    let mut goals: Vec<GoalCheck> = Vec::new();
    for name in &rob.models {
        let Some(m) = study.entry(name) else { continue };
        for (vi, v) in rob.variant.iter().enumerate() {
            let rows: Vec<&RobustnessRun> =
                runs.iter().filter(|r| r.model == m && r.variant == vi).collect();
            if rows.is_empty() {
                continue;
            }
            let get = |f: fn(&ControlSummary) -> f64| {
                rows.iter().map(|r| f(&r.summary)).collect::<Vec<_>>()
            };
            let rel_of = relative_costs(rob, runs, &rows);
            let rel: Vec<f64> = rel_of.iter().flatten().copied().collect();
            let violation = get(|x| x.violation_kh);
            let shortfall = get(|x| x.max_ts_shortfall_k);
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {} | {} |",
                study.grid[m].label,
                v.label,
                cell(&violation, 3),
                cell(&shortfall, 2),
                cell(&get(|x| x.cost_eur), 2),
                cell(&get(|x| x.cost_corrected_eur), 2),
                if rel.is_empty() { "–".to_string() } else { cell(&rel, 2) },
                cell(&get(|x| 1000.0 * x.mean_solve_s), 1),
            );
            let offset_free = matches!(
                v.observer,
                dhs_control::ObserverKind::OffsetFree | dhs_control::ObserverKind::EkfOffsetFree
            );
            if offset_free {
                let entry = match goals.iter_mut().find(|g| g.variant == vi) {
                    Some(g) => g,
                    None => {
                        goals.push(GoalCheck { variant: vi, days: 0, misses: Vec::new() });
                        goals.last_mut().expect("just pushed")
                    }
                };
                let mut missed = Vec::new();
                for (r, rel) in rows.iter().zip(&rel_of) {
                    entry.days += 1;
                    let x = &r.summary;
                    if x.max_ts_shortfall_k > GOAL_SHORTFALL_K
                        || x.violation_kh > GOAL_VIOLATION_KH
                        || rel.is_some_and(|c| c > GOAL_COST_PCT)
                    {
                        missed.push((r, rel.unwrap_or(f64::NAN)));
                    }
                }
                if !missed.is_empty() {
                    let worst = |f: &dyn Fn(&(&&RobustnessRun, f64)) -> f64| {
                        missed.iter().map(f).fold(f64::NEG_INFINITY, f64::max)
                    };
                    entry.misses.push((
                        missed.len(),
                        format!(
                            "{} seed {}: up to {:.3} K·h, {:.2} K, {:+.2} %",
                            study.grid[m].label,
                            missed
                                .iter()
                                .map(|(r, _)| r.seed.to_string())
                                .collect::<Vec<_>>()
                                .join(", "),
                            worst(&|(r, _)| r.summary.violation_kh),
                            worst(&|(r, _)| r.summary.max_ts_shortfall_k),
                            worst(&|(_, c)| *c),
                        ),
                    ));
                }
            }
        }
    }
    let _ = writeln!(s);
    if !tradeoff_panels(study, runs).is_empty() {
        let _ = writeln!(
            s,
            "Violation against cost per model (offset-free NMPC, no forecast error or noise): \
             each margin family over its levels.\n\n![robustness trade-off](figures/{})\n",
            study.figure_file(TRADEOFF_FIGURE)
        );
    }
    let _ = writeln!(
        s,
        "Goal of the offset-free NMPC: on every day, at most \
         {GOAL_SHORTFALL_K} K of largest shortfall and {GOAL_VIOLATION_KH} K·h of violation, at a \
         corrected cost at most {GOAL_COST_PCT} % above the open-loop day's.\n"
    );
    for GoalCheck { variant, days, misses } in &goals {
        let n_missed: usize = misses.iter().map(|(n, _)| n).sum();
        let label = &rob.variant[*variant].label;
        if n_missed == 0 {
            let _ = writeln!(s, "- {label}: met on all {days} days.");
        } else {
            let which: Vec<&str> = misses.iter().map(|(_, m)| m.as_str()).collect();
            let _ = writeln!(
                s,
                "- {label}: met on {} of {days} days; missed by {}.",
                days - n_missed,
                which.join("; ")
            );
        }
    }
    let _ = writeln!(
        s,
        "\nWhere and why the days miss, and what was checked: `docs/nmpc.md`, section \"The \
         supply-temperature bound on the plant\".\n"
    );
    let _ = writeln!(
        s,
        "Observers: {}.\n",
        rob.variant
            .iter()
            .map(|v| format!("{} = {}", v.label, observer_label(v.observer)))
            .collect::<Vec<_>>()
            .join("; ")
    );
}
