//! Stage 3a of `reproduce-paper`: the model selection that precedes the paper's grid
//! (Section 5.1, "Identification results": "two families of RNN architectures are first
//! tested, i.e., LSTM and GRU, as well as different combinations of hyperparameters, i.e.,
//! amount of hidden layers, of neurons and optimizers (e.g., ADAM and RMSProp)", judged by
//! FIT, R² min and max, best epoch and training time to the best epoch).
//!
//! The study's `[selection]` names train configs (`[[selection.model]]`) and optimizers
//! (`[[selection.optimizer]]`). Every model is trained with every optimizer (the config's own
//! optimizer replaced, nothing else) on the first `selection_seeds` seeds of the profile with
//! the grid's epoch budget and patience, and evaluated like the grid: free run on the test
//! split. One (model, optimizer, seed) is one unit of the artefact store, keyed by the config
//! text, the optimizer, the network text, the data set's key, the seed and the budget. A
//! combination that is a grid entry with its own optimizer (same config text) is not trained
//! again: the grid's unit of that seed is its result. Units run in parallel with rayon; a
//! `--shard` takes its share by their position in the study's plan (`super::plan`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use pi_rnn::ModelKind;

use super::code::Stage;
use super::grid::{GridResult, TrainJob, TrainSpec, check_entry, train_units};
use super::study::{DataShare, GridEntry, Study};
use super::summary::GridSummary;
use super::{Run, shown};
use crate::train::mean_std;
use study_runner::Shard;

/// One trained (or grid-reused) combination.
pub(crate) struct SelectionResult {
    /// Position in `[[selection.model]]`.
    pub(crate) model: usize,
    /// Position in `[[selection.optimizer]]`.
    pub(crate) optimizer: usize,
    pub(crate) seed: u64,
    pub(crate) summary: GridSummary,
    /// Unit directory (the grid's when reused).
    pub(crate) dir: PathBuf,
    /// Name of the grid entry whose unit this is, if reused.
    pub(crate) from_grid: Option<String>,
}

/// What the stage knows of a model before training: its kind and shape.
#[derive(Debug, Clone)]
pub(crate) struct ModelShape {
    pub(crate) kind: ModelKind,
    /// Standard models: stacked layers (PI models: 1, one layer per sub-network).
    pub(crate) layers: usize,
    /// The config's own optimizer.
    pub(crate) optimizer: rnn_core::OptimizerConfig,
}

/// Checks every `[[selection.model]]` config like a grid entry on the full data (the study's
/// network, all rows) and that it is a GRU or LSTM kind; returns the shapes.
pub(crate) fn check(study: &Study, data_rows: usize) -> anyhow::Result<Vec<ModelShape>> {
    let Some(sel) = &study.selection else { return Ok(Vec::new()) };
    let loads = dhs_graph::Network::from_toml_str(&study.network_text)?.load_ids().len();
    sel.models
        .iter()
        .map(|m| {
            let as_entry = GridEntry {
                name: m.name.clone(),
                label: m.label.clone(),
                config: m.config.clone(),
                config_text: m.config_text.clone(),
                data: DataShare::Full,
                max_epochs: None,
            };
            let cfg = check_entry(&as_entry, study, data_rows)
                .with_context(|| "`[[selection.model]]`".to_string())?;
            let kind = cfg.model_kind();
            let layers = match kind {
                ModelKind::Gru | ModelKind::Lstm => cfg.model_layers().unwrap_or(loads + 1),
                ModelKind::PiGru | ModelKind::PiLstm => 1,
                _ => bail!(
                    "`[[selection.model]]` `{}` ({}): `model.kind` must be gru, lstm, pi_gru or \
                     pi_lstm",
                    m.name,
                    m.config.display()
                ),
            };
            Ok(ModelShape { kind, layers, optimizer: cfg.train_optimizer() })
        })
        .collect()
}

/// The unit key of one trained combination.
fn key(
    config_text: &str,
    optimizer: &rnn_core::OptimizerConfig,
    study: &Study,
    data_key: u64,
    seed: u64,
) -> u64 {
    let spec = TrainSpec {
        optimizer: Some(*optimizer),
        ..TrainSpec::new(config_text, &study.network_text, data_key, seed, &study.profile.grid)
    };
    super::code::key(Stage::Selection, &spec)
}

/// The grid entry that is this (model, optimizer): the same config text and the config's own
/// optimizer.
fn grid_twin<'s>(
    study: &'s Study,
    m: usize,
    optimizer: &rnn_core::OptimizerConfig,
    shapes: &[ModelShape],
) -> Option<(usize, &'s GridEntry)> {
    let sel = study.selection.as_ref()?;
    let text = &sel.models[m].config_text;
    if shapes[m].optimizer != *optimizer {
        return None;
    }
    study.grid.iter().enumerate().find(|(_, e)| e.config_text == *text)
}

/// One planned (model, optimizer, seed) of the selection.
pub(crate) struct SelectionJob {
    pub(crate) model: usize,
    pub(crate) optimizer: usize,
    pub(crate) seed: u64,
    pub(crate) source: Source,
}

/// Where a selection result comes from.
pub(crate) enum Source {
    /// The grid's unit of this entry (its position) and seed: not trained again.
    Grid(usize),
    /// A unit of the selection stage: its name and key.
    Unit(String, u64),
}

/// Every (model, optimizer, seed) of the study's `[selection]`, in plan order (model, then
/// optimizer, then seed); `shapes` from [`check`].
pub(crate) fn plan(study: &Study, data_key: u64, shapes: &[ModelShape]) -> Vec<SelectionJob> {
    let Some(sel) = &study.selection else { return Vec::new() };
    let mut jobs = Vec::new();
    for m in 0..sel.models.len() {
        for o in 0..sel.optimizers.len() {
            for &seed in &study.profile.selection_seeds {
                let opt = &sel.optimizers[o].optimizer;
                let source = match grid_twin(study, m, opt, shapes) {
                    Some((g, _)) => Source::Grid(g),
                    None => Source::Unit(
                        format!(
                            "selection-{}-{}-seed{seed}",
                            sel.models[m].name, sel.optimizers[o].name
                        ),
                        key(&sel.models[m].config_text, opt, study, data_key, seed),
                    ),
                };
                jobs.push(SelectionJob { model: m, optimizer: o, seed, source });
            }
        }
    }
    jobs
}

/// Stage 3a (module doc): the planned jobs this run (or shard) runs. `grid` holds the grid's
/// units of this run (or shard); a shard without the grid unit a job reuses leaves it out.
pub(crate) fn stage_selection(
    run: &mut Run,
    study: &Study,
    planned: &[SelectionJob],
    data_csv: &Path,
    grid: &[GridResult],
    shard: Option<Shard>,
) -> anyhow::Result<Vec<SelectionResult>> {
    let Some(sel) = &study.selection else { return Ok(Vec::new()) };
    let mut results = Vec::new();
    let mut jobs = Vec::new();
    for job in planned {
        let (m, o, seed) = (job.model, job.optimizer, job.seed);
        match &job.source {
            Source::Grid(g) => match grid.iter().find(|r| r.model == *g && r.seed == seed) {
                Some(r) => results.push(SelectionResult {
                    model: m,
                    optimizer: o,
                    seed,
                    summary: r.unit.summary.clone(),
                    dir: r.unit.dir.clone(),
                    from_grid: Some(study.grid[*g].name.clone()),
                }),
                None if shard.is_some() => {}
                None => bail!(
                    "`[selection]`: no grid unit of `{}` with seed {seed}",
                    study.grid[*g].name
                ),
            },
            Source::Unit(unit, k) if run.runs(unit, shard) => {
                jobs.push((m, o, seed, unit.clone(), *k));
            }
            Source::Unit(..) => {}
        }
    }
    let train: Vec<TrainJob<'_>> = jobs
        .iter()
        .map(|(m, o, seed, stage, k)| TrainJob {
            unit: stage.clone(),
            key: *k,
            name: format!("{}/{}", sel.models[*m].name, sel.optimizers[*o].name),
            config: &sel.models[*m].config,
            optimizer: Some(sel.optimizers[*o].optimizer),
            seed: *seed,
            max_epochs: None,
        })
        .collect();
    let units = train_units(run, Stage::Selection, &study.profile.grid, data_csv, &train)?;
    for ((m, o, seed, stage, _), unit) in jobs.iter().zip(units) {
        run.report(stage, &unit);
        results.push(SelectionResult {
            model: *m,
            optimizer: *o,
            seed: *seed,
            summary: unit.summary,
            dir: unit.dir,
            from_grid: None,
        });
    }
    results.sort_by_key(|r| (r.model, r.optimizer, r.seed));
    Ok(results)
}

/// Mean and std over the seeds of one (model, optimizer).
fn stat(
    results: &[SelectionResult],
    m: usize,
    o: usize,
    f: impl Fn(&GridSummary) -> f64,
) -> Option<(f64, f64)> {
    let v: Vec<f64> = results
        .iter()
        .filter(|r| r.model == m && r.optimizer == o)
        .map(|r| f(&r.summary))
        .collect();
    (!v.is_empty()).then(|| mean_std(&v))
}

/// The shape of a model as the table shows it: `3 × 18` (layers × width), or the PI model's
/// sub-network sizes, from the first result's `model.json`.
fn shape_text(results: &[SelectionResult], m: usize, shape: &ModelShape) -> String {
    let Some(r) = results.iter().find(|r| r.model == m) else { return "-".to_string() };
    let Ok(text) = std::fs::read_to_string(r.dir.join("model.json")) else {
        return "-".to_string();
    };
    let Ok(file) = pi_rnn::ModelFile::from_json_str(&text) else { return "-".to_string() };
    if file.subnets().is_empty() {
        format!("{} × {}", shape.layers, file.architecture.stacked().map_or(0, |(h, _)| h))
    } else {
        let v: Vec<String> = file.subnets().iter().map(|s| s.hidden.to_string()).collect();
        format!("[{}]", v.join(","))
    }
}

fn family(kind: ModelKind) -> &'static str {
    match kind {
        ModelKind::Gru | ModelKind::PiGru => "GRU",
        _ => "LSTM",
    }
}

/// Differences `a − b` of mean test FIT over matched pairs, with the pairs' names.
fn paired(pairs: &[(String, f64, f64)]) -> Option<String> {
    if pairs.is_empty() {
        return None;
    }
    let d: Vec<f64> = pairs.iter().map(|(_, a, b)| a - b).collect();
    let wins = d.iter().filter(|&&x| x > 0.0).count();
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let (lo, hi) =
        d.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| (l.min(x), h.max(x)));
    Some(format!(
        "ahead in {wins} of {} pairs, by {mean:+.1} points on average ({lo:+.1} to {hi:+.1})",
        d.len()
    ))
}

/// Section 3a of `results.md`.
pub(crate) fn selection_section(
    s: &mut String,
    study: &Study,
    shapes: &[ModelShape],
    results: &[SelectionResult],
) {
    let Some(sel) = &study.selection else { return };
    if results.is_empty() {
        return;
    }
    let b = &study.profile.grid;
    let seeds = &study.profile.selection_seeds;
    let _ = writeln!(s, "## 3a. Model selection: GRU against LSTM, layers and optimizers\n");
    if study.paper.is_some() {
        let _ = writeln!(
            s,
            "The paper (Section 5.1) first tests \"two families of RNN architectures, i.e., LSTM \
             and GRU, as well as different combinations of hyperparameters, i.e., amount of \
             hidden layers, of neurons and optimizers (e.g., ADAM and RMSProp)\" by FIT, R² min \
             and max, best epoch and time to the best epoch, and finds \"that GRU NNs are the \
             most suitable to identify the AROMA DHS model\"; it gives no numbers.\n"
        );
    }
    let opts: Vec<String> = sel
        .optimizers
        .iter()
        .map(|o| {
            format!("{} = `{}`", o.label, serde_json::to_string(&o.optimizer).unwrap_or_default())
        })
        .collect();
    let _ = writeln!(
        s,
        "Ours: every model below with every optimizer ({}; nothing else of its config changed), \
         on {} seed(s) {:?}, at most {} epochs{}, best validation epoch, free run on the test \
         split. A row that is a grid entry with its own optimizer is the grid's units of those \
         seeds. States n_x count both h and c of an LSTM. Mean ± std over seeds, %; time to \
         best in s on 2 cores with two trainings at a time.\n",
        opts.join(", "),
        seeds.len(),
        seeds,
        b.epochs,
        b.patience.map_or(String::new(), |n| format!(" (patience {n})")),
    );
    let _ = writeln!(
        s,
        "| model | config | layers × width / sub-network sizes | n_x | optimizer | FIT | R² min | R² max | best epoch | time to best [s] |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    let pm = |v: Option<(f64, f64)>, d: usize| {
        v.map_or("not run".to_string(), |(a, sd)| format!("{a:.d$} ± {sd:.d$}"))
    };
    for (m, model) in sel.models.iter().enumerate() {
        for (o, opt) in sel.optimizers.iter().enumerate() {
            let first = results.iter().find(|r| r.model == m && r.optimizer == o);
            let _ = writeln!(
                s,
                "| {} | `{}` | {} | {} | {}{} | {} | {} | {} | {} | {} |",
                model.label,
                shown(&model.config),
                shape_text(results, m, &shapes[m]),
                first.map_or("-".to_string(), |r| r.summary.n_x.to_string()),
                opt.label,
                first
                    .and_then(|r| r.from_grid.as_ref())
                    .map_or(String::new(), |g| format!(" (grid `{g}`)")),
                pm(stat(results, m, o, |g| g.fit), 1),
                pm(stat(results, m, o, |g| g.r2_min), 1),
                pm(stat(results, m, o, |g| g.r2_max), 1),
                pm(stat(results, m, o, |g| g.best_epoch as f64), 0),
                pm(stat(results, m, o, |g| g.time_to_best_s), 0),
            );
        }
    }
    // Verdicts from the means: GRU against LSTM on matched pairs (PI or standard, same layers,
    // same optimizer), and the optimizers on matched models.
    let fit = |m: usize, o: usize| stat(results, m, o, |g| g.fit).map(|x| x.0);
    let is_pi = |k: ModelKind| matches!(k, ModelKind::PiGru | ModelKind::PiLstm);
    let mut gru_lstm = Vec::new();
    for (g, gs) in shapes.iter().enumerate().filter(|(_, x)| family(x.kind) == "GRU") {
        for (l, ls) in shapes.iter().enumerate().filter(|(_, x)| family(x.kind) == "LSTM") {
            if is_pi(gs.kind) != is_pi(ls.kind) || gs.layers != ls.layers {
                continue;
            }
            for o in 0..sel.optimizers.len() {
                if let (Some(a), Some(b)) = (fit(g, o), fit(l, o)) {
                    gru_lstm.push((
                        format!("{}/{}", sel.models[g].name, sel.optimizers[o].name),
                        a,
                        b,
                    ));
                }
            }
        }
    }
    let best_of = |fam: &str| {
        (0..sel.models.len())
            .filter(|&m| family(shapes[m].kind) == fam)
            .flat_map(|m| (0..sel.optimizers.len()).map(move |o| (m, o)))
            .filter_map(|(m, o)| fit(m, o).map(|f| (m, o, f)))
            .max_by(|a, b| a.2.total_cmp(&b.2))
    };
    let describe = |(m, o, f): (usize, usize, f64)| {
        format!("{} with {} ({f:.1} %)", sel.models[m].label, sel.optimizers[o].label)
    };
    let mut verdict = String::new();
    if let (Some(g), Some(l)) = (best_of("GRU"), best_of("LSTM")) {
        let _ = write!(
            verdict,
            "Best GRU: {}; best LSTM: {}; {}.",
            describe(g),
            describe(l),
            if g.2 > l.2 {
                format!("the GRUs win by {:.1} points", g.2 - l.2)
            } else {
                format!("the LSTMs win by {:.1} points, unlike the paper", l.2 - g.2)
            }
        );
    }
    if let Some(p) = paired(&gru_lstm) {
        let _ =
            write!(verdict, " GRU against LSTM of the same layout and optimizer: the GRU is {p}.");
    }
    for (o, opt) in sel.optimizers.iter().enumerate().skip(1) {
        let pairs: Vec<(String, f64, f64)> = (0..sel.models.len())
            .filter_map(|m| Some((sel.models[m].name.clone(), fit(m, 0)?, fit(m, o)?)))
            .collect();
        if let Some(p) = paired(&pairs) {
            let _ = write!(
                verdict,
                " {} against {} on the same model: {} is {p}.",
                sel.optimizers[0].label, opt.label, sel.optimizers[0].label
            );
        }
    }
    // The best standard model against the best PI model: whether the wiring or the layout of
    // the standard model makes the difference the grid shows.
    let best_where = |pi: bool| {
        (0..sel.models.len())
            .filter(|&m| is_pi(shapes[m].kind) == pi)
            .flat_map(|m| (0..sel.optimizers.len()).map(move |o| (m, o)))
            .filter_map(|(m, o)| fit(m, o).map(|f| (m, o, f)))
            .max_by(|a, b| a.2.total_cmp(&b.2))
    };
    if let (Some(st), Some(pi)) = (best_where(false), best_where(true)) {
        let worst_std = (0..sel.models.len())
            .filter(|&m| {
                !is_pi(shapes[m].kind) && family(shapes[m].kind) == family(shapes[pi.0].kind)
            })
            .flat_map(|m| (0..sel.optimizers.len()).map(move |o| (m, o)))
            .filter_map(|(m, o)| fit(m, o).map(|f| (m, o, f)))
            .min_by(|a, b| a.2.total_cmp(&b.2));
        let _ = write!(
            verdict,
            " The best standard model, {}, is {} the best PI model, {}{}.",
            describe(st),
            if st.2 >= pi.2 {
                format!("{:.1} points above", st.2 - pi.2)
            } else {
                format!("{:.1} points below", pi.2 - st.2)
            },
            describe(pi),
            match worst_std {
                Some(w) if st.2 - w.2 > 10.0 => format!(
                    "; the standard {} ranges from {:.1} to {:.1} % with its layout alone, so a \
                     PI-against-standard comparison at equal states depends on the standard \
                     model's layers as much as on the wiring",
                    family(shapes[pi.0].kind),
                    w.2,
                    st.2
                ),
                _ => String::new(),
            }
        );
    }
    let _ = writeln!(
        s,
        "\n{verdict}{}\n",
        if study.profile.name == "quick" {
            " The quick profile trains far fewer epochs and one seed; the ranking can change at \
             the full budget."
        } else {
            ""
        }
    );
}
