//! Stage 3c of `reproduce-paper`: the linear baselines (paper Section 5.1: SS, ARX and OE
//! models "are not able to properly model the system dynamics, yielding very low FIT
//! values").
//!
//! The study's `[linear]` table names train configs of the kinds `arx`, `oe` and `ss`
//! (`configs/train/arx.toml`, ...). Each is identified by the `train` command's functions on
//! the study's data set with the first seed of the profile, OE and SS with the profile's
//! epoch budget and patience (ARX is least squares and has no epochs), all in one unit of
//! the artefact store keyed by the configs' texts, the network text, the data set's key, the
//! seed and the budget. Its section of `results.md` lists the test FIT, R² min and max and the
//! orders of each beside the paper's statement and the best test FIT of the grid.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, bail};
use serde::{Deserialize, Serialize};

use super::Run;
use super::code::{Stage, text_hash};
use super::grid::TrainSpec;
use super::grid::{GridResult, first_seed};
use super::study::{LinearEntry, Study};
use crate::train::{linear_orders, prepare, read_config, train_one};
use study_runner::Unit;

/// One identified linear model.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct LinearRow {
    /// Entry name (its model directory in the unit).
    pub(crate) name: String,
    /// Row label.
    pub(crate) label: String,
    /// Its orders as `model.json` records them (`na=2 nb=8 nk=0`, `order=30`, ...).
    pub(crate) orders: String,
    /// Free-run test FIT, %.
    pub(crate) fit: f64,
    /// Smallest and largest per-output R² on the test block, %.
    pub(crate) r2_min: f64,
    pub(crate) r2_max: f64,
    /// Best epoch (0 for ARX, or when no epoch beat the initial estimate) and epochs run.
    pub(crate) best_epoch: usize,
    pub(crate) epochs_run: usize,
    /// Wall time of the identification, s.
    pub(crate) train_s: f64,
}

/// The unit summary of the stage.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct LinearSummary {
    /// The seed of every identification.
    pub(crate) seed: u64,
    pub(crate) rows: Vec<LinearRow>,
}

/// Checks that every linear entry is a linear kind on the study's network.
pub(crate) fn check_entries(study: &Study) -> anyhow::Result<()> {
    for e in &study.linear {
        let ctx = || format!("linear entry `{}` ({})", e.name, e.config.display());
        let cfg = read_config(&e.config).with_context(ctx)?;
        let net_path = e.config.parent().unwrap_or(Path::new(".")).join(cfg.network_path());
        let net_text = crate::fsutil::read_text(&net_path).with_context(ctx)?;
        if net_text != study.network_text {
            bail!("{}: its network {} is not the study's", ctx(), net_path.display());
        }
        if !cfg.is_linear() {
            bail!("{}: `model.kind` must be arx, oe or ss", ctx());
        }
    }
    Ok(())
}

/// The inputs of the linear unit: every entry (name, label, config text's hash) and the
/// training inputs of the first seed.
#[derive(Serialize)]
struct LinearSpec {
    entries: Vec<[String; 3]>,
    train: TrainSpec,
}

/// The key of the linear unit (on the profile's first seed).
pub(crate) fn key(study: &Study, data_key: u64, seed: u64) -> u64 {
    let entries =
        study.linear.iter().map(|e| [e.name.clone(), e.label.clone(), text_hash(&e.config_text)]);
    let spec = LinearSpec {
        entries: entries.collect(),
        // The entries' configs are in `entries`; the train spec's config is none of them.
        train: TrainSpec::new("", &study.network_text, data_key, seed, &study.profile.grid),
    };
    super::code::key(Stage::Linear, &spec)
}

fn identify(
    entry: &LinearEntry,
    study: &Study,
    data_csv: &Path,
    seed: u64,
    dir: &Path,
) -> anyhow::Result<LinearRow> {
    let budget = &study.profile.grid;
    let mut cfg = read_config(&entry.config)?;
    cfg.train.epochs = budget.epochs;
    cfg.train.patience = budget.patience;
    cfg.train.validate()?;
    let prep = prepare(&entry.config, &cfg, data_csv, seed)?;
    let res = train_one(&prep, seed, &dir.join(&entry.name), &|_, _| {})?;
    let text = crate::fsutil::read_text(&dir.join(&entry.name).join("model.json"))?;
    let file = pi_rnn::TrainedModelFile::from_json_str(&text)?;
    Ok(LinearRow {
        name: entry.name.clone(),
        label: entry.label.clone(),
        orders: linear_orders(&file.file).unwrap_or_default(),
        fit: res.test.fit_mean,
        r2_min: res.test.r2_min,
        r2_max: res.test.r2_max,
        best_epoch: res.report.best_epoch,
        epochs_run: res.report.history.len(),
        train_s: res.wall_s,
    })
}

/// Identifies every linear entry of the study (one unit of key `key`).
pub(crate) fn stage_linear(
    run: &mut Run,
    study: &Study,
    key: u64,
    data_csv: &Path,
) -> anyhow::Result<Unit<LinearSummary>> {
    let seed = study.profile.grid.seeds[0];
    run.unit(Stage::Linear, "linear", key, |dir| {
        let rows = study
            .linear
            .iter()
            .map(|e| identify(e, study, data_csv, seed, dir))
            .collect::<anyhow::Result<Vec<_>>>()?;
        Ok(LinearSummary { seed, rows })
    })
}

/// The section of `results.md`.
pub(crate) fn linear_section(
    s: &mut String,
    study: &Study,
    grid: &[GridResult],
    linear: Option<&LinearSummary>,
) {
    let Some(lin) = linear else { return };
    let _ = writeln!(s, "## 3c. Linear baselines: ARX, OE and SS\n");
    let _ = writeln!(
        s,
        "The paper (Section 5.1): linear SS, ARX and OE models \"are not able to properly model \
         the system dynamics, yielding very low FIT values\". Here each is identified on the \
         same data, split, training statistics and outputs as the grid (seed {}; ARX by least \
         squares with its orders chosen on the validation free run, OE and SS trained on the \
         simulation error with the grid's epoch budget) and evaluated the same way (free run, \
         test block).\n",
        lin.seed
    );
    let _ = writeln!(
        s,
        "| model | orders | test FIT % | R² min % | R² max % | best epoch / run | time s |\n\
         |---|---|---|---|---|---|---|"
    );
    for r in &lin.rows {
        let _ = writeln!(
            s,
            "| {} | {} | {:.1} | {:.1} | {:.1} | {} / {} | {:.1} |",
            r.label, r.orders, r.fit, r.r2_min, r.r2_max, r.best_epoch, r.epochs_run, r.train_s
        );
    }
    let best = (0..study.grid.len())
        .filter_map(|m| first_seed(grid, m).map(|r| (m, r.unit.summary.fit)))
        .max_by(|a, b| a.1.total_cmp(&b.1));
    let (lo, hi) = lin
        .rows
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), r| (a.min(r.fit), b.max(r.fit)));
    if let Some((m, fit)) = best {
        let (label, seed) = (&study.grid[m].label, lin.seed);
        let verdict = if hi < fit {
            format!(
                "{:.1} to {:.1} points below the best model of the grid ({label}, seed {seed}, \
                 {fit:.1} %). The paper gives no number for its linear models, so only this \
                 ranking compares",
                fit - hi,
                fit - lo
            )
        } else {
            format!(
                "at or above the best model of the grid ({label}, seed {seed}, {fit:.1} %), \
                 unlike the paper"
            )
        };
        let _ = writeln!(
            s,
            "\nOn this plant the linear models reach {lo:.1}-{hi:.1} % test FIT, {verdict}."
        );
        // The grid's models (first seed) that the best linear model beats: where "very low"
        // does not hold on this plant.
        let beaten: Vec<String> = (0..study.grid.len())
            .filter_map(|m| first_seed(grid, m).map(|r| (m, r.unit.summary.fit)))
            .filter(|&(_, f)| f < hi)
            .map(|(m, f)| format!("{} {f:.1} %", study.grid[m].label))
            .collect();
        if beaten.is_empty() {
            let _ = writeln!(s, "Every model of the grid is above them.\n");
        } else {
            let _ = writeln!(
                s,
                "That is not \"very low\" here: the best of them is above {} of the grid ({}); \
                 on our plant a linear model with a direct term does better than these.\n",
                beaten.len(),
                beaten.join(", ")
            );
        }
    }
}
