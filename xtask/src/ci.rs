//! `cargo xtask ci`: the CI gate, cheapest checks first (fmt, clippy, tests, the doc check, the
//! Python package in a fresh virtual environment, the library example, then the three quick
//! profiles: the paper's, the city-scale and the season study).
//!
//! The steps are [`STEPS`], the same command lines as `.ci/run` runs (a tidy test checks that
//! the two lists are equal), so that CI and a developer's `cargo xtask ci` run the same checks.

use std::process::Command;

use anyhow::{Context, bail};

/// Options of `cargo xtask ci`.
#[derive(clap::Args)]
pub(crate) struct CiArgs {
    /// Stop after the checks that build and test the code (fmt, clippy, tests, the examples,
    /// the doc check): skip the steps that run the quick profiles of the studies.
    #[arg(long)]
    no_studies: bool,
}

/// The gate's command lines, in order, as `.ci/run` has them. `$tmp` is a fresh temporary
/// directory of the run. The steps from the first `reproduce-paper` on are the studies'
/// (skipped by `--no-studies`).
pub(crate) const STEPS: &[&str] = &[
    "cargo fmt --all -- --check",
    "cargo clippy --workspace --all-targets -- -D warnings",
    "cargo test --workspace",
    "RUSTDOCFLAGS=\"-D warnings\" cargo doc --workspace --no-deps",
    "python3 -m venv \"$tmp/venv\"",
    "\"$tmp/venv/bin/pip\" install --quiet . pytest mypy",
    "\"$tmp/venv/bin/mypy\"",
    "\"$tmp/venv/bin/pytest\" -q python/tests",
    "\"$tmp/venv/bin/python\" python/examples/quickstart.py --epochs 20",
    "cargo run --release -p dhs-control --example quickstart",
    "cargo xtask reproduce-paper --quick --out \"$tmp/results\" --docs \"$tmp/docs\"",
    "test -s \"$tmp/docs/results.md\"",
    "test -s \"$tmp/results/manifest.json\"",
    "cargo xtask reproduce-paper --quick --study configs/reproduce/city150.toml --out \"$tmp/city\" --docs \"$tmp/city/docs\"",
    "test -s \"$tmp/city/docs/scale_study.md\"",
    "cargo xtask reproduce-paper --quick --study configs/reproduce/season.toml --out \"$tmp/season\" --docs \"$tmp/season/docs\"",
    "test -s \"$tmp/season/docs/season_study.md\"",
];

/// The command lines of `.ci/run` that are steps of the gate: every line that is not blank,
/// a comment, or the script's own set-up (`set`, `cd`, the temporary directory and its trap).
#[cfg(test)]
pub(crate) fn script_steps(script: &str) -> Vec<&str> {
    script
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .filter(|l| {
            !(l.starts_with("set ")
                || l.starts_with("cd ")
                || l.starts_with("tmp=")
                || l.starts_with("trap "))
        })
        .collect()
}

pub(crate) fn run(args: CiArgs) -> anyhow::Result<()> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .context("xtask lies inside the workspace")?;
    let tmp = std::env::temp_dir().join(format!("dhs-ci-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).with_context(|| format!("{}: cannot create", tmp.display()))?;
    let result = (|| {
        for step in STEPS {
            if args.no_studies && step.starts_with("cargo xtask reproduce-paper") {
                break;
            }
            eprintln!("$ {step}");
            let status = Command::new("bash")
                .args(["-euo", "pipefail", "-c", step])
                .env("tmp", &tmp)
                .current_dir(root)
                .status()
                .with_context(|| format!("running `{step}`"))?;
            if !status.success() {
                bail!("`{step}` failed ({status})");
            }
        }
        Ok(())
    })();
    let _ = std::fs::remove_dir_all(&tmp);
    result
}
