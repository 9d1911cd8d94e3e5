//! Stage 3 of `reproduce-paper`: the identification grid (paper Section 5.1 "Identification
//! results", Tables 2-4).
//!
//! The grid's entries come from the study (`configs/reproduce/aroma.toml`). Every (entry,
//! seed) pair is one unit of the artefact store, keyed by the entry name, its config text, the
//! network text, the data set's key, the seed and the profile's epoch budget. Units run in parallel
//! with rayon (one single-threaded trainer per unit, the faster choice on 2 cores, see
//! `rnn-core`; [`train_units`], which the selection and fidelity stages use too). `--shard i/n`
//! takes its share of them by their position in the study's plan (`super::plan`).

use std::path::Path;

use super::Run;
use super::code::{Stage, key, text_hash};
use super::study::{DataShare, GridEntry, Study};
use super::summary::{GridSummary, OutputFit};
use crate::train::{TrainFile, prepare, read_config, train_one};
use anyhow::{Context, bail};
use serde::Serialize;
use study_runner::{Progress, Shard, Unit, execute};

/// The training budget of a profile.
#[derive(Debug, Clone)]
pub(crate) struct GridBudget {
    pub(crate) seeds: Vec<u64>,
    pub(crate) epochs: usize,
    pub(crate) patience: Option<usize>,
}

/// The part of a budget a training unit's key holds.
#[derive(Serialize)]
pub(crate) struct Epochs {
    pub(crate) epochs: usize,
    pub(crate) patience: Option<usize>,
}

impl GridBudget {
    /// The epochs and patience of this budget (a unit's seed is keyed on its own).
    pub(crate) fn epochs(&self) -> Epochs {
        Epochs { epochs: self.epochs, patience: self.patience }
    }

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

/// The inputs of one training unit (grid, selection, physics-informed loss, plant fidelity):
/// content hashes of the texts it reads, the upstream data unit's key, seed and budget.
#[derive(Serialize)]
pub(crate) struct TrainSpec {
    /// The grid entry trained (grid and fidelity units).
    pub(crate) entry: Option<String>,
    /// Hash of the train config text.
    pub(crate) config: String,
    /// The optimizer instead of the config's (selection units).
    pub(crate) optimizer: Option<rnn_core::OptimizerConfig>,
    /// Hash of the study's network text (the model's wiring).
    pub(crate) network: String,
    /// Hash of the network text the data was simulated on, when it is another (fidelity).
    pub(crate) plant_network: Option<String>,
    /// Key of the data unit trained on, 16 hex digits.
    pub(crate) data: String,
    pub(crate) seed: u64,
    pub(crate) budget: Epochs,
    /// The grid unit this one is compared with (physics units), its directory name.
    pub(crate) baseline: Option<String>,
}

impl TrainSpec {
    /// The spec of config `config_text` trained on the data unit `data_key` of the study's
    /// network.
    pub(crate) fn new(
        config_text: &str,
        network_text: &str,
        data_key: u64,
        seed: u64,
        budget: &GridBudget,
    ) -> TrainSpec {
        TrainSpec {
            entry: None,
            config: text_hash(config_text),
            optimizer: None,
            network: text_hash(network_text),
            plant_network: None,
            data: format!("{data_key:016x}"),
            seed,
            budget: budget.epochs(),
            baseline: None,
        }
    }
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
    let spec = TrainSpec {
        entry: Some(name.to_string()),
        ..TrainSpec::new(config_text, network_text, data_key, seed, budget)
    };
    key(Stage::Grid, &spec)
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

/// Trains (or finds done) every job of `stage` in parallel (one single-threaded trainer per
/// unit), on the data set `data_csv` with the budget `budget`, behind one progress bar;
/// returns the units in job order.
pub(crate) fn train_units(
    run: &Run,
    stage: Stage,
    budget: &GridBudget,
    data_csv: &Path,
    jobs: &[TrainJob<'_>],
) -> anyhow::Result<Vec<Unit<GridSummary>>> {
    let total: usize = jobs.iter().map(|j| budget.capped(j.max_epochs).epochs).sum();
    let bar = Progress::new(stage.name(), total as u64, "epochs");
    let fp = run.fingerprint(stage);
    execute(jobs, |job| {
        let seed = job.seed;
        let budget = &budget.capped(job.max_epochs);
        let unit = run.store.run(&job.unit, job.key, fp, |dir| {
            let on_epoch = |_seed: u64, r: &rnn_core::EpochRecord| {
                bar.inc(1);
                if r.epoch.is_multiple_of(10) {
                    bar.message(format!("{} seed {seed}: val FIT {:.1} %", job.name, r.val_fit));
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
}

/// One planned unit of a training stage: which model (index in its stage's list) and seed,
/// its unit name and key.
#[derive(Clone, Debug)]
pub(crate) struct Planned {
    pub(crate) model: usize,
    pub(crate) seed: u64,
    pub(crate) unit: String,
    pub(crate) key: u64,
}

impl Planned {
    /// The unit's directory name, `<unit>-<key>`.
    pub(crate) fn dir_name(&self) -> String {
        format!("{}-{:016x}", self.unit, self.key)
    }
}

/// Every unit of the grid, entry by entry then seed by seed (the plan's order).
pub(crate) fn plan(study: &Study, data_key: u64) -> Vec<Planned> {
    let budget = &study.profile.grid;
    let mut units = Vec::new();
    for (m, entry) in study.grid.iter().enumerate() {
        for &seed in &budget.seeds {
            units.push(Planned {
                model: m,
                seed,
                unit: format!("grid-{}-seed{seed}", entry.name),
                key: grid_key(
                    &entry.name,
                    &entry.config_text,
                    &study.network_text,
                    data_key,
                    seed,
                    &entry.budget(budget),
                ),
            });
        }
    }
    units
}

/// The planned grid unit of entry `m` and `seed`.
pub(crate) fn planned(grid: &[Planned], m: usize, seed: u64) -> Option<&Planned> {
    grid.iter().find(|p| p.model == m && p.seed == seed)
}

/// Trains every unit of the grid that this run (or shard) runs and that is not yet done.
pub(crate) fn run_grid(
    run: &Run,
    study: &Study,
    planned: &[Planned],
    data_csv: &Path,
    shard: Option<Shard>,
) -> anyhow::Result<Vec<GridResult>> {
    let picked: Vec<&Planned> = planned.iter().filter(|p| run.runs(&p.unit, shard)).collect();
    let jobs = grid_train_jobs(study, &picked);
    let units = train_units(run, Stage::Grid, &study.profile.grid, data_csv, &jobs)?;
    Ok(picked
        .into_iter()
        .zip(units)
        .map(|(p, unit)| GridResult { model: p.model, seed: p.seed, unit })
        .collect())
}

/// The training jobs of planned units of grid entries: the grid's and the fidelity stage's
/// (same configs and seeds, other data).
pub(crate) fn grid_train_jobs<'a>(study: &'a Study, picked: &[&Planned]) -> Vec<TrainJob<'a>> {
    picked
        .iter()
        .map(|p| {
            let entry = &study.grid[p.model];
            TrainJob {
                unit: p.unit.clone(),
                key: p.key,
                name: entry.name.clone(),
                config: &entry.config,
                optimizer: None,
                seed: p.seed,
                max_epochs: entry.max_epochs,
            }
        })
        .collect()
}
