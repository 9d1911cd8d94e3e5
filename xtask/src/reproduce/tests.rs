//! Tests of `reproduce-paper`: the unit keys of the AROMA study stay those of the runs before
//! the study file existed, and the default study is the paper's grid.

use std::path::Path;

use super::grid::{GridBudget, grid_key};
use super::study::{DataShare, Profile, Study, normalise};
use super::{data_key, network_key};

/// The workspace root (tests run in `xtask/`).
fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("xtask is inside the workspace")
}

fn quick_profile() -> Profile {
    Profile {
        name: "quick",
        data_samples: 15690,
        data_seed: 1,
        grid: GridBudget { seeds: vec![1], epochs: 150, patience: None },
        control_steps: None,
        expected_minutes: None,
    }
}

/// The key derivation is pinned: these values were computed by the code before the study
/// file existed (commit 2508ec6, hard-coded AROMA paths and budgets) on the same synthetic
/// texts. A change here re-trains every cached unit of earlier runs: bump the namespaces on
/// purpose, never by accident.
#[test]
fn unit_keys_are_those_of_the_hard_coded_runner() {
    let (net, mprbs, cfg) = ("network text", "mprbs text", "config text");
    let quick = quick_profile();
    assert_eq!(format!("{:016x}", network_key(&quick, net)), "6c92d4cbd049d5b8");
    let dk = data_key(&quick, net, mprbs);
    assert_eq!(format!("{dk:016x}"), "63a3e229424d887b");
    let k = grid_key("pi_gru_54", cfg, net, dk, 1, &quick.grid);
    assert_eq!(format!("{k:016x}"), "b5e8573a9b5e46ec");
    let full = GridBudget { seeds: vec![1, 2, 3], epochs: 1000, patience: Some(200) };
    let k = grid_key("pi_gru_54", cfg, net, dk, 3, &full);
    assert_eq!(format!("{k:016x}"), "98b4a0a756bb5e12");
}

/// The default study reads exactly the files and budgets the hard-coded runner read, so with
/// the pinned derivation above its keys are unchanged: network `configs/aroma.toml`, MPRBS
/// `configs/data/aroma_mprbs.toml`, grid entry `<name>` = `configs/train/<name>.toml` in the
/// order of the old `GRID` (9 entries since `pi_gru_30_paper`), profiles named `quick`/`full` with 15690 samples of seed 1.
#[test]
fn the_default_study_is_the_papers_grid() {
    let old = [
        "gru_54",
        "pi_gru_54",
        "gru_90",
        "pi_gru_90",
        "gru_30",
        "pi_gru_30",
        "pi_gru_30_paper",
        "gru_54_half",
        "pi_gru_54_half",
    ];
    for quick in [true, false] {
        let study = Study::read(&root().join(super::study::DEFAULT_STUDY), quick).unwrap();
        let text = |p: &str| std::fs::read_to_string(root().join(p)).unwrap();
        assert_eq!(study.network_text, text("configs/aroma.toml"));
        assert_eq!(study.mprbs_text, text("configs/data/aroma_mprbs.toml"));
        assert_eq!(study.network_path, root().join("configs/aroma.toml"));
        assert_eq!(study.scenario_path, root().join("configs/control/aroma_day.toml"));
        let names: Vec<&str> = study.grid.iter().map(|g| g.name.as_str()).collect();
        assert_eq!(names, old);
        for e in &study.grid {
            assert_eq!(e.config_text, text(&format!("configs/train/{}.toml", e.name)));
            let half = e.name.ends_with("_half");
            assert_eq!(e.data, if half { DataShare::Half } else { DataShare::Full });
        }
        for e in &study.grid {
            // Network and data share of every train config agree with the study.
            super::grid::check_entry(e, &study, 15690).unwrap();
            // The other share is an error naming the entry and the field.
            let mut wrong = e.clone();
            wrong.data = if e.data == DataShare::Full { DataShare::Half } else { DataShare::Full };
            let err = format!("{:#}", super::grid::check_entry(&wrong, &study, 15690).unwrap_err());
            assert!(err.contains(&e.name) && err.contains("split.samples"), "{err}");
        }
        let net = dhs_graph::Network::from_toml_str(&study.network_text).unwrap();
        super::check_scenario(&study, &net).unwrap();
        let p = &study.profile;
        assert_eq!(p.name, if quick { "quick" } else { "full" });
        assert_eq!((p.data_samples, p.data_seed), (15690, 1));
        assert_eq!(p.control_steps, None);
        let labels: Vec<&str> = study.control.iter().map(|c| c.label.as_str()).collect();
        assert_eq!(
            labels,
            [
                "NMPC (30-state PI-GRU)",
                "NMPC (54-state GRU)",
                "NMPC (54-state PI-GRU)",
                "NMPC (90-state GRU)",
                "NMPC (90-state PI-GRU)",
                "rule-based (T0s = 75 °C)"
            ]
        );
    }
}

#[test]
fn paths_are_normalised_lexically() {
    assert_eq!(
        normalise(Path::new("configs/reproduce/../aroma.toml")),
        Path::new("configs/aroma.toml")
    );
    assert_eq!(normalise(Path::new("./a/./b/../../c")), Path::new("c"));
    assert_eq!(normalise(Path::new("../x/../y")), Path::new("../y"));
    assert_eq!(normalise(Path::new("/a/../../b")), Path::new("/b"));
}

/// A study with an unknown field, or an entry that is not in the grid, is an error naming it.
#[test]
fn bad_studies_are_errors_naming_the_field() {
    let dir = std::env::temp_dir().join(format!("dhs-study-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good = std::fs::read_to_string(root().join(super::study::DEFAULT_STUDY)).unwrap();
    let base = root().join("configs/reproduce");
    let cases = [
        (good.replace("paper = true", "paper = true\ncolour = 1"), "colour"),
        (good.replace("model = \"gru_54\"", "model = \"gru_55\""), "gru_55"),
        (good.replace("seeds = [1]\n", "seeds = []\n"), "seeds"),
    ];
    for (i, (text, needle)) in cases.iter().enumerate() {
        // Same directory as the real study, so that its relative paths resolve.
        let path = base.join(format!(".test-study-{}-{i}.toml", std::process::id()));
        std::fs::write(&path, text).unwrap();
        let err = Study::read(&path, true).err().map(|e| format!("{e:#}"));
        std::fs::remove_file(&path).unwrap();
        let err = err.expect("an error");
        assert!(err.contains(needle), "{err}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `ReproduceArgs::new` (what the tests call) is the command line's defaults.
#[test]
fn the_library_defaults_are_the_command_lines() {
    use clap::Parser;
    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: super::ReproduceArgs,
    }
    for (argv, quick) in [(vec!["x", "--quick"], true), (vec!["x"], false)] {
        assert_eq!(Cli::parse_from(argv).args, super::ReproduceArgs::new(quick));
    }
}
