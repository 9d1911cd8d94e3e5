//! `cargo xtask train`: trains a PI-GRU/PI-LSTM or a standard GRU/LSTM (CONTRACT §3, §5).
//!
//! The config (`configs/train/*.toml`) names the network (path relative to the config file),
//! the model, the contiguous train/validation/test split and the trainer settings. Each seed
//! K seeds both the initialisation and the trainer's window draws (`train.seed` is replaced
//! by K). Several seeds run in parallel with rayon (one single-threaded trainer per seed).
//! The model of the best validation epoch is written to `DIR` (one seed) or `DIR/seed_K`
//! (several): `model.safetensors`, `model.json` (CONTRACT §5 plus `split`, `washout`,
//! `best_epoch`, `test`), `history.csv`, each atomically.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use pi_rnn::{Metrics, Model, ModelConfig, Split, SplitConfig, Table};
use rayon::prelude::*;
use rnn_core::{EpochRecord, ModelFile, SeqData, TrainConfig, TrainReport};
use serde::Deserialize;

use crate::csvio;

/// Options of `cargo xtask train`.
#[derive(clap::Args)]
pub(crate) struct TrainArgs {
    /// Training config (TOML, `configs/train/*.toml`).
    #[arg(long)]
    pub(crate) config: PathBuf,
    /// Identification data set (CSV of CONTRACT §4).
    #[arg(long)]
    pub(crate) data: PathBuf,
    /// Output directory.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// First seed.
    #[arg(long, default_value_t = 1)]
    pub(crate) seed: u64,
    /// Number of seeds (seed, seed + 1, ...), trained in parallel.
    #[arg(long, default_value_t = 1)]
    pub(crate) seeds: u64,
    /// Override of `train.epochs` (for bounded runs).
    #[arg(long)]
    pub(crate) epochs: Option<usize>,
    /// Print a progress line every this many epochs (0: never).
    #[arg(long, default_value_t = 10)]
    pub(crate) log_every: usize,
}

/// A training config file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct TrainFile {
    /// Network description, relative to the config file.
    network: PathBuf,
    model: ModelConfig,
    split: SplitConfig,
    pub(crate) train: TrainConfig,
}

impl TrainFile {
    /// The network path as written (relative to the config file).
    pub(crate) fn network_path(&self) -> &Path {
        &self.network
    }

    /// `split.samples`: the first rows the split uses (all rows if `None`).
    pub(crate) fn split_samples(&self) -> Option<usize> {
        self.split.samples
    }
}

/// Reads a numeric CSV into a [`Table`]; errors name the file, row and column.
pub(crate) fn read_table(path: &Path) -> anyhow::Result<Table> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    let ctx = || format!("{}", path.display());
    let mut reader = csv::ReaderBuilder::new().trim(csv::Trim::All).from_reader(text.as_bytes());
    let columns: Vec<String> =
        reader.headers().with_context(ctx)?.iter().map(str::to_string).collect();
    let mut data = Vec::new();
    for (row, record) in reader.records().enumerate() {
        let row = row + 1;
        let record = record.with_context(|| format!("{}: row {row}", path.display()))?;
        if record.len() != columns.len() {
            bail!(
                "{}: row {row}: {} fields, header has {}",
                path.display(),
                record.len(),
                columns.len()
            );
        }
        for (field, name) in record.iter().zip(&columns) {
            let v: f64 = field.parse().ok().filter(|v: &f64| v.is_finite()).with_context(|| {
                format!(
                    "{}: row {row}: column `{name}`: `{field}` is not a finite number",
                    path.display()
                )
            })?;
            data.push(v);
        }
    }
    if data.is_empty() {
        bail!("{}: no data rows", path.display());
    }
    Table::new(columns, data).with_context(ctx)
}

/// Sample time from the `time_s` column (300 s without one).
pub(crate) fn tau_s(table: &Table) -> f64 {
    match table.signal("time_s", 0..table.n_rows().min(2)) {
        Ok(t) if t.len() == 2 && t[1] > t[0] => t[1] - t[0],
        _ => 300.0,
    }
}

pub(crate) fn read_config(path: &Path) -> anyhow::Result<TrainFile> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    let cfg: TrainFile = csvio::parse_toml(path, &text)?;
    cfg.model.validate().with_context(|| format!("{}: [model]", path.display()))?;
    cfg.train.validate().with_context(|| format!("{}: [train]", path.display()))?;
    Ok(cfg)
}

/// A model description with its normalisation and the normalised data of the three splits.
pub(crate) struct Prepared {
    pub(crate) file: ModelFile,
    pub(crate) split: Split,
    io: [(Vec<f64>, Vec<f64>); 3],
}

/// One trained seed.
pub(crate) struct RunResult {
    pub(crate) seed: u64,
    pub(crate) report: TrainReport,
    pub(crate) test: Metrics,
    pub(crate) wall_s: f64,
    pub(crate) dir: PathBuf,
}

/// `model.json` text with the extra fields of a trained model.
pub(crate) fn model_json(
    file: &ModelFile,
    split: &Split,
    washout: usize,
    report: Option<&TrainReport>,
    test: Option<&Metrics>,
) -> anyhow::Result<String> {
    file.validate()?;
    let mut v = serde_json::to_value(file)?;
    let obj = v.as_object_mut().context("model.json is an object")?;
    obj.insert("split".into(), serde_json::to_value(split)?);
    obj.insert("washout".into(), washout.into());
    if let Some(r) = report {
        obj.insert("best_epoch".into(), r.best_epoch.into());
        obj.insert("best_val_fit".into(), serde_json::to_value(r.best_val_fit)?);
        obj.insert("epochs_run".into(), r.history.len().into());
    }
    if let Some(m) = test {
        obj.insert("test".into(), serde_json::to_value(m)?);
    }
    Ok(serde_json::to_string_pretty(&v)? + "\n")
}

/// Trains one seed and writes `model.safetensors`, `model.json` and `history.csv` into `dir`.
pub(crate) fn train_one(
    prep: &Prepared,
    cfg: &TrainConfig,
    seed: u64,
    dir: &Path,
    on_epoch: &(dyn Fn(u64, &EpochRecord) + Sync),
) -> anyhow::Result<RunResult> {
    let mut file = prep.file.clone();
    file.seed = seed;
    let mut model = Model::new(&file, seed)?;
    let cfg = TrainConfig { seed, ..cfg.clone() };
    let [tr, va, te] = &prep.io;
    let (n_u, n_y) = (file.inputs.len(), file.outputs.len());
    let train = SeqData::new("train", &tr.0, &tr.1, n_u, n_y)?;
    let val = SeqData::new("val", &va.0, &va.1, n_u, n_y)?;
    let start = Instant::now();
    let report = rnn_core::train(&mut model, &train, &val, &cfg, &mut |r| on_epoch(seed, r))?;
    let wall_s = start.elapsed().as_secs_f64();
    let (test, _) = pi_rnn::free_run_metrics(&model, &file.outputs, &te.0, &te.1, cfg.washout)?;
    csvio::write_atomic(&dir.join("model.safetensors"), &model.to_safetensors_bytes()?)?;
    let json = model_json(&file, &prep.split, cfg.washout, Some(&report), Some(&test))?;
    csvio::write_atomic(&dir.join("model.json"), json.as_bytes())?;
    csvio::write_atomic(&dir.join("history.csv"), report.history_csv().as_bytes())?;
    Ok(RunResult { seed, report, test, wall_s, dir: dir.to_path_buf() })
}

/// Reads the network and the data of a training config, checks that they match, splits the
/// data and computes the normalisation on the training split.
pub(crate) fn prepare(
    config_path: &Path,
    cfg: &TrainFile,
    data_path: &Path,
    seed: u64,
) -> anyhow::Result<Prepared> {
    let net_path = config_path.parent().unwrap_or(Path::new(".")).join(&cfg.network);
    let network = csvio::read_network(&net_path)?;
    let reduced = dhs_graph::reduce(&network);
    let table = read_table(data_path)?;
    let data_ctx = || format!("{}", data_path.display());
    pi_rnn::check_loads(&network, table.columns())
        .with_context(|| format!("{} vs {}", net_path.display(), data_path.display()))?;
    let split = cfg
        .split
        .split(table.n_rows(), cfg.train.window_len.max(cfg.train.washout))
        .with_context(|| format!("{}: [split]", config_path.display()))?;
    let mut file = pi_rnn::model_file(&network, &reduced, &cfg.model, tau_s(&table), seed)
        .with_context(|| format!("{}: [model]", config_path.display()))?;
    let names = pi_rnn::signal_names(&file);
    let rows = |r: [usize; 2]| r[0]..r[1];
    pi_rnn::fill_signals(&mut file, &names, &table, rows(split.train)).with_context(data_ctx)?;
    let io =
        [split.train, split.val, split.test].map(|r| pi_rnn::normalised_io(&file, &table, rows(r)));
    let [a, b, c] = io;
    let io = [a.with_context(data_ctx)?, b.with_context(data_ctx)?, c.with_context(data_ctx)?];
    Ok(Prepared { file, split, io })
}

pub(crate) fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let s = if v.len() > 1 {
        (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    (m, s)
}

pub(crate) fn run(args: TrainArgs) -> anyhow::Result<()> {
    let mut cfg = read_config(&args.config)?;
    if let Some(e) = args.epochs {
        cfg.train.epochs = e;
    }
    cfg.train.validate().context("--epochs")?;
    if args.seeds == 0 {
        bail!("--seeds must be positive");
    }
    let prep = prepare(&args.config, &cfg, &args.data, args.seed)?;
    let n_x = rnn_core::SequenceModel::dims(&Model::new(&prep.file, 0)?).n_x;
    println!(
        "train: {:?} with {n_x} states on {} (rows train {:?}, val {:?}, test {:?}), {} epochs max, seeds {}..{}",
        prep.file.kind,
        args.data.display(),
        prep.split.train,
        prep.split.val,
        prep.split.test,
        cfg.train.epochs,
        args.seed,
        args.seed + args.seeds - 1
    );
    let log_every = args.log_every;
    let log = |seed: u64, r: &EpochRecord| {
        if log_every > 0 && r.epoch.is_multiple_of(log_every) {
            eprintln!(
                "seed {seed} epoch {:>5}: train loss {:.5}, val FIT {:6.2} %, {:.2} s/epoch, {:.0} s",
                r.epoch, r.train_loss, r.val_fit, r.wall_s, r.elapsed_s
            );
        }
    };
    let seeds: Vec<u64> = (args.seed..args.seed + args.seeds).collect();
    let results: Vec<anyhow::Result<RunResult>> = seeds
        .par_iter()
        .map(|&s| {
            let dir =
                if args.seeds == 1 { args.out.clone() } else { args.out.join(format!("seed_{s}")) };
            train_one(&prep, &cfg.train, s, &dir, &log)
        })
        .collect();
    let results: Vec<RunResult> = results.into_iter().collect::<anyhow::Result<_>>()?;
    for r in &results {
        println!(
            "seed {}: best epoch {} of {} (val FIT {:.2} %), test FIT {:.2} %, R2 min {:.2} %, max {:.2} %, {:.1} s -> {}",
            r.seed,
            r.report.best_epoch,
            r.report.history.len(),
            r.report.best_val_fit,
            r.test.fit_mean,
            r.test.r2_min,
            r.test.r2_max,
            r.wall_s,
            r.dir.display()
        );
    }
    let col = |f: fn(&RunResult) -> f64| mean_std(&results.iter().map(f).collect::<Vec<_>>());
    let (fm, fs) = col(|r| r.test.fit_mean);
    let (lm, ls) = col(|r| r.test.r2_min);
    let (hm, hs) = col(|r| r.test.r2_max);
    println!(
        "test over {} seed(s): FIT {fm:.2} ± {fs:.2} %, R2 min {lm:.2} ± {ls:.2} %, R2 max {hm:.2} ± {hs:.2} %",
        results.len()
    );
    Ok(())
}

#[cfg(test)]
mod tests;
