//! `cargo xtask merge --out DIR SHARD_DIR...`: combines the result directories of
//! `reproduce-paper --shard i/n` runs.
//!
//! Every unit of the artefact store is a directory named by its inputs' hash, so merging is
//! copying the finished unit directories (those with a `summary.json`) into one results
//! directory; a following `cargo xtask reproduce-paper --out DIR` finds them done and only
//! computes what no shard did (the control day) and the results document. A unit present in
//! several shards (the cheap network and data stages every shard runs) is copied once.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};

/// Options of `cargo xtask merge`.
#[derive(clap::Args)]
pub(crate) struct MergeArgs {
    /// The combined results directory.
    #[arg(long)]
    out: PathBuf,
    /// Results directories of the shards.
    #[arg(required = true)]
    shards: Vec<PathBuf>,
}

fn copy_dir(from: &Path, to: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(to).with_context(|| format!("{}: cannot create", to.display()))?;
    for entry in std::fs::read_dir(from).with_context(|| format!("{}", from.display()))? {
        let entry = entry?;
        let target = to.join(entry.file_name());
        if entry.file_type()?.is_dir() {
            copy_dir(&entry.path(), &target)?;
        } else {
            std::fs::copy(entry.path(), &target)
                .with_context(|| format!("{}: cannot copy", entry.path().display()))?;
        }
    }
    Ok(())
}

pub(crate) fn run(args: MergeArgs) -> anyhow::Result<()> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create", args.out.display()))?;
    let (mut copied, mut present) = (0, 0);
    for shard in &args.shards {
        if !shard.is_dir() {
            bail!("{}: not a results directory", shard.display());
        }
        for entry in std::fs::read_dir(shard).with_context(|| format!("{}", shard.display()))? {
            let entry = entry?;
            let name = entry.file_name();
            let is_unit = entry.file_type()?.is_dir()
                && !name.to_string_lossy().starts_with('.')
                && entry.path().join("summary.json").is_file();
            if !is_unit {
                continue;
            }
            let target = args.out.join(&name);
            if target.join("summary.json").is_file() {
                present += 1;
                continue;
            }
            // Copy next to the target, then rename: a reader never sees half a unit.
            let tmp = args.out.join(format!(".{}.merging", name.to_string_lossy()));
            if tmp.exists() {
                std::fs::remove_dir_all(&tmp)?;
            }
            copy_dir(&entry.path(), &tmp)?;
            std::fs::rename(&tmp, &target)
                .with_context(|| format!("{}: cannot move into place", target.display()))?;
            copied += 1;
        }
    }
    eprintln!(
        "merge: {copied} unit(s) copied, {present} already present in {}; now run \
         `cargo xtask reproduce-paper --out {}`",
        args.out.display(),
        args.out.display()
    );
    Ok(())
}
