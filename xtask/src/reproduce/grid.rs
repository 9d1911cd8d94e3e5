//! Stage 3 of `reproduce-paper`: the identification grid (paper Section 5.1 "Identification
//! results", Tables 2-4).
//!
//! The grid's entries come from the study (`configs/reproduce/aroma.toml`). Every (entry,
//! seed) pair is one unit of the artefact store, keyed by the entry name, its config text, the
//! network text, the data set's key, the seed and the profile's epoch budget. Units run in parallel
//! with rayon (one single-threaded trainer per unit, the faster choice on 2 cores, see
//! `rnn-core`; [`train_units`], which the selection and fidelity stages use too). `--shard i/n`
//! keeps the units whose position in the grid is `i` modulo `n`.

use std::path::Path;

use super::store::{Unit, run_unit};
use super::study::{DataShare, GridEntry, Study};
use super::summary::{GridSummary, OutputFit};
use crate::hash::KeyHasher;
use crate::train::{TrainFile, prepare, read_config, train_one};
use anyhow::{Context, bail};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;

/// A deterministic share of the grid: units whose index is `index` modulo `count`
/// (`--shard index/count`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// This share, `0 <= index < count`.
    pub index: usize,
    /// Number of shares.
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;

    fn from_str(s: &str) -> Result<Shard, String> {
        let (i, n) = s.split_once('/').ok_or_else(|| format!("`{s}`: expected i/n, e.g. 0/4"))?;
        let index: usize = i.trim().parse().map_err(|_| format!("`{s}`: i is not a number"))?;
        let count: usize = n.trim().parse().map_err(|_| format!("`{s}`: n is not a number"))?;
        if count == 0 || index >= count {
            return Err(format!("`{s}`: need 0 <= i < n"));
        }
        Ok(Shard { index, count })
    }
}

/// The training budget of a profile.
#[derive(Debug, Clone)]
pub(crate) struct GridBudget {
    pub(crate) seeds: Vec<u64>,
    pub(crate) epochs: usize,
    pub(crate) patience: Option<usize>,
}

impl GridBudget {
    /// This budget with at most `max_epochs` epochs (a grid entry's `max_epochs`).
    pub(crate) fn capped(&self, max_epochs: Option<usize>) -> GridBudget {
        let epochs = max_epochs.map_or(self.epochs, |m| m.min(self.epochs));
        GridBudget { epochs, ..self.clone() }
    }
}

/// One trained unit of the grid.
pub(crate) struct GridResult {
    /// Position of its entry in the study's grid.
    pub(crate) model: usize,
    pub(crate) seed: u64,
    pub(crate) unit: Unit<GridSummary>,
}

/// The first seed's unit of grid model `m`.
pub(crate) fn first_seed(grid: &[GridResult], m: usize) -> Option<&GridResult> {
    grid.iter().filter(|r| r.model == m).min_by_key(|r| r.seed)
}

/// The key of one grid unit: the entry name, its config text, the network text, the data
/// set's key, the seed and the epoch budget. Pinned by a test: the cached units of earlier
/// runs stay valid as long as these inputs do not change.
pub(crate) fn grid_key(
    name: &str,
    config_text: &str,
    network_text: &str,
    data_key: u64,
    seed: u64,
    budget: &GridBudget,
) -> u64 {
    KeyHasher::new("grid/1")
        .str(name)
        .str(config_text)
        .str(network_text)
        .str(&format!("{data_key:016x}"))
        .str(&seed.to_string())
        .str(&budget.epochs.to_string())
        .str(&format!("{:?}", budget.patience))
        .finish()
}

/// Checks a grid entry's train config against the study: it trains on the study's network
/// (same text, which the unit key covers) and on the data share the study states.
pub(crate) fn check_entry(
    entry: &GridEntry,
    study: &Study,
    data_rows: usize,
) -> anyhow::Result<TrainFile> {
    let ctx = || format!("grid entry `{}` ({})", entry.name, entry.config.display());
    let cfg = read_config(&entry.config).with_context(ctx)?;
    let net_path = entry.config.parent().unwrap_or(Path::new(".")).join(cfg.network_path());
    let net_text = crate::fsutil::read_text(&net_path).with_context(ctx)?;
    if net_text != study.network_text {
        bail!(
            "{}: its network {} is not the study's {}",
            ctx(),
            net_path.display(),
            study.network_path.display()
        );
    }
    let samples = cfg.split_samples();
    let ok = match entry.data {
        DataShare::Full => samples.is_none_or(|n| n == data_rows),
        DataShare::Half => samples == Some(data_rows / 2),
    };
    if !ok {
        bail!(
            "{}: `data = \"{}\"` needs `split.samples` = {}, the config has {:?}",
            ctx(),
            if entry.data == DataShare::Full { "full" } else { "half" },
            if entry.data == DataShare::Full { data_rows } else { data_rows / 2 },
            samples
        );
    }
    Ok(cfg)
}

/// Trains the config at `config_path` (its optimizer replaced by `optimizer` when given) with
/// the profile's epochs and patience on seed `seed` into `dir` (`model.json`,
/// `model.safetensors`, `history.csv`) and evaluates it in free run on the test split. Returns
/// the unit summary (named `name`) and the epochs run.
#[allow(clippy::too_many_arguments)]
pub(crate) fn train_summary(
    name: &str,
    config_path: &Path,
    optimizer: Option<rnn_core::OptimizerConfig>,
    budget: &GridBudget,
    data_csv: &Path,
    seed: u64,
    dir: &Path,
    on_epoch: &(dyn Fn(u64, &rnn_core::EpochRecord) + Sync),
) -> anyhow::Result<(GridSummary, usize)> {
    let mut cfg = read_config(config_path)?;
    cfg.train.epochs = budget.epochs;
    cfg.train.patience = budget.patience;
    if let Some(opt) = optimizer {
        cfg.train.optimizer = opt;
    }
    cfg.train.validate()?;
    let prep = prepare(config_path, &cfg, data_csv, seed)?;
    let res = train_one(&prep, seed, dir, on_epoch)?;
    let best = res.report.best_epoch;
    let time_to_best: f64 = res.report.history.iter().take(best).map(|r| r.wall_s).sum();
    let n_x = rnn_core::SequenceModel::dims(&pi_rnn::Model::new(&prep.file, 0)?).n_x;
    let (n_u, n_y) = (prep.file.inputs.len(), prep.file.outputs.len());
    let summary = GridSummary {
        model: name.to_string(),
        config: config_path.display().to_string(),
        seed,
        fit: res.test.fit_mean,
        r2_min: res.test.r2_min,
        r2_max: res.test.r2_max,
        per_output: res
            .test
            .per_output
            .iter()
            .map(|(k, m)| (k.clone(), OutputFit { fit: m.fit, r2: m.r2 }))
            .collect(),
        best_epoch: best,
        epochs_run: res.report.history.len(),
        best_val_fit: res.report.best_val_fit,
        time_to_best_s: time_to_best,
        train_s: res.wall_s,
        n_x,
        n_v: n_x + n_u + n_y,
        split: prep.split.clone(),
    };
    Ok((summary, res.report.history.len()))
}

/// One training unit of the artefact store: the config (optionally with another optimizer)
/// trained with the profile's budget on seed `seed` by [`train_summary`].
pub(crate) struct TrainJob<'a> {
    /// Unit name, e.g. `grid-gru_54-seed1`.
    pub(crate) unit: String,
    pub(crate) key: u64,
    /// The summary's model name (and the progress bar's).
    pub(crate) name: String,
    pub(crate) config: &'a Path,
    pub(crate) optimizer: Option<rnn_core::OptimizerConfig>,
    pub(crate) seed: u64,
    /// At most this many epochs, below the stage's budget (a grid entry's `max_epochs`).
    pub(crate) max_epochs: Option<usize>,
}

/// Trains (or finds done) every job in parallel with rayon (one single-threaded trainer per
/// unit), on the data set `data_csv` with the budget `budget`, behind one progress bar named
/// `stage`; returns the units in job order.
pub(crate) fn train_units(
    out: &Path,
    force: bool,
    stage: &str,
    budget: &GridBudget,
    data_csv: &Path,
    jobs: &[TrainJob<'_>],
) -> anyhow::Result<Vec<Unit<GridSummary>>> {
    let total: usize = jobs.iter().map(|j| budget.capped(j.max_epochs).epochs).sum();
    let bar = ProgressBar::new(total as u64);
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "[{stage}] {{bar:30}} {{pos}}/{{len}} epochs, {{elapsed}} elapsed, eta {{eta}} {{msg}}"
        ))
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let units: Vec<anyhow::Result<Unit<GridSummary>>> = jobs
        .par_iter()
        .map(|job| {
            let seed = job.seed;
            let budget = &budget.capped(job.max_epochs);
            let unit = run_unit(out, &job.unit, job.key, force, |dir| {
                let on_epoch = |_seed: u64, r: &rnn_core::EpochRecord| {
                    bar.inc(1);
                    if r.epoch.is_multiple_of(10) {
                        bar.set_message(format!(
                            "{} seed {seed}: val FIT {:.1} %",
                            job.name, r.val_fit
                        ));
                    }
                };
                let (summary, epochs_run) = train_summary(
                    &job.name,
                    job.config,
                    job.optimizer,
                    budget,
                    data_csv,
                    seed,
                    dir,
                    &on_epoch,
                )?;
                // Epochs cut by early stopping still count as done on the bar.
                bar.inc((budget.epochs - epochs_run.min(budget.epochs)) as u64);
                Ok(summary)
            })?;
            if unit.cached {
                bar.inc(budget.epochs as u64);
            }
            Ok(unit)
        })
        .collect();
    bar.finish_and_clear();
    units.into_iter().collect()
}

/// Trains every unit of the grid (or of the shard) that is not yet done.
pub(crate) fn run_grid(
    out: &Path,
    force: bool,
    study: &Study,
    data_key: u64,
    data_csv: &Path,
    data_rows: usize,
    shard: Option<Shard>,
) -> anyhow::Result<Vec<GridResult>> {
    let budget = &study.profile.grid;
    for entry in &study.grid {
        check_entry(entry, study, data_rows)?;
    }
    let picked: Vec<(usize, u64)> = (0..study.grid.len())
        .flat_map(|m| budget.seeds.iter().map(move |&s| (m, s)))
        .enumerate()
        .filter(|(idx, _)| shard.is_none_or(|sh| idx % sh.count == sh.index))
        .map(|(_, job)| job)
        .collect();
    let jobs: Vec<TrainJob<'_>> = picked
        .iter()
        .map(|&(m, seed)| {
            let entry = &study.grid[m];
            TrainJob {
                unit: format!("grid-{}-seed{seed}", entry.name),
                key: grid_key(
                    &entry.name,
                    &entry.config_text,
                    &study.network_text,
                    data_key,
                    seed,
                    &entry.budget(budget),
                ),
                name: entry.name.clone(),
                config: &entry.config,
                optimizer: None,
                seed,
                max_epochs: entry.max_epochs,
            }
        })
        .collect();
    let units = train_units(out, force, "grid", budget, data_csv, &jobs)?;
    Ok(picked
        .into_iter()
        .zip(units)
        .map(|((model, seed), unit)| GridResult { model, seed, unit })
        .collect())
}
