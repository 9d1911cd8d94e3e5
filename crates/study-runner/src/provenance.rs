//! Which code computed a unit: its stage's code fingerprint and the git state of the build.

use std::process::Command;

use anyhow::bail;
use serde::{Deserialize, Serialize};

use crate::key::KeyHasher;

/// The code a stage runs: its version and the hash of its source files.
///
/// Built from a table of `(path, content hash)` of every source file of the build (a build
/// script generates it, so it is the code this binary was compiled from) and the path
/// prefixes the stage runs (`crates/dhs-sim/`, `xtask/src/train.rs`, ...). Two builds give
/// the same fingerprint for a stage exactly when the stage's version and every file under its
/// prefixes are the same; a unit computed under another fingerprint is stale.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fingerprint {
    /// The stage's version: bumped when what a unit means changes without its code changing.
    pub stage_version: u32,
    /// SHA-256 (64 hex digits) of the sorted `(path, content hash)` pairs under `prefixes`.
    pub sources: String,
    /// The path prefixes hashed.
    pub prefixes: Vec<String>,
    /// How many source files the hash covers.
    pub files: usize,
}

impl Fingerprint {
    /// The fingerprint of a stage of version `stage_version` that runs the files of `table`
    /// under `prefixes`. An error when a prefix matches no file (a stale list).
    pub fn new(
        stage_version: u32,
        table: &[(&str, &str)],
        prefixes: &[&str],
    ) -> anyhow::Result<Fingerprint> {
        let mut picked: Vec<(&str, &str)> = Vec::new();
        for prefix in prefixes {
            let before = picked.len();
            picked.extend(table.iter().filter(|(p, _)| p.starts_with(prefix)).copied());
            if picked.len() == before {
                bail!("code fingerprint: no source file under `{prefix}`");
            }
        }
        picked.sort_unstable();
        picked.dedup();
        let mut h = KeyHasher::new("sources");
        for (path, hash) in &picked {
            h.str(path).str(hash);
        }
        Ok(Fingerprint {
            stage_version,
            sources: h.finish_hex(),
            prefixes: prefixes.iter().map(|p| p.to_string()).collect(),
            files: picked.len(),
        })
    }

    /// The first 12 hex digits of the sources hash, with the version: `v2:0123456789ab`.
    pub fn short(&self) -> String {
        format!("v{}:{}", self.stage_version, &self.sources[..self.sources.len().min(12)])
    }
}

/// `git rev-parse HEAD` and whether the work tree differed from it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct GitState {
    /// The commit, 40 hex digits, or `unknown` outside a checkout.
    pub revision: String,
    /// Changed, staged or untracked files that `.gitignore` does not exclude.
    pub dirty: bool,
}

impl GitState {
    /// The state of the checkout in the working directory.
    pub fn current() -> GitState {
        let revision = Command::new("git")
            .args(["rev-parse", "HEAD"])
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
            .unwrap_or_else(|| "unknown".to_string());
        let dirty = Command::new("git")
            .args(["status", "--porcelain", "--untracked-files=normal"])
            .output()
            .ok()
            .filter(|o| o.status.success())
            .is_some_and(|o| !o.stdout.is_empty());
        GitState { revision, dirty }
    }

    /// The first 12 digits of the revision, with `+dirty` for a dirty work tree.
    pub fn short(&self) -> String {
        let rev = &self.revision[..self.revision.len().min(12)];
        if self.dirty { format!("{rev}+dirty") } else { rev.to_string() }
    }
}

/// What computed a unit: recorded in its `summary.json` and in the manifest.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// The git revision of the build that computed the unit.
    pub git_revision: String,
    /// Whether that build's work tree was dirty.
    pub git_dirty: bool,
    /// The code fingerprint of the unit's stage in that build.
    pub fingerprint: Fingerprint,
}

impl Provenance {
    /// The git state of this provenance.
    pub fn git(&self) -> GitState {
        GitState { revision: self.git_revision.clone(), dirty: self.git_dirty }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TABLE: [(&str, &str); 3] = [
        ("crates/a/src/lib.rs", "11"),
        ("crates/a/Cargo.toml", "22"),
        ("crates/b/src/lib.rs", "33"),
    ];

    #[test]
    fn a_fingerprint_covers_its_prefixes_only() {
        let a = Fingerprint::new(1, &TABLE, &["crates/a/"]).unwrap();
        assert_eq!(a.files, 2);
        // A change outside the prefixes keeps it, one inside changes it, as does the version.
        let mut table = TABLE;
        table[2].1 = "34";
        assert_eq!(Fingerprint::new(1, &table, &["crates/a/"]).unwrap(), a);
        table[0].1 = "12";
        assert_ne!(Fingerprint::new(1, &table, &["crates/a/"]).unwrap().sources, a.sources);
        assert_ne!(Fingerprint::new(2, &TABLE, &["crates/a/"]).unwrap(), a);
        // Overlapping prefixes count a file once; an unknown prefix is an error.
        let both = Fingerprint::new(1, &TABLE, &["crates/", "crates/a/src/"]).unwrap();
        assert_eq!(both.files, 3);
        let err = Fingerprint::new(1, &TABLE, &["crates/c/"]).unwrap_err().to_string();
        assert!(err.contains("crates/c/"), "{err}");
    }
}
