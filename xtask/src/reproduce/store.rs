//! The artefact store of `reproduce-paper`: every unit of work (a stage, or one training of
//! the grid) writes into a directory keyed by a hash of its inputs.
//!
//! A unit named `name` with key `k` lives in `OUT/<name>-<k as 16 hex digits>/`. It is built
//! in a temporary sibling directory and renamed into place when complete, so an interrupted
//! run leaves at most one temporary directory behind (removed by the next run) and never a
//! half-written unit. A re-run finds the keyed directory and skips the work; `--force`
//! deletes it first. Each unit records what it computed in `summary.json`.

use std::path::{Path, PathBuf};

use anyhow::Context;

use crate::fsutil::write_atomic;

/// 64-bit FNV-1a over a sequence of byte strings (each length-prefixed, so
/// `["ab","c"]` and `["a","bc"]` differ). Not cryptographic: it keys caches.
#[derive(Clone)]
pub(crate) struct KeyHasher(u64);

impl KeyHasher {
    pub(crate) fn new(namespace: &str) -> KeyHasher {
        let mut h = KeyHasher(0xcbf2_9ce4_8422_2325);
        h.bytes(namespace.as_bytes());
        h
    }

    fn raw(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }

    /// Adds one length-prefixed field.
    pub(crate) fn bytes(&mut self, bytes: &[u8]) -> &mut Self {
        self.raw(&(bytes.len() as u64).to_le_bytes());
        self.raw(bytes);
        self
    }

    /// Adds a string field.
    pub(crate) fn str(&mut self, s: &str) -> &mut Self {
        self.bytes(s.as_bytes())
    }

    pub(crate) fn finish(&self) -> u64 {
        self.0
    }
}

/// Hash of one byte string, as 16 hex digits (for manifests).
pub(crate) fn hash_hex(bytes: &[u8]) -> String {
    let mut h = KeyHasher::new("content");
    h.bytes(bytes);
    format!("{:016x}", h.finish())
}

/// What happened to a unit of work.
pub(crate) struct Unit {
    /// Final directory of the unit.
    pub(crate) dir: PathBuf,
    /// Its `summary.json`.
    pub(crate) summary: serde_json::Value,
    /// Whether it was found done (true) or computed now (false).
    pub(crate) cached: bool,
    /// Wall time of the computation now, or the recorded one when cached, in seconds.
    pub(crate) seconds: f64,
}

/// Runs `work` in a fresh directory unless the unit `name`/`key` is already done.
///
/// `work` gets the (temporary) directory to write into and returns the unit's summary.
pub(crate) fn run_unit(
    out: &Path,
    name: &str,
    key: u64,
    force: bool,
    work: impl FnOnce(&Path) -> anyhow::Result<serde_json::Value>,
) -> anyhow::Result<Unit> {
    let dir = out.join(format!("{name}-{key:016x}"));
    let summary_path = dir.join("summary.json");
    if force && dir.exists() {
        std::fs::remove_dir_all(&dir)
            .with_context(|| format!("{}: cannot remove for --force", dir.display()))?;
    }
    if summary_path.exists() {
        let text = std::fs::read_to_string(&summary_path)
            .with_context(|| format!("{}: cannot read", summary_path.display()))?;
        let stored: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("{}: not valid JSON", summary_path.display()))?;
        let seconds = stored["seconds"].as_f64().unwrap_or(0.0);
        return Ok(Unit { dir, summary: stored["summary"].clone(), cached: true, seconds });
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
    let record = serde_json::json!({"name": name, "key": format!("{key:016x}"),
                                    "seconds": seconds, "summary": summary});
    write_atomic(&tmp.join("summary.json"), serde_json::to_string_pretty(&record)?.as_bytes())?;
    if dir.exists() {
        std::fs::remove_dir_all(&dir)
            .with_context(|| format!("{}: cannot replace", dir.display()))?;
    }
    std::fs::rename(&tmp, &dir)
        .with_context(|| format!("{}: cannot move into place", dir.display()))?;
    Ok(Unit { dir, summary, cached: false, seconds })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_fields_are_length_prefixed() {
        let a = KeyHasher::new("x").str("ab").str("c").finish();
        let b = KeyHasher::new("x").str("a").str("bc").finish();
        assert_ne!(a, b);
        assert_eq!(a, KeyHasher::new("x").str("ab").str("c").finish());
    }

    #[test]
    fn a_done_unit_is_skipped_and_force_redoes_it() {
        let out = std::env::temp_dir().join(format!("dhs-store-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let mut calls = 0;
        for (force, expect_cached) in [(false, false), (false, true), (true, false)] {
            let unit = run_unit(&out, "stage", 42, force, |dir| {
                calls += 1;
                std::fs::write(dir.join("a.txt"), "x")?;
                Ok(serde_json::json!({"value": 1}))
            })
            .unwrap();
            assert_eq!(unit.cached, expect_cached);
            assert_eq!(unit.summary["value"], 1);
            assert!(unit.dir.join("a.txt").exists());
        }
        assert_eq!(calls, 2);
        // A failing unit leaves nothing in place.
        let err = run_unit(&out, "broken", 1, false, |_| anyhow::bail!("boom"));
        assert!(err.is_err());
        assert!(!out.join(format!("broken-{:016x}", 1)).exists());
        std::fs::remove_dir_all(&out).unwrap();
    }
}
