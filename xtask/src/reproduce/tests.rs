//! Tests of `reproduce-paper`: the unit keys are pinned, the default study is the paper's grid
//! and bad studies are errors naming the field.

use std::path::Path;

use super::grid::{GridBudget, grid_key};
use super::stages::{data_key, network_key};
use super::study::{DataShare, Profile, Study, normalise};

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
        robustness_steps: None,
        selection_seeds: vec![1],
        expected_minutes: None,
    }
}

/// The key derivation is pinned on synthetic texts (SHA-256 over the length-prefixed fields of
/// `crate::hash`, first 8 bytes): a change here re-trains every cached unit of earlier runs, so
/// change the fields or bump the namespaces on purpose, never by accident.
#[test]
fn unit_keys_are_pinned() {
    let (net, mprbs, cfg) = ("network text", "mprbs text", "config text");
    let quick = quick_profile();
    assert_eq!(format!("{:016x}", network_key(&quick, net)), "9d4d4cc658b78ddb");
    let dk = data_key(&quick, net, mprbs);
    assert_eq!(format!("{dk:016x}"), "cfd06418dae7be7e");
    let k = grid_key("pi_gru_54", cfg, net, dk, 1, &quick.grid);
    assert_eq!(format!("{k:016x}"), "a00dfd1d8808acd3");
    let full = GridBudget { seeds: vec![1, 2, 3], epochs: 1000, patience: Some(200) };
    let k = grid_key("pi_gru_54", cfg, net, dk, 3, &full);
    assert_eq!(format!("{k:016x}"), "7b09b367ba4f7c49");
}

/// The default study reads the paper's files and budgets: network `configs/aroma.toml`, MPRBS
/// `configs/data/aroma_mprbs.toml`, grid entry `<name>` = `configs/train/<name>.toml` in table
/// order (9 entries), profiles named `quick`/`full` with 15690 samples of seed 1, and the
/// paper's numbers for every grid entry.
#[test]
fn the_default_study_is_the_papers_grid() {
    let expected = [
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
        assert_eq!(names, expected);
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
        let paper = study.paper.as_ref().expect("the AROMA study has a [paper] section");
        assert_eq!(paper.grid.len(), expected.len());
        assert_eq!(study.paper_model("pi_gru_54").unwrap().sizes_text(), "[6,6,6,8,12,16]");
        assert_eq!(study.paper_control(None).and_then(|p| p.cost_eur), Some(936.8));
        let net = dhs_graph::Network::from_toml_str(&study.network_text).unwrap();
        super::control_stage::check_scenario(&study, &net).unwrap();
        // The model selection: eight models of 54 states (the 6-layer LSTM 60), the 6-layer
        // GRU and the PI-GRU being grid configs, with Adam and RMSProp.
        let shapes = super::selection::check(&study, 15690).unwrap();
        let sel = study.selection.as_ref().expect("the AROMA study has a model selection");
        let kinds: Vec<(pi_rnn::ModelKind, usize)> =
            shapes.iter().map(|s| (s.kind, s.layers)).collect();
        use pi_rnn::ModelKind::{Gru, Lstm, PiGru, PiLstm};
        assert_eq!(
            kinds,
            [
                (Gru, 1),
                (Gru, 3),
                (Gru, 6),
                (Lstm, 1),
                (Lstm, 3),
                (Lstm, 6),
                (PiGru, 1),
                (PiLstm, 1)
            ]
        );
        let names: Vec<&str> = sel.optimizers.iter().map(|o| o.name.as_str()).collect();
        assert_eq!(names, ["adam", "rmsprop"]);
        assert_eq!(sel.models[2].config_text, text("configs/train/gru_54.toml"));
        assert_eq!(sel.models[6].config_text, text("configs/train/pi_gru_54.toml"));
        let p = &study.profile;
        assert_eq!(p.selection_seeds, if quick { vec![1] } else { vec![1, 2, 3] });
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
    let good = std::fs::read_to_string(root().join(super::study::DEFAULT_STUDY)).unwrap();
    let base = root().join("configs/reproduce");
    let cases = [
        (good.replace("[paper]\n", "[paper]\ncolour = 1\n"), "colour"),
        (good.replace("[paper.grid.gru_30]\n", "[paper.grid.gru_30]\nfitt = 1\n"), "fitt"),
        (good.replace("[paper.grid.gru_30]", "[paper.grid.gru_31]"), "gru_31"),
        (good.replace("model = \"gru_54\"", "model = \"gru_55\""), "gru_55"),
        (good.replace("seeds = [1]\n", "seeds = []\n"), "seeds"),
        (good.replace("seeds = [1]\n", "seeds = [1]\nselection_seeds = 2\n"), "selection_seeds"),
        (good.replace("lr = 0.003, alpha", "lr = -1.0, alpha"), "rmsprop"),
        (good.replace("name = \"lstm_3x9\"", "name = \"lstm_1x27\""), "lstm_1x27"),
    ];
    for (text, needle) in &cases {
        // Same directory as the real study, so that its relative paths resolve; removed on drop.
        let file = tempfile::Builder::new()
            .prefix(".test-study-")
            .suffix(".toml")
            .tempfile_in(&base)
            .unwrap();
        std::fs::write(file.path(), text).unwrap();
        let err = Study::read(file.path(), true).err().map(|e| format!("{e:#}"));
        let err = err.expect("an error");
        assert!(err.contains(needle), "{err}");
    }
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

/// The quick profile keeps its documents beside its artefacts (the committed `docs/` stays
/// untouched); the full profile writes `docs/`; `--docs` chooses for either.
#[test]
fn the_quick_profile_does_not_write_the_committed_docs() {
    let out = Path::new("results/quick");
    let quick = super::ReproduceArgs::new(true);
    assert_eq!(super::docs_dir(&quick, out), Path::new("results/quick/docs"));
    let full = super::ReproduceArgs::new(false);
    assert_eq!(super::docs_dir(&full, Path::new("results/full")), Path::new("docs"));
    for args in [quick, full] {
        let chosen = super::ReproduceArgs { docs: Some("elsewhere".into()), ..args };
        assert_eq!(super::docs_dir(&chosen, out), Path::new("elsewhere"));
    }
}

/// Documents show paths inside the workspace relative to its root, never the machine's
/// absolute path; a path outside stays as given.
#[test]
fn documents_show_workspace_relative_paths() {
    let study = root().join("tests/fixtures/tiny/study.toml");
    assert_eq!(super::shown(&study), "tests/fixtures/tiny/study.toml");
    assert_eq!(super::shown(Path::new("configs/aroma.toml")), "configs/aroma.toml");
    let outside = Path::new("/nonexistent-root/results");
    assert_eq!(super::shown(outside), "/nonexistent-root/results");
}
