//! The manifest of a `reproduce-paper` run: git revision, host, config hashes, seeds, timings.

use std::process::Command;

use serde::Serialize;

/// One unit of work as the manifest records it.
#[derive(Serialize)]
pub(crate) struct UnitRecord {
    pub(crate) stage: String,
    pub(crate) unit: String,
    pub(crate) dir: String,
    pub(crate) cached: bool,
    pub(crate) seconds: f64,
}

/// The manifest written to `OUT/manifest.json` at the end of every run.
#[derive(Serialize)]
pub(crate) struct Manifest {
    pub(crate) format: &'static str,
    pub(crate) profile: String,
    pub(crate) git_revision: String,
    pub(crate) git_dirty: bool,
    pub(crate) host: Host,
    /// Config file (path relative to the workspace) -> content hash.
    pub(crate) config_hashes: std::collections::BTreeMap<String, String>,
    pub(crate) seeds: Vec<u64>,
    pub(crate) units: Vec<UnitRecord>,
    pub(crate) total_seconds: f64,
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

/// `git rev-parse HEAD` and whether the work tree differs from it (changed, staged or
/// untracked files that `.gitignore` does not exclude); "unknown" outside a checkout.
pub(crate) fn git_state() -> (String, bool) {
    let rev = Command::new("git")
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
    (rev, dirty)
}
