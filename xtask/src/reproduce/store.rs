//! The artefact store of `reproduce-paper`: every unit of work (a stage, or one training of
//! the grid) writes into a directory keyed by a hash of its inputs.
//!
//! A unit named `name` with key `k` lives in `OUT/<name>-<k as 16 hex digits>/`. It is built
//! in a temporary sibling directory and renamed into place when complete, so an interrupted
//! run leaves at most one temporary directory behind (removed by the next run) and never a
//! half-written unit. A re-run finds the keyed directory and skips the work; `--force`
//! deletes it first. Each unit records what it computed in `summary.json`: its name, key,
//! wall time and the stage's typed summary ([`super::summary`]); reading a done unit parses
//! that summary back, so a missing field is an error naming the file.

use std::path::{Path, PathBuf};

use anyhow::Context;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::fsutil::write_atomic;

/// `summary.json` of a unit.
#[derive(Serialize, Deserialize)]
struct Record<S> {
    name: String,
    key: String,
    seconds: f64,
    summary: S,
}

/// What happened to a unit of work.
pub(crate) struct Unit<S> {
    /// Final directory of the unit.
    pub(crate) dir: PathBuf,
    /// The summary of its `summary.json`.
    pub(crate) summary: S,
    /// Whether it was found done (true) or computed now (false).
    pub(crate) cached: bool,
    /// Wall time of the computation now, or the recorded one when cached, in seconds.
    pub(crate) seconds: f64,
}

/// Runs `work` in a fresh directory unless the unit `name`/`key` is already done.
///
/// `work` gets the (temporary) directory to write into and returns the unit's summary.
pub(crate) fn run_unit<S: Serialize + DeserializeOwned>(
    out: &Path,
    name: &str,
    key: u64,
    force: bool,
    work: impl FnOnce(&Path) -> anyhow::Result<S>,
) -> anyhow::Result<Unit<S>> {
    let dir = out.join(format!("{name}-{key:016x}"));
    let summary_path = dir.join("summary.json");
    if force && dir.exists() {
        std::fs::remove_dir_all(&dir)
            .with_context(|| format!("{}: cannot remove for --force", dir.display()))?;
    }
    if summary_path.exists() {
        let text = std::fs::read_to_string(&summary_path)
            .with_context(|| format!("{}: cannot read", summary_path.display()))?;
        let stored: Record<S> = serde_json::from_str(&text).with_context(|| {
            format!("{}: not a summary of stage {name}", summary_path.display())
        })?;
        return Ok(Unit { dir, summary: stored.summary, cached: true, seconds: stored.seconds });
    }
    let tmp = out.join(format!(".{name}-{key:016x}.partial"));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp)
            .with_context(|| format!("{}: cannot remove stale partial unit", tmp.display()))?;
    }
    std::fs::create_dir_all(&tmp).with_context(|| format!("{}: cannot create", tmp.display()))?;
    let start = std::time::Instant::now();
    let summary = work(&tmp).with_context(|| format!("stage {name}"))?;
    let seconds = start.elapsed().as_secs_f64();
    let record = Record { name: name.to_string(), key: format!("{key:016x}"), seconds, summary };
    write_atomic(&tmp.join("summary.json"), serde_json::to_string_pretty(&record)?.as_bytes())?;
    if dir.exists() {
        std::fs::remove_dir_all(&dir)
            .with_context(|| format!("{}: cannot replace", dir.display()))?;
    }
    std::fs::rename(&tmp, &dir)
        .with_context(|| format!("{}: cannot move into place", dir.display()))?;
    Ok(Unit { dir, summary: record.summary, cached: false, seconds })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Serialize, Deserialize)]
    struct Value {
        value: u32,
    }

    #[test]
    fn a_done_unit_is_skipped_and_force_redoes_it() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path();
        let mut calls = 0;
        for (force, expect_cached) in [(false, false), (false, true), (true, false)] {
            let unit = run_unit(out, "stage", 42, force, |dir| {
                calls += 1;
                std::fs::write(dir.join("a.txt"), "x")?;
                Ok(Value { value: 1 })
            })
            .unwrap();
            assert_eq!(unit.cached, expect_cached);
            assert_eq!(unit.summary.value, 1);
            assert!(unit.dir.join("a.txt").exists());
        }
        assert_eq!(calls, 2);
        // A failing unit leaves nothing in place.
        let err = run_unit::<Value>(out, "broken", 1, false, |_| anyhow::bail!("boom"));
        assert!(err.is_err());
        assert!(!out.join(format!("broken-{:016x}", 1)).exists());
        // A done unit whose summary lacks a field is an error naming the file, not a default.
        let dir = out.join(format!("stage-{:016x}", 42));
        let record = r#"{"name": "stage", "key": "x", "seconds": 1.0, "summary": {}}"#;
        std::fs::write(dir.join("summary.json"), record).unwrap();
        let err = run_unit::<Value>(out, "stage", 42, false, |_| anyhow::bail!("not run"));
        let err = format!("{:#}", err.err().expect("a parse error"));
        assert!(err.contains("summary.json") && err.contains("missing field `value`"), "{err}");
    }
}
