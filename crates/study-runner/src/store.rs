//! The unit store: every unit of work writes into a directory keyed by its inputs.
//!
//! A unit named `name` with key `k` lives in `OUT/<name>-<k as 16 hex digits>/`. It is built
//! in a temporary sibling directory and renamed into place when complete, so an interrupted
//! run leaves at most the running units' temporary directories behind (removed by the next
//! run) and never a half-written unit. A re-run finds the keyed directory and skips the
//! work; `force` deletes it first. Each unit records in `summary.json` its name, key, wall
//! time, [`Provenance`] and the stage's typed summary; reading a done unit parses that
//! summary back, so a missing field is an error naming the file. A done unit whose recorded
//! fingerprint differs from the stage's current one, or that records none (written before
//! units recorded their provenance), is stale and handled by the [`StalePolicy`].

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::provenance::{Fingerprint, GitState, Provenance};

/// `summary.json` of a unit.
#[derive(Debug, Serialize, Deserialize)]
pub struct Record<S> {
    /// The unit's name (its directory name without the key).
    pub name: String,
    /// The key, 16 hex digits.
    pub key: String,
    /// Wall time of its computation, s.
    pub seconds: f64,
    /// What computed it (absent in units written before it was recorded: stale).
    #[serde(default)]
    pub provenance: Option<Provenance>,
    /// The stage's typed summary.
    pub summary: S,
}

/// Reads a unit's `summary.json` with the stage's summary type `S`; an error names the file.
pub fn read_record<S: DeserializeOwned>(path: &Path) -> anyhow::Result<Record<S>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not a unit summary", path.display()))
}

/// What to do with a done unit computed by code other than the current build.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StalePolicy {
    /// Stop with an error naming the unit.
    Refuse,
    /// Use it, and mark it stale in the manifest and the documents.
    Flag,
    /// Compute it again (the default of `reproduce-paper`).
    Redo,
}

impl std::str::FromStr for StalePolicy {
    type Err = String;

    fn from_str(s: &str) -> Result<StalePolicy, String> {
        match s {
            "refuse" => Ok(StalePolicy::Refuse),
            "flag" => Ok(StalePolicy::Flag),
            "redo" => Ok(StalePolicy::Redo),
            _ => Err(format!("`{s}`: expected refuse, flag or redo")),
        }
    }
}

/// Where units live and how done ones are treated.
#[derive(Debug, Clone)]
pub struct Store {
    /// The results directory.
    pub out: PathBuf,
    /// Redo every unit even when it is done and current.
    pub force: bool,
    /// What to do with stale units.
    pub stale: StalePolicy,
    /// The git state of this build, recorded in the units it computes.
    pub git: GitState,
}

/// What happened to a unit of work.
#[derive(Debug, Clone)]
pub struct Unit<S> {
    /// Final directory of the unit.
    pub dir: PathBuf,
    /// The summary of its `summary.json`.
    pub summary: S,
    /// Whether it was found done (true) or computed now (false).
    pub cached: bool,
    /// Wall time of the computation now, or the recorded one when cached, in seconds.
    pub seconds: f64,
    /// What computed it (`None`: a unit that does not record it).
    pub provenance: Option<Provenance>,
    /// Whether it was computed by code other than the current build (kept by
    /// [`StalePolicy::Flag`]).
    pub stale: bool,
}

/// One unit as the manifest records it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct UnitRecord {
    /// The stage that ran it.
    pub stage: String,
    /// Its directory name (`<name>-<key>`).
    pub unit: String,
    /// Its directory.
    pub dir: String,
    /// Found done instead of computed by this run.
    pub cached: bool,
    /// Wall time, s.
    pub seconds: f64,
    /// Computed by code other than this build.
    pub stale: bool,
    /// What computed it (`null`: a unit that does not record it).
    pub provenance: Option<Provenance>,
}

impl<S> Unit<S> {
    /// The directory name, `<name>-<key>`.
    pub fn dir_name(&self) -> String {
        self.dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
    }

    /// The manifest's record of this unit, run by stage `stage`.
    pub fn record(&self, stage: &str) -> UnitRecord {
        UnitRecord {
            stage: stage.to_string(),
            unit: self.dir_name(),
            dir: self.dir.display().to_string(),
            cached: self.cached,
            seconds: self.seconds,
            stale: self.stale,
            provenance: self.provenance.clone(),
        }
    }

    /// The same unit with its summary mapped.
    pub fn map<T>(self, f: impl FnOnce(S) -> T) -> Unit<T> {
        Unit {
            dir: self.dir,
            summary: f(self.summary),
            cached: self.cached,
            seconds: self.seconds,
            provenance: self.provenance,
            stale: self.stale,
        }
    }
}

/// The state of a unit in the store.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UnitState {
    /// Not done.
    Missing,
    /// Done by the current code.
    Current,
    /// Done by other code (or recording none).
    Stale,
}

impl Store {
    /// The directory of unit `name` with key `key`.
    pub fn dir(&self, name: &str, key: u64) -> PathBuf {
        self.out.join(format!("{name}-{key:016x}"))
    }

    /// Whether unit `name`/`key` is done, and by which code. An unreadable summary is an
    /// error naming the file.
    pub fn state(&self, name: &str, key: u64, fp: &Fingerprint) -> anyhow::Result<UnitState> {
        let path = self.dir(name, key).join("summary.json");
        if !path.exists() {
            return Ok(UnitState::Missing);
        }
        let record: Record<serde_json::Value> = read_record(&path)?;
        Ok(match record.provenance {
            Some(p) if p.fingerprint == *fp => UnitState::Current,
            _ => UnitState::Stale,
        })
    }

    /// Runs `work` in a fresh directory unless the unit `name`/`key` is done by the code of
    /// fingerprint `fp` (or stale and kept by the policy).
    ///
    /// `work` gets the (temporary) directory to write into and returns the unit's summary.
    pub fn run<S: Serialize + DeserializeOwned>(
        &self,
        name: &str,
        key: u64,
        fp: &Fingerprint,
        work: impl FnOnce(&Path) -> anyhow::Result<S>,
    ) -> anyhow::Result<Unit<S>> {
        let dir = self.dir(name, key);
        let summary_path = dir.join("summary.json");
        if self.force && dir.exists() {
            std::fs::remove_dir_all(&dir)
                .with_context(|| format!("{}: cannot remove for --force", dir.display()))?;
        }
        if summary_path.exists() {
            // The envelope first: a stale unit's summary may be of an older shape.
            let envelope: Record<serde_json::Value> = read_record(&summary_path)?;
            let current = envelope.provenance.as_ref().is_some_and(|p| p.fingerprint == *fp);
            let keep = current || self.stale == StalePolicy::Flag;
            if self.stale == StalePolicy::Refuse && !current {
                bail!(
                    "{}: computed by code other than this build (stage fingerprint {}, this \
                     build's {}); rerun with `--stale redo` to compute it again or `--stale \
                     flag` to use it",
                    summary_path.display(),
                    envelope.provenance.as_ref().map_or("none".into(), |p| p.fingerprint.short()),
                    fp.short()
                );
            }
            if keep {
                let summary: S = serde_json::from_value(envelope.summary).with_context(|| {
                    format!("{}: not a summary of stage {name}", summary_path.display())
                })?;
                return Ok(Unit {
                    dir,
                    summary,
                    cached: true,
                    seconds: envelope.seconds,
                    provenance: envelope.provenance,
                    stale: !current,
                });
            }
        }
        let tmp = self.out.join(format!(".{name}-{key:016x}.partial"));
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp)
                .with_context(|| format!("{}: cannot remove stale partial unit", tmp.display()))?;
        }
        std::fs::create_dir_all(&tmp)
            .with_context(|| format!("{}: cannot create", tmp.display()))?;
        let start = std::time::Instant::now();
        let summary = work(&tmp).with_context(|| format!("stage {name}"))?;
        let seconds = start.elapsed().as_secs_f64();
        let provenance = Provenance {
            git_revision: self.git.revision.clone(),
            git_dirty: self.git.dirty,
            fingerprint: fp.clone(),
        };
        let record = Record {
            name: name.to_string(),
            key: format!("{key:016x}"),
            seconds,
            provenance: Some(provenance),
            summary,
        };
        write_atomic(&tmp.join("summary.json"), serde_json::to_string_pretty(&record)?.as_bytes())?;
        if dir.exists() {
            std::fs::remove_dir_all(&dir)
                .with_context(|| format!("{}: cannot replace", dir.display()))?;
        }
        std::fs::rename(&tmp, &dir)
            .with_context(|| format!("{}: cannot move into place", dir.display()))?;
        Ok(Unit {
            dir,
            summary: record.summary,
            cached: false,
            seconds,
            provenance: record.provenance,
            stale: false,
        })
    }
}

/// Writes `bytes` to `path` through a temporary sibling and a rename.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp"));
    std::fs::write(&tmp, bytes).with_context(|| format!("{}: cannot write", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("{}: cannot write", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Serialize, Deserialize)]
    struct Value {
        value: u32,
    }

    fn store(out: &Path, force: bool, stale: StalePolicy) -> Store {
        let git = GitState { revision: "abc".into(), dirty: false };
        Store { out: out.to_path_buf(), force, stale, git }
    }

    fn fp(version: u32) -> Fingerprint {
        Fingerprint::new(version, &[("src/a.rs", "1")], &["src/"]).unwrap()
    }

    #[test]
    fn a_done_unit_is_skipped_and_force_redoes_it() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path();
        let mut calls = 0;
        for (force, expect_cached) in [(false, false), (false, true), (true, false)] {
            let unit = store(out, force, StalePolicy::Redo)
                .run("stage", 42, &fp(1), |dir| {
                    calls += 1;
                    std::fs::write(dir.join("a.txt"), "x")?;
                    Ok(Value { value: 1 })
                })
                .unwrap();
            assert_eq!(unit.cached, expect_cached);
            assert!(!unit.stale);
            assert_eq!(unit.summary.value, 1);
            assert_eq!(unit.provenance.as_ref().unwrap().git_revision, "abc");
            assert!(unit.dir.join("a.txt").exists());
        }
        assert_eq!(calls, 2);
        let s = store(out, false, StalePolicy::Redo);
        // A failing unit leaves nothing in place.
        let err = s.run::<Value>("broken", 1, &fp(1), |_| anyhow::bail!("boom"));
        assert!(err.is_err());
        assert!(!s.dir("broken", 1).exists());
        // A current unit whose summary lacks a field is an error naming the file, not a default.
        let path = s.dir("stage", 42).join("summary.json");
        let mut record: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        record["summary"] = serde_json::json!({});
        std::fs::write(&path, record.to_string()).unwrap();
        let err = s.run::<Value>("stage", 42, &fp(1), |_| anyhow::bail!("not run"));
        let err = format!("{:#}", err.expect_err("a parse error"));
        assert!(err.contains("summary.json") && err.contains("missing field `value`"), "{err}");
    }

    #[test]
    fn a_unit_of_other_code_is_stale_and_the_policy_decides() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path();
        let s = store(out, false, StalePolicy::Redo);
        s.run("u", 7, &fp(1), |_| Ok(Value { value: 1 })).unwrap();
        assert_eq!(s.state("u", 7, &fp(1)).unwrap(), UnitState::Current);
        assert_eq!(s.state("u", 7, &fp(2)).unwrap(), UnitState::Stale);
        assert_eq!(s.state("v", 7, &fp(2)).unwrap(), UnitState::Missing);
        // refuse: an error naming the file and both fingerprints.
        let refuse = store(out, false, StalePolicy::Refuse);
        let err = refuse.run::<Value>("u", 7, &fp(2), |_| anyhow::bail!("not run")).unwrap_err();
        let err = format!("{err:#}");
        assert!(
            err.contains("summary.json") && err.contains("v1:") && err.contains("v2:"),
            "{err}"
        );
        // flag: used, marked stale, with the provenance it records.
        let flag = store(out, false, StalePolicy::Flag);
        let unit = flag.run::<Value>("u", 7, &fp(2), |_| anyhow::bail!("not run")).unwrap();
        assert!(unit.cached && unit.stale);
        assert_eq!(unit.provenance.unwrap().fingerprint, fp(1));
        // redo: computed again under the current fingerprint.
        let unit = s.run("u", 7, &fp(2), |_| Ok(Value { value: 2 })).unwrap();
        assert!(!unit.cached && !unit.stale && unit.summary.value == 2);
        assert_eq!(s.state("u", 7, &fp(2)).unwrap(), UnitState::Current);
    }

    #[test]
    fn a_unit_without_provenance_is_read_as_stale() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path();
        let s = store(out, false, StalePolicy::Flag);
        std::fs::create_dir_all(s.dir("old", 3)).unwrap();
        // Written before units recorded their provenance, and of an older summary shape.
        let record = r#"{"name": "old", "key": "0000000000000003", "seconds": 1.0,
                         "summary": {"value": 5, "dropped": true}}"#;
        std::fs::write(s.dir("old", 3).join("summary.json"), record).unwrap();
        assert_eq!(s.state("old", 3, &fp(1)).unwrap(), UnitState::Stale);
        let unit = s.run::<Value>("old", 3, &fp(1), |_| anyhow::bail!("not run")).unwrap();
        assert!(unit.stale && unit.provenance.is_none() && unit.summary.value == 5);
        let record = unit.record("old");
        assert!(record.stale && record.provenance.is_none());
        let redo = store(out, false, StalePolicy::Redo);
        let unit = redo.run("old", 3, &fp(1), |_| Ok(Value { value: 6 })).unwrap();
        assert!(!unit.stale && unit.provenance.is_some());
    }
}
