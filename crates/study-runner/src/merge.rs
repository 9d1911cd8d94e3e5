//! The merge of sharded results: the finished unit directories of several results
//! directories copied into one.
//!
//! Every unit is a directory named by its inputs' key, so merging is copying the finished
//! units (those with a `summary.json`) into one results directory; a unit present in several
//! shards (the shared inputs every shard computes) is copied once. Every unit's summary is
//! checked before anything is copied: its envelope ([`crate::Record`]) and, through the
//! caller's `validate`, the stage's typed summary. A truncated or invalid summary is an error
//! naming the file, and nothing is copied.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};

use crate::store::{Record, read_record};

/// What a merge did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MergeReport {
    /// Units copied.
    pub copied: usize,
    /// Units already in the target (or in an earlier shard).
    pub present: usize,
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

/// Copies the finished units of the `shards` results directories into `out`.
///
/// `validate(name, summary_path)` checks one unit's `summary.json` as its stage's typed
/// summary (`name`: the unit's name, its directory name without the key).
pub fn merge(
    out: &Path,
    shards: &[PathBuf],
    validate: &dyn Fn(&str, &Path) -> anyhow::Result<()>,
) -> anyhow::Result<MergeReport> {
    // Every unit of every shard, checked before any is copied.
    let mut units: Vec<(PathBuf, std::ffi::OsString)> = Vec::new();
    for shard in shards {
        if !shard.is_dir() {
            bail!("{}: not a results directory", shard.display());
        }
        let mut entries: Vec<_> = std::fs::read_dir(shard)
            .with_context(|| format!("{}", shard.display()))?
            .collect::<Result<_, _>>()?;
        entries.sort_by_key(|e| e.file_name());
        for entry in entries {
            let name = entry.file_name();
            let summary = entry.path().join("summary.json");
            let is_unit = entry.file_type()?.is_dir()
                && !name.to_string_lossy().starts_with('.')
                && summary.is_file();
            if !is_unit {
                continue;
            }
            let record: Record<serde_json::Value> = read_record(&summary)?;
            let dir_name = name.to_string_lossy();
            if dir_name != format!("{}-{}", record.name, record.key) {
                bail!(
                    "{}: the summary is of unit `{}-{}`, not of its directory",
                    summary.display(),
                    record.name,
                    record.key
                );
            }
            validate(&record.name, &summary)
                .with_context(|| format!("{}: not a summary of its stage", summary.display()))?;
            units.push((entry.path(), name));
        }
    }
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let mut report = MergeReport { copied: 0, present: 0 };
    for (from, name) in units {
        let target = out.join(&name);
        if target.join("summary.json").is_file() {
            report.present += 1;
            continue;
        }
        // Copy next to the target, then rename: a reader never sees half a unit.
        let tmp = out.join(format!(".{}.merging", name.to_string_lossy()));
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp)?;
        }
        copy_dir(&from, &tmp)?;
        std::fs::rename(&tmp, &target)
            .with_context(|| format!("{}: cannot move into place", target.display()))?;
        report.copied += 1;
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Fingerprint, GitState, StalePolicy, Store};

    #[test]
    fn merge_copies_each_unit_once_and_refuses_a_truncated_summary() {
        let tmp = tempfile::tempdir().unwrap();
        let (a, b, out) = (tmp.path().join("a"), tmp.path().join("b"), tmp.path().join("out"));
        let fp = Fingerprint::new(1, &[("x.rs", "1")], &["x"]).unwrap();
        let git = GitState { revision: "r".into(), dirty: true };
        for (dir, names) in [(&a, ["shared", "one"]), (&b, ["shared", "two"])] {
            let store = Store {
                out: dir.clone(),
                force: false,
                stale: StalePolicy::Redo,
                git: git.clone(),
            };
            for n in names {
                store.run(n, 5, &fp, |_| Ok(serde_json::json!({"v": 1}))).unwrap();
            }
        }
        let ok = |_: &str, p: &Path| -> anyhow::Result<()> {
            let r: Record<serde_json::Value> = read_record(p)?;
            anyhow::ensure!(r.summary["v"] == 1, "no v");
            Ok(())
        };
        let report = merge(&out, &[a.clone(), b.clone()], &ok).unwrap();
        assert_eq!(report, MergeReport { copied: 3, present: 1 });
        // A truncated summary in a shard: an error naming it, nothing copied.
        let out2 = tmp.path().join("out2");
        let bad = b.join(format!("two-{:016x}", 5)).join("summary.json");
        let text = std::fs::read_to_string(&bad).unwrap();
        std::fs::write(&bad, &text[..text.len() / 2]).unwrap();
        let err = format!("{:#}", merge(&out2, &[a, b], &ok).unwrap_err());
        assert!(err.contains(&bad.display().to_string()), "{err}");
        assert!(!out2.exists(), "nothing copied");
    }
}
