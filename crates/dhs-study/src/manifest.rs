//! The manifest of a `reproduce-paper` run: git revision, host, code fingerprints, config
//! hashes, seeds, and every unit with its timing and provenance.

use serde::Serialize;
use study_runner::{Fingerprint, GitState, UnitRecord};

use super::Run;

/// The manifest written to `OUT/manifest.json` at the end of every run.
#[derive(Serialize)]
pub(crate) struct Manifest {
    pub(crate) format: &'static str,
    pub(crate) profile: String,
    /// The revision of this build (each unit records the one that computed it).
    pub(crate) git_revision: String,
    pub(crate) git_dirty: bool,
    /// Stage name -> its code fingerprint in this build.
    pub(crate) fingerprints: std::collections::BTreeMap<String, Fingerprint>,
    pub(crate) host: Host,
    /// Config file (path relative to the workspace) -> content hash.
    pub(crate) config_hashes: std::collections::BTreeMap<String, String>,
    pub(crate) seeds: Vec<u64>,
    pub(crate) units: Vec<UnitRecord>,
    pub(crate) total_seconds: f64,
}

impl Manifest {
    /// The manifest of a finished `run` of `profile` on this host, with the config hashes and
    /// seeds the study names.
    pub(crate) fn of_run(
        profile: &str,
        git: &GitState,
        run: Run,
        config_hashes: std::collections::BTreeMap<String, String>,
        seeds: Vec<u64>,
        total_seconds: f64,
    ) -> Manifest {
        Manifest {
            format: "dhs-reproduce/1",
            profile: profile.to_string(),
            git_revision: git.revision.clone(),
            git_dirty: git.dirty,
            fingerprints: run
                .fingerprints
                .iter()
                .map(|(s, f)| (s.name().to_string(), f.clone()))
                .collect(),
            host: Host::current(),
            config_hashes,
            seeds,
            units: run.units,
            total_seconds,
        }
    }
}

/// The machine a run happened on.
#[derive(Serialize)]
pub(crate) struct Host {
    pub(crate) hostname: String,
    pub(crate) os: &'static str,
    pub(crate) arch: &'static str,
    pub(crate) cpus: usize,
}

impl Host {
    pub(crate) fn current() -> Host {
        let hostname = std::fs::read_to_string("/etc/hostname")
            .map(|s| s.trim().to_string())
            .ok()
            .filter(|s| !s.is_empty())
            .or_else(|| std::env::var("HOSTNAME").ok())
            .unwrap_or_else(|| "unknown".to_string());
        Host {
            hostname,
            os: std::env::consts::OS,
            arch: std::env::consts::ARCH,
            cpus: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        }
    }
}
