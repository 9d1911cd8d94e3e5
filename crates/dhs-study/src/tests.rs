//! Tests of `reproduce-paper`: the unit keys are pinned, the default study is the paper's grid
//! and bad studies are errors naming the field.

use std::path::Path;

use super::fidelity::{check_topology, fidelity_data_key, fidelity_key};
use super::grid::{GridBudget, grid_key};
use super::stages::{data_key, network_key};
use super::study::{DataShare, GridEntry, Profile, Study, normalise};

/// The workspace root (tests run in `crates/dhs-study/`).
fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .nth(2)
        .expect("the crate is inside the workspace")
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
        fidelity_seeds: vec![1],
        expected_minutes: None,
    }
}

/// The key derivation is pinned on synthetic texts (SHA-256 of the stage name and the
/// canonical JSON of the unit's job spec, `study_runner::unit_key`, first 8 bytes): a change
/// here re-trains every cached unit of earlier runs, so change the spec fields on purpose,
/// never by accident.
#[test]
fn unit_keys_are_pinned() {
    let (net, mprbs, cfg) = ("network text", "mprbs text", "config text");
    let quick = quick_profile();
    // What a grid unit's key holds: the texts' hashes, the data key, seed and budget.
    let spec = super::grid::TrainSpec::new(cfg, net, 0xabc, 1, &quick.grid);
    let json = study_runner::canonical_json(&spec).unwrap();
    assert!(json.starts_with(r#"{"baseline":null,"budget":{"epochs":150,"patience":null},"#));
    assert!(json.contains(r#""data":"0000000000000abc","#) && json.ends_with(r#""seed":1}"#));
    assert!(json.contains(&format!(r#""network":"{}""#, super::code::text_hash(net))));
    assert_eq!(format!("{:016x}", network_key(&quick, net)), "90876c817a7e3674");
    let dk = data_key(&quick, net, mprbs);
    assert_eq!(format!("{dk:016x}"), "061427b61be2ba52");
    let k = grid_key("pi_gru_54", cfg, net, dk, 1, &quick.grid);
    assert_eq!(format!("{k:016x}"), "66dde02b3a887758");
    let full = GridBudget { seeds: vec![1, 2, 3], epochs: 1000, patience: Some(200) };
    let k = grid_key("pi_gru_54", cfg, net, dk, 3, &full);
    assert_eq!(format!("{k:016x}"), "9744b5ea99fd6b7e");
    // Stage 3d: the fidelity data set and one of its trainings.
    let walls = "walls network text";
    let fk = fidelity_data_key(&quick, walls, mprbs, dk);
    assert_eq!(format!("{fk:016x}"), "dafea02f6504898b");
    let k = fidelity_key("pi_gru_54", cfg, net, walls, fk, 1, &quick.grid);
    assert_eq!(format!("{k:016x}"), "43b30f82ff97b6fc");
    let k = fidelity_key("pi_gru_54", cfg, net, walls, fk, 3, &full);
    assert_eq!(format!("{k:016x}"), "8c7fff92d3809b67");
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
        super::control_stage::read_scenario(&study, &net).unwrap();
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
        // Plant fidelity: the GRU and PI-GRU at 30, 54 and 90 states on AROMA with pipe walls,
        // whose topology is the study network's.
        let fid = study.fidelity.as_ref().expect("the AROMA study has a plant-fidelity stage");
        assert_eq!(fid.network_text, text("configs/aroma_walls.toml"));
        assert_eq!(
            fid.entries,
            ["gru_30", "pi_gru_30", "gru_54", "pi_gru_54", "gru_90", "pi_gru_90"]
        );
        assert!(super::fidelity::check(&study, 15690).unwrap().unwrap().pipe_wall().is_some());
        assert_eq!(p.fidelity_seeds, if quick { vec![1] } else { vec![1, 2, 3] });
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
        (good.replace("seeds = [1]\n", "seeds = [1]\nfidelity_seeds = 0\n"), "fidelity_seeds"),
        (good.replace("entries = [\"gru_30\", \"pi_gru_30\",", "entries = [\"gru_31\","), "gru_31"),
        (
            good.replace("entries = [\"gru_30\", \"pi_gru_30\",", "entries = [\"gru_54_half\","),
            "gru_54_half",
        ),
        (
            good.replace("label = \"AROMA with pipe-wall", "labels = \"AROMA with pipe-wall"),
            "labels",
        ),
        (
            good.replace("network = \"../aroma_walls.toml\"", "network = \"../none.toml\""),
            "none.toml",
        ),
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

/// The fidelity network must have the study network's nodes (ids and kinds) and pipes (from,
/// to, in order); a mismatch is an error naming the node or pipe and both files.
#[test]
fn a_fidelity_network_of_another_topology_is_an_error_naming_the_element() {
    let read = |p: &str| std::fs::read_to_string(root().join(p)).unwrap();
    let net = |text: &str| dhs_graph::Network::from_toml_str(text).unwrap();
    let (a, b) = (Path::new("study.toml"), Path::new("walls.toml"));
    let aroma = net(&read("configs/aroma.toml"));
    let walls_text = read("configs/aroma_walls.toml");
    check_topology(&aroma, a, &net(&walls_text), b).unwrap();
    // A pipe with another start.
    let moved = walls_text.replace("from = 7\nto = 5\n", "from = 8\nto = 5\n");
    assert_ne!(moved, walls_text);
    let err = format!("{:#}", check_topology(&aroma, a, &net(&moved), b).unwrap_err());
    assert!(err.contains("pipe 7 is 7 -> 5 in study.toml and 8 -> 5 in walls.toml"), "{err}");
    // A load that became a junction, a node more, a node less (the tiny network).
    let tiny_text = read("tests/fixtures/tiny/network.toml");
    let tiny = net(&tiny_text);
    let junction = tiny_text.replace(
        "id = 1\nkind = \"load\"\ndesign_power_kw = 100.0\nreturn_setpoint_c = 45.0\nmax_flow_kg_s = 0.8\n",
        "id = 1\nkind = \"junction\"\n",
    );
    assert_ne!(junction, tiny_text);
    let err = format!("{:#}", check_topology(&tiny, a, &net(&junction), b).unwrap_err());
    assert!(err.contains("node 1 is a load in study.toml and a junction in walls.toml"), "{err}");
    let longer = format!(
        "{tiny_text}\n[[node]]\nid = 3\nkind = \"load\"\ndesign_power_kw = 50.0\n\
         return_setpoint_c = 45.0\n\n[[pipe]]\nfrom = 2\nto = 3\nlength_m = 100.0\n\
         diameter_m = 0.05\n"
    );
    let longer = net(&longer);
    let err = format!("{:#}", check_topology(&tiny, a, &longer, b).unwrap_err());
    assert!(err.contains("node 3 (load) of walls.toml is not in study.toml"), "{err}");
    let err = format!("{:#}", check_topology(&longer, a, &tiny, b).unwrap_err());
    assert!(err.contains("node 3 (load) of study.toml is missing"), "{err}");
    // The tiny study's own fidelity network passes.
    let tiny_walls = net(&read("tests/fixtures/tiny/network_walls.toml"));
    check_topology(&tiny, a, &tiny_walls, b).unwrap();
}

/// The city-scale study reads: its three grid configs on its network (`check_entry` against
/// both profiles' data lengths), its own document and figure names, its scenario on the
/// network; each standard GRU has the state count of a clustered PI-GRU; and its day profile is
/// the rule its scenario states: AROMA's prices, and for the load with the j-th smallest id
/// the fractions of AROMA load (j mod 5) + 1. A `document` that is not a plain `*.md` name is
/// an error naming the field.
/// The day profile `csv` of a generated district follows the rule its scenario states: the
/// prices of `configs/control/day.csv`, and for the load with the j-th smallest id the demand
/// fractions of AROMA load (j mod 5) + 1.
fn assert_day_follows_the_rule(net: &dhs_graph::Network, csv: &str) {
    let read = |p: &str| {
        let text = std::fs::read_to_string(root().join(p)).unwrap();
        let mut rdr = csv::Reader::from_reader(text.as_bytes());
        let header: Vec<String> = rdr.headers().unwrap().iter().map(str::to_string).collect();
        let rows: Vec<Vec<String>> =
            rdr.records().map(|r| r.unwrap().iter().map(str::to_string).collect()).collect();
        (header, rows)
    };
    let (ah, arows) = read("configs/control/day.csv");
    let (ch, crows) = read(csv);
    let mut ids = net.load_ids();
    ids.sort_unstable();
    let expected: Vec<String> = ["hour".to_string(), "price_eur_mwh".to_string()]
        .into_iter()
        .chain(ids.iter().map(|id| format!("demand_frac_{id}")))
        .collect();
    assert_eq!(ch, expected, "{csv}");
    assert_eq!(crows.len(), arows.len(), "{csv}");
    let col = |h: &[String], name: &str| h.iter().position(|c| c == name).unwrap();
    for (a, c) in arows.iter().zip(&crows) {
        assert_eq!(c[..2], a[..2], "{csv}");
        for (j, id) in ids.iter().enumerate() {
            let src = &a[col(&ah, &format!("demand_frac_{}", j % 5 + 1))];
            assert_eq!(&c[col(&ch, &format!("demand_frac_{id}"))], src, "{csv}: load {id}");
        }
    }
}

/// The 1000-load run of docs/nmpc.md: its scenario reads against the district that
/// `generate-network --loads 1000 --loops 4 --seed 1` writes, its day follows the rule it
/// states, and its training config gives the documented 50 clusters of 493 states.
#[test]
fn the_city1000_scenario_and_config_match_their_district() {
    let cfg = dhs_graph::generate::DistrictConfig {
        loads: 1000,
        loops: 4,
        seed: 1,
        options: dhs_graph::import::ImportOptions::default(),
    };
    let net = dhs_graph::generate::district(&cfg).unwrap().network;
    crate::control::read_scenario(&root().join("configs/control/city1000_day.toml"), &net).unwrap();
    assert_day_follows_the_rule(&net, "configs/control/city1000_day.csv");
    let train =
        crate::train::read_config(&root().join("configs/train/city1000/pi_gru_k50.toml")).unwrap();
    let reduced = dhs_graph::reduce(&net);
    let file = pi_rnn::model_file(&net, &reduced, train.model(), 300.0, 1).unwrap();
    assert_eq!(file.subnets().len(), 51, "50 clusters and the return network");
    assert_eq!(file.subnets().iter().map(|n| n.hidden).sum::<usize>(), 493);
}

#[test]
fn the_city_study_reads_and_its_day_follows_its_rule() {
    let path = root().join("configs/reproduce/city150.toml");
    for quick in [true, false] {
        let study = Study::read(&path, quick).unwrap();
        assert_eq!(study.document, "scale_study.md");
        assert_eq!(study.figure_file("control_day.svg"), "city150_control_day.svg");
        let net = dhs_graph::Network::from_toml_str(&study.network_text).unwrap();
        assert_eq!(net.load_ids().len(), 150);
        for e in &study.grid {
            super::grid::check_entry(e, &study, study.profile.data_samples).unwrap();
        }
        super::control_stage::read_scenario(&study, &net).unwrap();
    }
    let aroma = Study::read(&root().join(super::study::DEFAULT_STUDY), true).unwrap();
    assert_eq!(aroma.document, "results.md");
    assert_eq!(aroma.figure_file("control_day.svg"), "control_day.svg");

    // The GRU's width is the clustered model's state count.
    let study = Study::read(&path, true).unwrap();
    let net = dhs_graph::Network::from_toml_str(&study.network_text).unwrap();
    let states = |name: &str| {
        let e = &study.grid[study.entry(name).unwrap()];
        let cfg = crate::train::read_config(&e.config).unwrap();
        let reduced = dhs_graph::reduce(&net);
        let file = pi_rnn::model_file(&net, &reduced, cfg.model(), 300.0, 1).unwrap();
        match file.architecture.stacked() {
            Some((hidden, layers)) => hidden * layers,
            None => file.subnets().iter().map(|n| n.hidden).sum(),
        }
    };
    assert_eq!(states("gru"), states("pi_gru_k12"));
    assert_eq!(states("gru_214"), states("pi_gru_k12_members"));
    assert_eq!(states("gru_214"), 214);
    assert_eq!(states("pi_gru_k12_substations"), states("pi_gru_k12") + 150 * 2);
    assert_eq!(states("gru_424"), states("pi_gru_k12_substations"));

    // `max_epochs` cuts the full profile's budget only, and the key follows the budget: the
    // quick profile's units and every uncapped entry keep the keys they had without it.
    let full = Study::read(&path, false).unwrap();
    for s in [&study, &full] {
        for e in &s.grid {
            let b = e.budget(&s.profile.grid);
            let uncapped = GridEntry { max_epochs: None, ..e.clone() };
            assert_eq!(b.epochs, s.profile.grid.epochs.min(e.max_epochs.unwrap_or(usize::MAX)));
            let same = b.epochs == uncapped.budget(&s.profile.grid).epochs;
            let key = |b: &GridBudget| grid_key(&e.name, &e.config_text, "net", 1, 1, b);
            assert_eq!(key(&b) == key(&s.profile.grid), same, "{}", e.name);
        }
    }
    let capped = &full.grid[full.entry("gru_424").unwrap()];
    assert_eq!(capped.budget(&full.profile.grid).epochs, 60);
    assert_eq!(full.profile.grid.epochs, 500);

    // The day profile.
    assert_day_follows_the_rule(&net, "configs/control/city150_day.csv");

    // A bad document name.
    let text = std::fs::read_to_string(&path).unwrap();
    let file = tempfile::Builder::new()
        .prefix(".test-study-")
        .suffix(".toml")
        .tempfile_in(path.parent().unwrap())
        .unwrap();
    // The error of the study file with `from` replaced by `to`.
    let error_with = |from: &str, to: &str| {
        std::fs::write(file.path(), text.replace(from, to)).unwrap();
        format!("{:#}", Study::read(file.path(), true).err().expect("an error"))
    };
    let err = error_with("document = \"scale_study.md\"", "document = \"../scale.md\"");
    assert!(err.contains("document"), "{err}");

    // The tuned rule's set-point reaches the scenario; on an NMPC case it is an error.
    let tuned = study.control.iter().find(|c| c.t0s_c.is_some()).expect("a tuned rule case");
    assert!(tuned.model.is_none());
    let mut sc = dhs_control::Scenario::from_toml_str(
        &std::fs::read_to_string(&study.scenario_path).unwrap(),
    )
    .unwrap();
    crate::control::Adjust { rule_t0s_c: tuned.t0s_c, ..Default::default() }.apply(&mut sc);
    assert_eq!(Some(sc.rule.t0s_c), tuned.t0s_c);
    let err = error_with("model = \"pi_gru_k12\"\n", "model = \"pi_gru_k12\"\nt0s_c = 80.0\n");
    assert!(err.contains("`t0s_c` is for rule-based cases"), "{err}");
    // An NMPC case's form of P0 reaches the scenario; on a rule-based case it is an error.
    let balance = study.control.iter().find(|c| c.p0_form.is_some()).expect("a balance case");
    assert!(balance.model.is_some());
    assert_eq!(sc.nmpc.p0_form, nmpc::PowerForm::Station, "the scenario's own form");
    crate::control::Adjust { p0_form: balance.p0_form, ..Default::default() }.apply(&mut sc);
    assert_eq!(sc.nmpc.p0_form, nmpc::PowerForm::SupplyBalance);
    let rule = "label = \"rule-based (T0s = 75 °C)\"\n";
    let err = error_with(rule, &format!("{rule}p0_form = \"supply_balance\"\n"));
    assert!(err.contains("`p0_form` is for NMPC cases"), "{err}");
    let err = error_with("p0_form = \"supply_balance\"", "p0_form = \"loads\"");
    assert!(err.contains("unknown variant `loads`"), "{err}");
    let err = error_with("max_epochs = 60", "max_epochs = 0");
    assert!(err.contains("grid entry `gru_424`: `max_epochs` must be at least 1"), "{err}");
    let err = error_with("max_epochs = 60", "max_epochs = -1");
    assert!(err.contains("(line ") && err.contains("expected usize"), "{err}");
}

/// The plan of the tiny study lists every unit of every stage in stage order, and any number
/// of shards deals its trainings out exactly once while each shard computes the shared data
/// units and none the stages after the merge.
#[test]
fn the_plan_lists_every_unit_and_shards_partition_its_trainings() {
    let path = root().join("tests/fixtures/tiny/study.toml");
    let study = Study::read(&path, true).unwrap();
    let net = dhs_graph::Network::from_toml_str(&study.network_text).unwrap();
    let shapes = super::selection::check(&study, study.profile.data_samples).unwrap();
    let scenario = super::control_stage::read_scenario(&study, &net).unwrap();
    let plan = super::plan::plan(&study, &shapes, &scenario.texts).unwrap();
    let names: Vec<&str> = plan.all.units().iter().map(|u| u.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "network",
            "data",
            "grid-pi_gru-seed1",
            "grid-gru-seed1",
            "grid-pi_gru_half-seed1",
            "selection-gru-rmsprop-seed1",
            "selection-lstm-adam-seed1",
            "selection-lstm-rmsprop-seed1",
            "physics-gru-seed1",
            "linear",
            "fidelity-data",
            "fidelity-pi_gru-seed1",
            "fidelity-gru-seed1",
            "control-pi_gru",
            "control-gru",
            "control-rule",
            "robustness-pi_gru-seed1-v1",
            "robustness-pi_gru-seed1-v2",
            "robustness-pi_gru-seed1-v3",
            "robustness-pi_gru-seed1-v4",
        ]
    );
    // Downstream keys name the planned upstream units: the physics unit's baseline and the
    // control day's model are the grid's planned units.
    let gru = plan.grid.iter().find(|p| p.unit == "grid-gru-seed1").unwrap();
    assert_eq!(plan.physics[0].model, gru.model);
    let control = plan.control.iter().find(|j| j.unit == "control-gru").unwrap();
    assert_eq!(control.model.as_ref().unwrap().key, gru.key);
    let is_training = |u: &str| {
        u.starts_with("grid-") || u.starts_with("selection-") || u.starts_with("fidelity-")
    };
    let trainings: Vec<&str> =
        names.iter().copied().filter(|u| is_training(u) && *u != "fidelity-data").collect();
    assert_eq!(trainings.len(), 8);
    for count in 1..=5 {
        let mut seen: std::collections::BTreeMap<&str, usize> = Default::default();
        for index in 0..count {
            let shard = Some(study_runner::Shard { index, count });
            for name in ["network", "data", "fidelity-data"] {
                assert!(plan.all.runs(name, shard), "{name} in shard {index}/{count}");
            }
            for name in ["physics-gru-seed1", "linear", "control-rule"] {
                assert!(!plan.all.runs(name, shard), "{name} not in a shard");
            }
            for name in &trainings {
                if plan.all.runs(name, shard) {
                    *seen.entry(name).or_insert(0) += 1;
                }
            }
        }
        assert_eq!(seen.len(), trainings.len(), "{count} shards: {seen:?}");
        assert!(seen.values().all(|&n| n == 1), "{count} shards: {seen:?}");
    }
}

/// Every committed study plans in both profiles: unit names are unique (a study may hold
/// several control cases of one model, as city150's two P0 forms and two rule temperatures).
#[test]
fn the_committed_studies_plan_in_both_profiles() {
    for file in ["configs/reproduce/aroma.toml", "configs/reproduce/city150.toml"] {
        for quick in [true, false] {
            let study = Study::read(&root().join(file), quick).unwrap();
            let net = dhs_graph::Network::from_toml_str(&study.network_text).unwrap();
            let shapes = super::selection::check(&study, study.profile.data_samples).unwrap();
            let scenario = super::control_stage::read_scenario(&study, &net).unwrap();
            let plan = super::plan::plan(&study, &shapes, &scenario.texts)
                .unwrap_or_else(|e| panic!("{file} (quick {quick}): {e:#}"));
            assert!(plan.all.units().len() > 3, "{file}");
        }
    }
}
