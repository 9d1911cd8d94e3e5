//! Stage 3b of `reproduce-paper`: the physics-informed loss of the remark after the paper's
//! "Sensitivity analysis" (Karpatne et al.: "the load supply temperature is always greater
//! than the output one"; the paper saw no evident improvement and discarded it).
//!
//! The study's `[physics_loss]` names a grid entry (`baseline`, for AROMA the 54-state GRU)
//! and a train config that is the baseline's plus `[train] physics_loss` (checked: nothing
//! else may differ). For every seed of the profile one unit trains that config with the
//! grid's budget into its directory and evaluates both models in free run on the test split:
//! FIT, R² min and max, the share of test samples in which some load has a predicted
//! `Tc_<id> > Ts_<id>`, and the largest such difference (`pi_rnn::SupplyReturnPairs`); the
//! measured outputs give the same share for reference. The model without the penalty is the
//! grid unit of the same seed, whose directory name (which carries its key) is part of this
//! unit's key, so a re-run reuses both. Units run in parallel with rayon, like the grid's.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, bail};
use study_runner::execute;

use super::Run;
use super::code::Stage;
use super::grid::GridResult;
use super::grid::{Planned, TrainSpec, planned};
use super::study::Study;
use super::summary::{PhysicsEval, PhysicsSummary};
use crate::train::{prepare, read_config, read_table, train_one};

/// Checks the study's `[physics_loss]` (if any): its config trains on the study's network,
/// differs from the baseline's config only in `train.physics_loss`, whose weight is positive.
/// Returns that weight.
pub(crate) fn check(study: &Study, data_rows: usize) -> anyhow::Result<Option<f64>> {
    let Some(p) = &study.physics_loss else { return Ok(None) };
    let Some(m) = study.entry(&p.baseline) else {
        bail!("`[physics_loss]`: `{}` is not a grid entry", p.baseline);
    };
    let entry = &study.grid[m];
    let base = super::grid::check_entry(entry, study, data_rows)?;
    let ctx = || format!("`[physics_loss]` config {}", p.config.display());
    let with = read_config(&p.config).with_context(ctx)?;
    if !base.same_but_physics_loss(&with) {
        bail!(
            "{}: must be the config of `{}` ({}) plus `[train] physics_loss`, nothing else",
            ctx(),
            p.baseline,
            entry.config.display()
        );
    }
    match with.train.physics_loss {
        Some(pl) if pl.weight > 0.0 => Ok(Some(pl.weight)),
        _ => bail!("{}: needs `[train] physics_loss = {{ weight = ... }}` with weight > 0", ctx()),
    }
}

/// Free-run metrics and order violations of the model in `model_dir` on the test rows of
/// `table`, after the model's washout; and the measured share on the same rows.
fn evaluate(
    model_dir: &Path,
    table: &pi_rnn::Table,
    best_epoch: usize,
) -> anyhow::Result<(PhysicsEval, [f64; 2])> {
    let loaded = crate::evaluate::read_model(model_dir)?;
    let ctx = || format!("{}", model_dir.display());
    let rows = loaded.split().and_then(|s| s.block("test")).context("model.json has no split")?;
    let washout = loaded.washout().context("model.json has no washout")?;
    let file = loaded.file();
    let (u, y) = pi_rnn::normalised_io(file, table, rows.clone()).with_context(ctx)?;
    let (metrics, mut pred) =
        pi_rnn::free_run_metrics(loaded.normalised(), &file.outputs, &u, &y, washout)
            .with_context(ctx)?;
    file.normalization(&file.outputs)?.denormalize_in_place(&mut pred);
    let n_y = file.outputs.len();
    let pairs = pi_rnn::SupplyReturnPairs::from_outputs(&file.outputs)?;
    let pred = &pred[washout * n_y..];
    let measured = table.select(&file.outputs, rows.start + washout..rows.end)?;
    Ok((
        PhysicsEval {
            fit: metrics.fit_mean,
            r2_min: metrics.r2_min,
            r2_max: metrics.r2_max,
            violation_pct: 100.0 * pairs.violation_share(pred)?,
            max_violation_k: pairs.max_violation(pred)?,
            best_epoch,
        },
        [100.0 * pairs.violation_share(&measured)?, pairs.max_violation(&measured)?],
    ))
}

/// The units of stage 3b: one per seed of the grid's budget, each against the planned grid
/// unit of the baseline with that seed (its directory name is in the key).
pub(crate) fn plan(study: &Study, data_key: u64, grid: &[Planned]) -> Vec<Planned> {
    let Some(p) = &study.physics_loss else { return Vec::new() };
    let Some(m) = study.entry(&p.baseline) else { return Vec::new() };
    let budget = &study.profile.grid;
    let mut units = Vec::new();
    for &seed in &budget.seeds {
        let Some(base) = planned(grid, m, seed) else { continue };
        let spec = TrainSpec {
            baseline: Some(base.dir_name()),
            ..TrainSpec::new(&p.config_text, &study.network_text, data_key, seed, budget)
        };
        let key = super::code::key(Stage::Physics, &spec);
        units.push(Planned {
            model: m,
            seed,
            unit: format!("physics-{}-seed{seed}", p.baseline),
            key,
        });
    }
    units
}

/// Stage 3b: the planned units (module doc), against the grid's units of this run.
pub(crate) fn stage_physics(
    run: &mut Run,
    study: &Study,
    planned: &[Planned],
    data_csv: &Path,
    grid: &[GridResult],
) -> anyhow::Result<Vec<PhysicsSummary>> {
    let Some(weight) = check(study, study.profile.data_samples)? else { return Ok(Vec::new()) };
    let Some(p) = &study.physics_loss else { return Ok(Vec::new()) };
    let budget = &study.profile.grid;
    let mut jobs = Vec::new();
    for unit in planned {
        let seed = unit.seed;
        let Some(base) = grid.iter().find(|r| r.model == unit.model && r.seed == seed) else {
            bail!("`[physics_loss]`: no grid unit of `{}` with seed {seed}", p.baseline);
        };
        jobs.push((seed, base, unit.unit.clone(), unit.key));
    }
    let fp = run.fingerprint(Stage::Physics);
    let units = execute(&jobs, |(seed, base, stage, key)| {
        run.store.run(stage, *key, fp, |dir| {
            let mut cfg = read_config(&p.config)?;
            cfg.train.epochs = budget.epochs;
            cfg.train.patience = budget.patience;
            cfg.train.validate()?;
            let prep = prepare(&p.config, &cfg, data_csv, *seed)?;
            let res = train_one(&prep, *seed, dir, &|_, _| {})?;
            let table = read_table(data_csv)?;
            let (with, [data_violation_pct, data_max_violation_k]) =
                evaluate(dir, &table, res.report.best_epoch)?;
            let (without, _) = evaluate(&base.unit.dir, &table, base.unit.summary.best_epoch)?;
            Ok(PhysicsSummary {
                seed: *seed,
                baseline: p.baseline.clone(),
                config: p.config.display().to_string(),
                weight,
                without,
                with,
                data_violation_pct,
                data_max_violation_k,
                train_s: res.wall_s,
            })
        })
    })?;
    let mut runs = Vec::with_capacity(jobs.len());
    for ((_, _, stage, _), unit) in jobs.iter().zip(units) {
        run.report(stage, &unit);
        runs.push(unit.summary);
    }
    Ok(runs)
}

/// "mean ± std" over the seeds.
fn stat(runs: &[PhysicsSummary], f: impl Fn(&PhysicsSummary) -> f64) -> (f64, f64) {
    let v: Vec<f64> = runs.iter().map(f).collect();
    crate::train::mean_std(&v)
}

/// Section 3b of `results.md`.
pub(crate) fn physics_section(s: &mut String, study: &Study, runs: &[PhysicsSummary]) {
    let (Some(p), Some(first)) = (&study.physics_loss, runs.first()) else { return };
    let Some(m) = study.entry(&p.baseline) else { return };
    let base_label = &study.grid[m].label;
    let b = &study.profile.grid;
    let _ = writeln!(s, "## 3b. Physics-informed loss: supply above outlet temperature\n");
    if study.paper.is_some() {
        let _ = writeln!(
            s,
            "The paper (remark after \"Sensitivity analysis\") trains a standard GRU with a \
             physics-informed loss (Karpatne et al.): \"the load supply temperature is always \
             greater than the output one\", and \"a performance improvement is not evident with \
             respect to standard approaches\", so it discards the method without giving \
             numbers.\n"
        );
    }
    let _ = writeln!(
        s,
        "Ours: `{}` is `{}` plus `[train] physics_loss = {{ weight = {} }}`: the training loss \
         adds w · mean(relu(Tc_i − Ts_i)²) in K² over every load, step and window after the \
         washout (`docs/training.md`). Both are trained on the same {} seed(s) {:?} for at most \
         {} epochs{}, the model without the penalty being the grid's. Values: mean ± std over \
         seeds, free run on the test split after the washout.\n",
        super::shown(&p.config),
        super::shown(&study.grid[m].config),
        first.weight,
        b.seeds.len(),
        b.seeds,
        b.epochs,
        b.patience.map_or(String::new(), |n| format!(" (patience {n})")),
    );
    let _ = writeln!(
        s,
        "| model | FIT [%] | R² min [%] | R² max [%] | test samples with some Tc_i > Ts_i [%] | largest Tc_i − Ts_i [K] |\n|---|---|---|---|---|---|"
    );
    let pm = |v: (f64, f64), d: usize| format!("{:.d$} ± {:.d$}", v.0, v.1);
    type Pick = fn(&PhysicsSummary) -> &PhysicsEval;
    let rows: [(&str, Pick); 2] = [(base_label, |r| &r.without), (&p.label, |r| &r.with)];
    for (label, pick) in rows {
        let _ = writeln!(
            s,
            "| {label} | {} | {} | {} | {} | {} |",
            pm(stat(runs, |r| pick(r).fit), 1),
            pm(stat(runs, |r| pick(r).r2_min), 1),
            pm(stat(runs, |r| pick(r).r2_max), 1),
            pm(stat(runs, |r| pick(r).violation_pct), 2),
            pm(stat(runs, |r| pick(r).max_violation_k), 2),
        );
    }
    let _ = writeln!(
        s,
        "| measured outputs (test split) | – | – | – | {:.2} | {:.2} |\n",
        first.data_violation_pct, first.data_max_violation_k
    );
    let (fit0, fit1) = (stat(runs, |r| r.without.fit), stat(runs, |r| r.with.fit));
    let (v0, v1) =
        (stat(runs, |r| r.without.violation_pct).0, stat(runs, |r| r.with.violation_pct).0);
    let d_fit = fit1.0 - fit0.0;
    let noise = (2.0 * fit0.1.max(fit1.1)).max(1.0);
    let identical =
        runs.iter().all(|r| r.with.fit == r.without.fit && r.with.r2_min == r.without.r2_min);
    let accuracy = if identical {
        "leaves every model as it was (the same FIT and R² to the last digit): the trained \
         models never predicted Tc_i > Ts_i on a training window, so the penalty was zero \
         throughout"
            .to_string()
    } else if d_fit.abs() < noise {
        format!(
            "changes the test FIT by {d_fit:+.1} points, less than {noise:.1} (the larger of 1 \
             point and twice the seeds' std): no clear change in accuracy"
        )
    } else if d_fit > 0.0 {
        format!("raises the test FIT by {d_fit:.1} points")
    } else {
        format!("lowers the test FIT by {:.1} points", -d_fit)
    };
    let order = if v0 == 0.0 && v1 == 0.0 {
        "neither model predicts an outlet temperature above the supply one on the test split, so \
         the penalty has nothing to correct there"
            .to_string()
    } else if v1 < v0 {
        format!(
            "it cuts the share of test samples that break the order from {v0:.2} % to {v1:.2} %"
        )
    } else {
        format!(
            "it does not reduce the share of test samples that break the order ({v0:.2} % without, {v1:.2} % with)"
        )
    };
    let _ = writeln!(
        s,
        "On our data the penalty {accuracy}, and {order}.{}\n",
        if study.profile.name == "quick" {
            " The quick profile trains far fewer epochs than the full one."
        } else {
            ""
        }
    );
}
