//! `cargo xtask merge --out DIR SHARD_DIR...`: combines the result directories of
//! `reproduce-paper --shard i/n` runs (`study_runner::merge`).
//!
//! Every unit of the store is a directory named by its inputs' key, so merging is copying
//! the finished unit directories into one results directory; a following `cargo xtask
//! reproduce-paper --out DIR` finds them done and only computes what no shard did (the
//! stages after the trainings) and the results document. A unit present in several shards
//! (the data sets every shard computes) is copied once. Every unit's `summary.json` is parsed
//! as its stage's typed summary first: a truncated or invalid one is an error naming the
//! file, and nothing is copied.

use std::path::{Path, PathBuf};

use anyhow::Context;
use study_runner::{Record, read_record};

use super::code::Stage;
use super::control_stage::ControlSummary;
use super::linear::LinearSummary;
use super::summary::{
    DataSummary, FidelityDataSummary, GridSummary, NetworkSummary, PhysicsSummary,
};

/// Options of `cargo xtask merge`.
#[derive(clap::Args)]
pub struct MergeArgs {
    /// The combined results directory.
    #[arg(long)]
    out: PathBuf,
    /// Results directories of the shards.
    #[arg(required = true)]
    shards: Vec<PathBuf>,
}

/// Parses the `summary.json` of unit `name` as its stage's typed summary.
pub(crate) fn validate(name: &str, path: &Path) -> anyhow::Result<()> {
    fn parse<S: serde::de::DeserializeOwned>(path: &Path) -> anyhow::Result<()> {
        read_record::<S>(path).map(|_: Record<S>| ())
    }
    match Stage::of_unit(name).with_context(|| format!("`{name}`: not a unit of a stage"))? {
        Stage::Network => parse::<NetworkSummary>(path),
        Stage::Data => parse::<DataSummary>(path),
        Stage::Grid | Stage::Selection | Stage::Fidelity => parse::<GridSummary>(path),
        Stage::Physics => parse::<PhysicsSummary>(path),
        Stage::Linear => parse::<LinearSummary>(path),
        Stage::FidelityData => parse::<FidelityDataSummary>(path),
        Stage::Control | Stage::Robustness | Stage::SeasonControl => parse::<ControlSummary>(path),
        Stage::SeasonData => parse::<super::season::DataSummary>(path),
        Stage::SeasonModel => parse::<GridSummary>(path),
    }
}

/// `cargo xtask merge --out DIR SHARD_DIR...`: [`merge_results`] of the options.
pub fn run(args: MergeArgs) -> anyhow::Result<()> {
    merge_results(&args.out, &args.shards)
}

/// `cargo xtask merge --out OUT SHARDS...`: the units of the shards' results directories,
/// each summary checked, copied into `out`.
pub fn merge_results(out: &Path, shards: &[PathBuf]) -> anyhow::Result<()> {
    let args = MergeArgs { out: out.to_path_buf(), shards: shards.to_vec() };
    let report = study_runner::merge(&args.out, &args.shards, &validate)?;
    eprintln!(
        "merge: {} unit(s) copied, {} already present in {}; now run \
         `cargo xtask reproduce-paper --out {}`",
        report.copied,
        report.present,
        args.out.display(),
        args.out.display()
    );
    Ok(())
}
