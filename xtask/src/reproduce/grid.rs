//! Stage 3 of `reproduce-paper`: the identification grid (paper `sec:results`, tables
//! `table:fit54neuroni`, `table:fit90neuroni`, `table:piccolodataset`).
//!
//! Every (training config, seed) pair is one unit of the artefact store, keyed by the config
//! text, the data set's key, the seed and the profile's epoch budget. Units run in parallel
//! with rayon (one single-threaded trainer per unit, the faster choice on 2 cores, see
//! `rnn-core`). `--shard i/n` keeps the units whose position in the grid is `i` modulo `n`.

use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde_json::json;

use super::store::{KeyHasher, Unit, run_unit};
use crate::train::{prepare, read_config, train_one};

/// One model of the grid: a config of `configs/train/` and what the paper reports for it.
pub(crate) struct GridModel {
    /// Config file stem, e.g. `pi_gru_54`.
    pub(crate) name: &'static str,
    /// Row label as in the paper's tables.
    pub(crate) label: &'static str,
    /// The paper's FIT, R² min, R² max (mean, std), %.
    pub(crate) paper: [(f64, f64); 3],
    /// State sizes as the paper writes them.
    pub(crate) sizes: &'static str,
}

/// The paper's identification experiments (tables fit54neuroni, fit90neuroni, piccolodataset).
pub(crate) const GRID: [GridModel; 9] = [
    GridModel {
        name: "gru_54",
        label: "GRU 54 (full data)",
        paper: [(51.0, 2.5), (30.3, 5.2), (96.5, 0.9)],
        sizes: "[9,9,9,9,9,9]",
    },
    GridModel {
        name: "pi_gru_54",
        label: "PI-GRU 54 (full data)",
        paper: [(83.4, 0.1), (87.9, 0.3), (99.3, 0.1)],
        sizes: "[6,6,6,8,12,16]",
    },
    GridModel {
        name: "gru_90",
        label: "GRU 90 (full data)",
        paper: [(60.4, 6.1), (42.2, 13.9), (97.5, 0.5)],
        sizes: "[15,15,15,15,15,15]",
    },
    GridModel {
        name: "pi_gru_90",
        label: "PI-GRU 90 (full data)",
        paper: [(83.7, 0.1), (87.1, 0.5), (99.4, 0.1)],
        sizes: "[9,9,9,16,20,27]",
    },
    GridModel {
        name: "gru_30",
        label: "GRU 30 (full data)",
        paper: [(43.1, 0.9), (11.8, 3.2), (92.2, 1.3)],
        sizes: "[5,5,5,5,5,5]",
    },
    GridModel {
        name: "pi_gru_30",
        label: "PI-GRU 30 (full data)",
        paper: [(82.3, 0.2), (85.9, 1.6), (98.7, 0.2)],
        sizes: "[4,4,4,5,6,7]",
    },
    // The paper's own distribution of the 30 states, kept for the comparison: on our plant it
    // leaves loads 1-3 one state short (configs/train/pi_gru_30.toml, docs/training.md).
    GridModel {
        name: "pi_gru_30_paper",
        label: "PI-GRU 30, paper's sizes (full data)",
        paper: [(82.3, 0.2), (85.9, 1.6), (98.7, 0.2)],
        sizes: "[3,3,3,4,8,9]",
    },
    GridModel {
        name: "gru_54_half",
        label: "GRU 54 (half data)",
        paper: [(47.2, 1.4), (10.7, 2.4), (95.4, 1.3)],
        sizes: "[9,9,9,9,9,9]",
    },
    GridModel {
        name: "pi_gru_54_half",
        label: "PI-GRU 54 (half data)",
        paper: [(82.3, 0.4), (85.3, 1.9), (99.2, 0.1)],
        sizes: "[6,6,6,8,12,16]",
    },
];

/// A deterministic share of the grid: units whose index is `index` modulo `count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Shard {
    pub(crate) index: usize,
    pub(crate) count: usize,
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
pub(crate) struct GridBudget {
    pub(crate) seeds: Vec<u64>,
    pub(crate) epochs: usize,
    pub(crate) patience: Option<usize>,
}

/// One trained unit of the grid.
pub(crate) struct GridResult {
    pub(crate) model: usize,
    pub(crate) seed: u64,
    pub(crate) unit: Unit,
}

/// Trains every unit of the grid (or of the shard) that is not yet done.
pub(crate) fn run_grid(
    out: &Path,
    force: bool,
    data_key: u64,
    data_csv: &Path,
    budget: &GridBudget,
    shard: Option<Shard>,
) -> anyhow::Result<Vec<GridResult>> {
    let jobs: Vec<(usize, u64)> = (0..GRID.len())
        .flat_map(|m| budget.seeds.iter().map(move |&s| (m, s)))
        .enumerate()
        .filter(|(idx, _)| shard.is_none_or(|sh| idx % sh.count == sh.index))
        .map(|(_, job)| job)
        .collect();
    let total_epochs = (jobs.len() * budget.epochs) as u64;
    let bar = ProgressBar::new(total_epochs);
    bar.set_style(
        ProgressStyle::with_template(
            "[grid] {bar:30} {pos}/{len} epochs, {elapsed} elapsed, eta {eta} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let results: Vec<anyhow::Result<GridResult>> = jobs
        .par_iter()
        .map(|&(m, seed)| {
            let model = &GRID[m];
            let config_path = PathBuf::from(format!("configs/train/{}.toml", model.name));
            let config_text = crate::fsutil::read_text(&config_path)?;
            let network_text = crate::fsutil::read_text(Path::new(super::NETWORK_PATH))?;
            let key = KeyHasher::new("grid/1")
                .str(model.name)
                .str(&config_text)
                .str(&network_text)
                .str(&format!("{data_key:016x}"))
                .str(&seed.to_string())
                .str(&budget.epochs.to_string())
                .str(&format!("{:?}", budget.patience))
                .finish();
            let unit =
                run_unit(out, &format!("grid-{}-seed{seed}", model.name), key, force, |dir| {
                    let mut cfg = read_config(&config_path)?;
                    cfg.train.epochs = budget.epochs;
                    cfg.train.patience = budget.patience;
                    cfg.train.validate()?;
                    let prep = prepare(&config_path, &cfg, data_csv, seed)?;
                    let on_epoch = |_seed: u64, r: &rnn_core::EpochRecord| {
                        bar.inc(1);
                        if r.epoch.is_multiple_of(10) {
                            bar.set_message(format!(
                                "{} seed {seed}: val FIT {:.1} %",
                                model.name, r.val_fit
                            ));
                        }
                    };
                    let res = train_one(&prep, &cfg.train, seed, dir, &on_epoch)?;
                    // Epochs cut by early stopping still count as done on the bar.
                    bar.inc((budget.epochs - res.report.history.len().min(budget.epochs)) as u64);
                    let best = res.report.best_epoch;
                    let time_to_best: f64 =
                        res.report.history.iter().take(best).map(|r| r.wall_s).sum();
                    let n_x =
                        rnn_core::SequenceModel::dims(&pi_rnn::Model::new(&prep.file, 0)?).n_x;
                    let (n_u, n_y) = (prep.file.inputs.len(), prep.file.outputs.len());
                    Ok(json!({
                        "model": model.name,
                        "config": config_path.display().to_string(),
                        "seed": seed,
                        "fit": res.test.fit_mean,
                        "r2_min": res.test.r2_min,
                        "r2_max": res.test.r2_max,
                        "per_output": res.test.per_output,
                        "best_epoch": best,
                        "epochs_run": res.report.history.len(),
                        "best_val_fit": res.report.best_val_fit,
                        "time_to_best_s": time_to_best,
                        "train_s": res.wall_s,
                        "n_x": n_x,
                        "n_v": n_x + n_u + n_y,
                        "split": prep.split,
                    }))
                })?;
            if unit.cached {
                bar.inc(budget.epochs as u64);
            }
            Ok(GridResult { model: m, seed, unit })
        })
        .collect();
    bar.finish_and_clear();
    results.into_iter().collect()
}
