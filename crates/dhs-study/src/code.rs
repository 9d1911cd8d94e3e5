//! The code fingerprint of every stage of the study: its version and the hash of the sources
//! it runs (`study_runner::Fingerprint`).
//!
//! The source table is generated at build time by `crates/dhs-study/build.rs` (every `.rs` file of the
//! workspace's crates and of xtask, their `Cargo.toml` and `Cargo.lock`). A stage's code is
//! the library crates it calls and the runner files that drive them, including those of the
//! stages upstream of it: a grid unit is as stale as the simulator that made its data. A
//! unit computed under another fingerprint is stale (`--stale`).

use study_runner::Fingerprint;

include!(concat!(env!("OUT_DIR"), "/sources.rs"));

/// The stages whose units the store keeps.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum Stage {
    Network,
    Data,
    Grid,
    Selection,
    Physics,
    Linear,
    FidelityData,
    Fidelity,
    Control,
    Robustness,
    SeasonData,
    SeasonModel,
    SeasonControl,
}

const GRAPH: &[&str] = &[
    "Cargo.lock",
    "crates/dhs-graph/",
    "crates/dhs-cli/src/graph.rs",
    "crates/dhs-cli/src/figures.rs",
    "crates/dhs-study/src/stages.rs",
];
const SIM: &[&str] = &[
    "crates/dhs-signals/",
    "crates/dhs-sim/",
    "crates/dhs-cli/src/csvio.rs",
    "crates/dhs-cli/src/generate_data.rs",
];
const TRAIN: &[&str] = &[
    "crates/rnn-core/",
    "crates/pi-rnn/",
    "crates/dhs-cli/src/train",
    "crates/dhs-study/src/grid.rs",
];
const CONTROL: &[&str] = &[
    "crates/nmpc/",
    "crates/dhs-control/",
    "crates/dhs-cli/src/control/",
    "crates/dhs-study/src/control_stage.rs",
];
/// The season study's units: its runner (not its document, `season/report.rs`).
const SEASON: &[&str] = &["crates/dhs-study/src/season.rs"];

impl Stage {
    /// Every stage, in plan order.
    pub(crate) const ALL: [Stage; 13] = [
        Stage::Network,
        Stage::Data,
        Stage::Grid,
        Stage::Selection,
        Stage::Physics,
        Stage::Linear,
        Stage::FidelityData,
        Stage::Fidelity,
        Stage::Control,
        Stage::Robustness,
        Stage::SeasonData,
        Stage::SeasonModel,
        Stage::SeasonControl,
    ];

    /// The stage's name: the first part of its units' names.
    pub(crate) fn name(self) -> &'static str {
        match self {
            Stage::Network => "network",
            Stage::Data => "data",
            Stage::Grid => "grid",
            Stage::Selection => "selection",
            Stage::Physics => "physics",
            Stage::Linear => "linear",
            Stage::FidelityData => "fidelity-data",
            Stage::Fidelity => "fidelity",
            Stage::Control => "control",
            Stage::Robustness => "robustness",
            Stage::SeasonData => "season-data",
            Stage::SeasonModel => "season-model",
            Stage::SeasonControl => "season-control",
        }
    }

    /// The stage of a unit name (`grid-gru-seed1` -> grid).
    pub(crate) fn of_unit(name: &str) -> Option<Stage> {
        // The longest name first: `fidelity-data-…` before `fidelity-…`.
        let mut all = Stage::ALL;
        all.sort_by_key(|s| std::cmp::Reverse(s.name().len()));
        all.into_iter().find(|s| name == s.name() || name.starts_with(&format!("{}-", s.name())))
    }

    /// The stage's version: bump it when the meaning of its units changes without a change
    /// of the code it runs (a changed job spec re-keys instead).
    fn version(self) -> u32 {
        1
    }

    /// The source path prefixes of the stage's code (module doc).
    pub(crate) fn code(self) -> Vec<&'static str> {
        let own: &[&str] = match self {
            Stage::Network => return GRAPH.to_vec(),
            Stage::Data => &[],
            Stage::Grid => TRAIN,
            Stage::Selection => &["crates/dhs-study/src/selection.rs"],
            Stage::Physics => &["crates/dhs-study/src/physics.rs"],
            Stage::Linear => &["crates/dhs-study/src/linear.rs"],
            Stage::FidelityData => &["crates/dhs-study/src/fidelity.rs"],
            Stage::Fidelity => &["crates/dhs-study/src/fidelity.rs"],
            Stage::Control => CONTROL,
            Stage::Robustness => &["crates/dhs-study/src/robustness.rs"],
            Stage::SeasonData | Stage::SeasonModel | Stage::SeasonControl => SEASON,
        };
        let upstream: &[&[&str]] = match self {
            Stage::Network | Stage::Data | Stage::FidelityData | Stage::Grid => &[],
            Stage::Selection | Stage::Physics | Stage::Linear | Stage::Fidelity => &[TRAIN],
            Stage::Control => &[TRAIN],
            Stage::Robustness => &[TRAIN, CONTROL],
            Stage::SeasonData => &[],
            Stage::SeasonModel => &[TRAIN],
            Stage::SeasonControl => &[TRAIN, CONTROL],
        };
        let mut code = GRAPH.to_vec();
        code.extend(SIM);
        for part in upstream {
            code.extend(*part);
        }
        code.extend(own);
        code
    }

    /// The stage's fingerprint in this build.
    pub(crate) fn fingerprint(self) -> anyhow::Result<Fingerprint> {
        Fingerprint::new(self.version(), SOURCES, &self.code())
    }
}

/// The key of a unit of `stage` whose inputs are `spec` (`study_runner::unit_key`).
pub(crate) fn key(stage: Stage, spec: &impl serde::Serialize) -> u64 {
    // The specs are structs of strings, numbers and options: their JSON form always exists.
    study_runner::unit_key(stage.name(), spec).expect("a job spec serialises to JSON")
}

/// The content hash of a text a spec names (64 hex digits).
pub(crate) fn text_hash(text: &str) -> String {
    study_runner::hash_hex(&[text.as_bytes()])
}

/// The fingerprints of every stage in this build.
pub(crate) fn fingerprints() -> anyhow::Result<std::collections::BTreeMap<Stage, Fingerprint>> {
    Stage::ALL.into_iter().map(|s| Ok((s, s.fingerprint()?))).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_stage_has_a_fingerprint_over_existing_files() {
        // `Fingerprint::new` fails on a prefix that matches no file: no list has rotted.
        let fps = fingerprints().unwrap();
        assert_eq!(fps.len(), Stage::ALL.len());
        assert!(SOURCES.iter().any(|(p, _)| *p == "crates/dhs-sim/src/lib.rs"));
        assert!(SOURCES.iter().any(|(p, _)| *p == "crates/dhs-study/src/code.rs"));
        // A downstream stage covers the code upstream of it.
        let (grid, control) = (&fps[&Stage::Grid], &fps[&Stage::Control]);
        assert!(control.files > grid.files && grid.files > fps[&Stage::Data].files);
        assert_ne!(grid.sources, control.sources);
        for s in Stage::ALL {
            let unit = format!("{}-x-seed1", s.name());
            assert_eq!(Stage::of_unit(&unit), Some(s), "{unit}");
        }
    }
}
