//! `cargo xtask train`: trains a PI-GRU/PI-LSTM or a standard GRU/LSTM (`docs/formats.md` §3, §5).
//!
//! The config (`configs/train/*.toml`) names the network (path relative to the config file),
//! the model, the contiguous train/validation/test split and the trainer settings; the
//! identification itself is `pi_rnn::Identification` (this command reads the files, calls it
//! and writes the results). The data need a uniformly spaced `time_s` column (the sample
//! time), or are a history CSV resampled to `--tau-s` (`crate::history`; windows over a
//! missing sample are masked, the masked amount printed and recorded). Each seed
//! K seeds both the initialisation and the trainer's window draws (`train.seed` is replaced
//! by K). Several seeds run in parallel with rayon (one single-threaded trainer per seed).
//! The model of the best validation epoch is written to `DIR` (one seed) or `DIR/seed_K`
//! (several): `model.safetensors`, `model.json` (`docs/formats.md` §5 plus `split`, `washout`,
//! `best_epoch`, `best_val_fit`, `epochs_run`, `test`: `pi_rnn::TrainedModelFile`),
//! `history.csv`, each atomically. `--init-from MODEL_DIR` starts a PI model from an old
//! one of a possibly changed network (module `init`, `docs/adaptation.md`); `--epochs 0`
//! writes the initial model untrained.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use pi_rnn::{Architecture, ModelFile};
use pi_rnn::{
    Identification, IdentifyConfig, Metrics, Model, ModelConfig, Split, SplitConfig, Table,
};
use rayon::prelude::*;
use rnn_core::{EpochRecord, TrainConfig, TrainReport};
use serde::Deserialize;

use crate::csvio;

/// Options of `cargo xtask train`.
#[derive(clap::Args)]
pub struct TrainArgs {
    /// Training config (TOML, `configs/train/*.toml`).
    #[arg(long)]
    pub(crate) config: PathBuf,
    /// Identification data set (CSV of `docs/formats.md` §4).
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
    /// History data (`docs/formats.md` §16): resampling and gaps.
    #[command(flatten)]
    pub(crate) history: crate::history::TrainDataArgs,
    /// Start from this PI model of a (possibly changed) network: its matching sub-networks
    /// start from their weights, the others fresh (`docs/adaptation.md`).
    #[arg(long)]
    pub(crate) init_from: Option<PathBuf>,
    /// With `--init-from`: hold the matched sub-networks at their old weights.
    #[arg(long, requires = "init_from")]
    pub(crate) freeze_matched: bool,
}

/// A training config file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainFile {
    /// Network description, relative to the config file.
    network: PathBuf,
    model: ModelConfig,
    split: SplitConfig,
    /// The `[train]` table.
    pub train: TrainConfig,
}

impl TrainFile {
    /// The network path as written (relative to the config file).
    pub fn network_path(&self) -> &Path {
        &self.network
    }

    /// Whether `other` trains the same model on the same network and split with the same
    /// settings, `train.physics_loss` aside.
    pub fn same_but_physics_loss(&self, other: &TrainFile) -> bool {
        let plain = |t: &TrainConfig| TrainConfig { physics_loss: None, ..t.clone() };
        self.network == other.network
            && self.model == other.model
            && self.split == other.split
            && plain(&self.train) == plain(&other.train)
    }

    /// True for the linear kinds `arx`, `oe`, `ss`.
    /// The `[model]` table.
    pub fn model(&self) -> &ModelConfig {
        &self.model
    }

    /// The model kind.
    pub fn model_kind(&self) -> pi_rnn::ModelKind {
        self.model.kind
    }

    /// Standard models: `model.layers` as written (absent: loads + 1).
    pub fn model_layers(&self) -> Option<usize> {
        self.model.layers
    }

    /// The optimizer of `[train]`.
    pub fn train_optimizer(&self) -> rnn_core::OptimizerConfig {
        self.train.optimizer
    }

    /// Whether the model is a linear baseline (ARX, OE or state space).
    pub fn is_linear(&self) -> bool {
        matches!(self.model.hidden, pi_rnn::HiddenSizes::Linear(_))
    }

    /// `split.samples`: the first rows the split uses (all rows if `None`).
    pub fn split_samples(&self) -> Option<usize> {
        self.split.samples
    }
}

/// Reads a numeric CSV into a [`Table`]; errors name the file, row and column.
pub fn read_table(path: &Path) -> anyhow::Result<Table> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    Table::from_csv_str(&text).with_context(|| format!("{}", path.display()))
}

/// Reads and validates a training config TOML; errors name the file and table.
pub fn read_config(path: &Path) -> anyhow::Result<TrainFile> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    let cfg: TrainFile = csvio::parse_toml(path, &text)?;
    cfg.model.validate().with_context(|| format!("{}: [model]", path.display()))?;
    cfg.train.validate().with_context(|| format!("{}: [train]", path.display()))?;
    Ok(cfg)
}

/// A prepared identification ([`Identification`]) with its model description and split.
pub struct Prepared {
    /// The model description (`model.json`).
    pub file: ModelFile,
    /// The data split.
    pub split: Split,
    ident: Identification,
    /// Write the initial model without training (`--epochs 0`).
    untrained: bool,
}

/// One trained seed.
pub struct RunResult {
    pub(crate) seed: u64,
    /// The training report.
    pub report: TrainReport,
    /// The free-run metrics on the test split.
    pub test: Metrics,
    /// Wall time of the training, s.
    pub wall_s: f64,
    pub(crate) dir: PathBuf,
    /// Linear models: their orders as written in `model.json` (`na=2 nb=4 nk=0`, ...).
    pub(crate) orders: Option<String>,
    /// Data with gaps: what the masks left out of each block.
    pub(crate) masked: Option<pi_rnn::SplitMasks>,
}

/// The orders of a linear model file, for the summary lines.
pub fn linear_orders(file: &ModelFile) -> Option<String> {
    match file.architecture {
        Architecture::Arx { arx: Some(o) } => Some(format!("na={} nb={} nk={}", o.na, o.nb, o.nk)),
        Architecture::Oe { oe: o } => Some(format!("nb={} nf={} nk={}", o.nb, o.nf, o.nk)),
        Architecture::Ss { ss: o } => Some(format!("order={}", o.order)),
        _ => None,
    }
}

/// The files [`train_one`] writes into its directory.
pub(crate) const OUTPUT_FILES: [&str; 3] = ["model.safetensors", "model.json", "history.csv"];

/// Trains one seed with the prepared trainer settings (their seed replaced by `seed`) and
/// writes `model.safetensors`, `model.json` and `history.csv` into `dir`, each atomically.
pub fn train_one(
    prep: &Prepared,
    seed: u64,
    dir: &Path,
    on_epoch: &(dyn Fn(u64, &EpochRecord) + Sync),
) -> anyhow::Result<RunResult> {
    let start = Instant::now();
    let out = if prep.untrained {
        prep.ident.untrained(seed)?
    } else {
        prep.ident.train(seed, &mut |r| on_epoch(seed, r))?
    };
    let wall_s = start.elapsed().as_secs_f64();
    csvio::write_atomic(&dir.join("model.safetensors"), &out.safetensors()?)?;
    csvio::write_atomic(&dir.join("model.json"), out.model_json()?.as_bytes())?;
    csvio::write_atomic(&dir.join("history.csv"), out.report.history_csv().as_bytes())?;
    let orders = linear_orders(&out.file.file);
    let masked = out.file.masked;
    Ok(RunResult {
        masked,
        seed,
        report: out.report,
        test: out.test,
        wall_s,
        dir: dir.to_path_buf(),
        orders,
    })
}

/// Reads the network and the data of a training config and prepares the identification
/// ([`Identification::prepare`]: loads match, sample time from `time_s`, split, statistics
/// of the training block).
pub fn prepare(
    config_path: &Path,
    cfg: &TrainFile,
    data_path: &Path,
    seed: u64,
) -> anyhow::Result<Prepared> {
    prepare_table(config_path, cfg, &read_table(data_path)?, data_path, seed)
}

/// [`prepare`] on a table already read from `data_path` (a regular data CSV or a resampled
/// history, `crate::history`).
pub(crate) fn prepare_table(
    config_path: &Path,
    cfg: &TrainFile,
    table: &Table,
    data_path: &Path,
    seed: u64,
) -> anyhow::Result<Prepared> {
    let net_path = config_path.parent().unwrap_or(Path::new(".")).join(&cfg.network);
    let network = csvio::read_network(&net_path)?;
    let icfg = IdentifyConfig {
        model: cfg.model.clone(),
        split: cfg.split,
        train: TrainConfig { seed, ..cfg.train.clone() },
    };
    let ident = Identification::prepare(&network, table, &icfg).with_context(|| {
        format!("{} with {} and {}", data_path.display(), config_path.display(), net_path.display())
    })?;
    Ok(Prepared {
        file: ident.file().clone(),
        split: ident.split().clone(),
        ident,
        untrained: false,
    })
}

/// The mean and the sample standard deviation (0 for fewer than two values).
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let s = if v.len() > 1 {
        (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    (m, s)
}

/// Runs `cargo xtask train`.
pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    let mut cfg = read_config(&args.config)?;
    if let Some(e) = args.epochs.filter(|&e| e > 0) {
        cfg.train.epochs = e;
    }
    cfg.train.validate().context("--epochs")?;
    if !(1..=1000).contains(&args.seeds) || args.seed.checked_add(args.seeds).is_none() {
        bail!("--seeds {}: must be in [1, 1000] (one trainer each)", args.seeds);
    }
    let seeds: Vec<u64> = (args.seed..args.seed + args.seeds).collect();
    let dir_of = |s: u64| {
        if args.seeds == 1 { args.out.clone() } else { args.out.join(format!("seed_{s}")) }
    };
    let net_path = args.config.parent().unwrap_or(Path::new(".")).join(&cfg.network);
    let outputs: Vec<PathBuf> =
        seeds.iter().flat_map(|&s| OUTPUT_FILES.map(|f| dir_of(s).join(f))).collect();
    let init_files: Vec<PathBuf> =
        args.init_from.iter().flat_map(|d| OUTPUT_FILES.map(|f| d.join(f))).collect();
    let mut inputs: Vec<&Path> = vec![&args.config, &args.data, &net_path];
    inputs.extend(init_files.iter().map(PathBuf::as_path));
    crate::fsutil::check_outputs(&outputs, &inputs)?;
    let init = args.init_from.as_deref().map(|d| init::read(d, args.freeze_matched)).transpose()?;
    let data = crate::history::read_data(&args.data, args.history.tau_s, args.history.gaps)?;
    if let Some(r) = &data.resampled {
        println!(
            "{}",
            crate::history::describe(&args.data, args.history.tau_s, args.history.gaps, r)
        );
    }
    let mut prep = prepare_table(&args.config, &cfg, &data.table, &args.data, args.seed)?;
    prep.untrained = args.epochs == Some(0);
    if let (Some(init), Some(dir)) = (&init, &args.init_from) {
        prep = init::adapt(prep, &data.table, &args.data, dir, init)?;
    }
    // An ARX grid's orders, and so its state, are chosen by the identification.
    let n_x = match Model::new(&prep.file, 0) {
        Ok(m) => format!("{} states", rnn_core::SequenceModel::dims(&m).n_x),
        Err(_) => "orders chosen on validation".to_string(),
    };
    println!(
        "train: {:?} with {n_x} on {} (rows train {:?}, val {:?}, test {:?}), {} epochs max, seeds {}..{}",
        prep.file.kind(),
        args.data.display(),
        prep.split.train,
        prep.split.val,
        prep.split.test,
        if prep.untrained { 0 } else { cfg.train.epochs },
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
    let results: Vec<anyhow::Result<RunResult>> =
        seeds.par_iter().map(|&s| train_one(&prep, s, &dir_of(s), &log)).collect();
    let results: Vec<RunResult> = results.into_iter().collect::<anyhow::Result<_>>()?;
    for r in &results {
        if let Some(o) = &r.orders {
            println!("seed {}: orders {o}", r.seed);
        }
        if let Some(m) = &r.masked {
            for (what, b) in [("train", &m.train), ("val", &m.val), ("test", &m.test)] {
                let line =
                    crate::history::describe_mask(&format!("seed {} masked {what}", r.seed), b);
                println!("{line}");
            }
        }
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

mod init;

/// The arguments of a default `train` run of `config` on `data` into `out` (seed 1, one seed,
/// the config's epochs, no history options, no `--init-from`): the tests' starting point.
#[cfg(test)]
impl TrainArgs {
    pub(crate) fn for_test(config: &Path, data: &Path, out: &Path) -> TrainArgs {
        TrainArgs {
            config: config.to_path_buf(),
            data: data.to_path_buf(),
            out: out.to_path_buf(),
            seed: 1,
            seeds: 1,
            epochs: None,
            log_every: 0,
            history: Default::default(),
            init_from: None,
            freeze_matched: false,
        }
    }
}
#[cfg(test)]
mod tests;
