//! `train`, `evaluate` and `predict` end to end on a short AROMA data set, and their errors.

use std::path::{Path, PathBuf};

use crate::evaluate::{EvaluateArgs, read_model};
use crate::predict::PredictArgs;
use crate::train::{TrainArgs, read_table};
use crate::{csvio, evaluate, predict, train};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A fresh scratch directory, removed when the returned guard drops.
fn scratch(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new().prefix(&format!("xtask-train-{name}-")).tempdir().unwrap()
}

/// A short AROMA MPRBS data set (CSV text) and a 2-epoch config of `kind` whose `[model]`
/// table ends with `body` (`hidden = ...`, or a linear model's orders table).
fn setup(dir: &Path, kind: &str, body: &str) -> (PathBuf, PathBuf) {
    let net = csvio::read_network(&root().join("configs/aroma.toml")).unwrap();
    let cfg =
        crate::generate_data::read_mprbs_config(&root().join("configs/data/aroma_mprbs.toml"))
            .unwrap();
    let data = dir.join("data.csv");
    if !data.exists() {
        let ds = dhs_sim::generate_mprbs(&net, &cfg, 400, 3).unwrap();
        std::fs::write(&data, csvio::format_dataset(&ds)).unwrap();
    }
    let config = dir.join(format!("{kind}.toml"));
    let network = root().join("configs/aroma.toml");
    std::fs::write(
        &config,
        format!(
            "network = {:?}\n[model]\nkind = \"{kind}\"\n{body}\n\
             [split]\ntrain = 0.6\nval = 0.2\n\
             [train]\nepochs = 2\nwindow_len = 60\nwashout = 10\nbatch_size = 4\n",
            network.display().to_string()
        ),
    )
    .unwrap();
    (config, data)
}

fn train_args(config: &Path, data: &Path, out: &Path) -> TrainArgs {
    TrainArgs::for_test(config, data, out)
}

fn err_line(r: anyhow::Result<()>) -> String {
    let e = r.expect_err("an error");
    e.chain().map(|c| c.to_string()).collect::<Vec<_>>().join(": ")
}

#[test]
fn train_evaluate_predict_round_trip() {
    let tmp = scratch("ok");
    let dir = tmp.path();
    let kinds = [
        ("pi_gru", "hidden = [3, 3, 3, 4, 8, 9]"),
        ("gru", "hidden = 5"),
        ("arx", "[model.arx]\nna = [1, 2]\nnb = 2\nnk = [0, 1]"),
        ("oe", "[model.oe]\nnb = 2\nnf = 1\nnk = 0"),
        ("ss", "[model.ss]\norder = 4"),
    ];
    for (kind, body) in kinds {
        let (config, data) = setup(dir, kind, body);
        let out = dir.join(kind);
        train::run(train_args(&config, &data, &out)).unwrap();
        for f in ["model.json", "model.safetensors", "history.csv"] {
            assert!(out.join(f).exists(), "{kind}: {f}");
        }
        let history = std::fs::read_to_string(out.join("history.csv")).unwrap();
        // ARX is fitted by least squares: no epochs.
        let epochs = if kind == "arx" { 0 } else { 2 };
        assert_eq!(history.lines().count(), 1 + epochs, "{kind}: header + epochs");
        let model = read_model(&out).unwrap();
        assert_eq!(model.washout(), Some(10));
        assert_eq!(model.split().unwrap().test, [320, 400]);
        assert_eq!(model.outputs().len(), 17);
        evaluate::run(EvaluateArgs {
            model: out.clone(),
            data: data.clone(),
            split: "test".into(),
            washout: None,
            record_validation_error: false,
            history: Default::default(),
        })
        .unwrap();
        // `--record-validation-error` writes back what `train` recorded, into a file without it.
        let json_path = out.join("model.json");
        let trained = std::fs::read_to_string(&json_path).unwrap();
        let mut v: serde_json::Value = serde_json::from_str(&trained).unwrap();
        assert!(v.as_object_mut().unwrap().remove("validation_error").is_some(), "{kind}");
        std::fs::write(&json_path, serde_json::to_string_pretty(&v).unwrap() + "\n").unwrap();
        evaluate::run(EvaluateArgs {
            model: out.clone(),
            data: data.clone(),
            split: "test".into(),
            washout: None,
            record_validation_error: true,
            history: Default::default(),
        })
        .unwrap();
        assert_eq!(std::fs::read_to_string(&json_path).unwrap(), trained, "{kind}");
        let pred = dir.join(format!("{kind}_pred.csv"));
        predict::run(PredictArgs {
            model: out.clone(),
            inputs: data.clone(),
            out: pred.clone(),
            history: Default::default(),
        })
        .unwrap();
        let t = read_table(&pred).unwrap();
        assert_eq!(t.n_rows(), 400);
        assert_eq!(t.columns()[..3], ["time_s", "T0r", "q0"]);
    }
    // Two seeds in parallel go to seed_K sub-directories.
    let (config, data) = setup(dir, "pi_gru", "hidden = [3, 3, 3, 4, 8, 9]");
    let mut args = train_args(&config, &data, &dir.join("multi"));
    args.seeds = 2;
    train::run(args).unwrap();
    assert!(dir.join("multi/seed_1/model.json").exists());
    assert!(dir.join("multi/seed_2/model.safetensors").exists());
}

/// A clustered PI-GRU (`clusters = 2` on AROMA's five loads) through `train`, `evaluate`
/// and `predict`: `model.json` records the clusters, the outputs are every load's.
#[test]
fn clustered_pi_gru_trains_evaluates_and_predicts() {
    let tmp = scratch("clusters");
    let dir = tmp.path();
    let (config, data) = setup(dir, "pi_gru", "hidden = [3, 4, 5]\nclusters = 2");
    let out = dir.join("clustered");
    train::run(train_args(&config, &data, &out)).unwrap();
    let model = read_model(&out).unwrap();
    assert_eq!(model.outputs().len(), 17);
    let subnets = model.file().subnets();
    assert_eq!(subnets.len(), 3, "two clusters, then return");
    let members: usize = subnets[..2].iter().map(|s| s.outputs.len() / 3).sum();
    assert_eq!(members, 5);
    assert!(subnets.iter().any(|s| !s.loads.is_empty()), "clusters recorded");
    evaluate::run(EvaluateArgs {
        model: out.clone(),
        data: data.clone(),
        split: "test".into(),
        washout: None,
        record_validation_error: false,
        history: Default::default(),
    })
    .unwrap();
    let pred = dir.join("clustered_pred.csv");
    predict::run(PredictArgs {
        model: out,
        inputs: data,
        out: pred.clone(),
        history: Default::default(),
    })
    .unwrap();
    assert_eq!(read_table(&pred).unwrap().n_rows(), 400);
}

#[test]
fn errors_are_one_clear_line() {
    let tmp = scratch("err");
    let dir = tmp.path();
    let (config, data) = setup(dir, "pi_gru", "hidden = [3, 3, 3, 4, 8, 9]");
    let text = std::fs::read_to_string(&data).unwrap();
    // Drop a column: Ts_3 (an output) is missing.
    let drop = |name: &str, path: &Path| {
        let mut reader = csv::Reader::from_reader(text.as_bytes());
        let header = reader.headers().unwrap().clone();
        let keep: Vec<usize> = (0..header.len()).filter(|&i| !header[i].ends_with(name)).collect();
        let mut writer = csv::Writer::from_path(path).unwrap();
        let pick = |r: &csv::StringRecord| keep.iter().map(|&i| r[i].to_string()).collect();
        writer.write_record::<Vec<String>, _>(pick(&header)).unwrap();
        for record in reader.records() {
            writer.write_record::<Vec<String>, _>(pick(&record.unwrap())).unwrap();
        }
        writer.flush().unwrap();
    };
    let no_ts3 = dir.join("no_ts3.csv");
    drop("Ts_3", &no_ts3);
    let msg = err_line(train::run(train_args(&config, &no_ts3, &dir.join("a"))));
    assert!(msg.contains("missing data column `Ts_3`") && msg.contains("no_ts3.csv"), "{msg}");
    // Data without load 5 (P_5, Ts_5, Tc_5, qc_5): the network's loads do not match.
    let no_5 = dir.join("no_5.csv");
    drop("_5", &no_5);
    let msg = err_line(train::run(train_args(&config, &no_5, &dir.join("b"))));
    assert!(msg.contains("do not match the data's loads"), "{msg}");
    // Bad model directories.
    let eval = |model: PathBuf, data: &Path| {
        evaluate::run(EvaluateArgs {
            model,
            data: data.to_path_buf(),
            split: "test".into(),
            washout: None,
            record_validation_error: false,
            history: Default::default(),
        })
    };
    let msg = err_line(eval(dir.join("nowhere"), &data));
    assert!(msg.contains("not a model directory"), "{msg}");
    let half = dir.join("half");
    std::fs::create_dir_all(&half).unwrap();
    std::fs::write(half.join("model.json"), "{}").unwrap();
    let msg = err_line(eval(half.clone(), &data));
    assert!(msg.contains("model.safetensors"), "{msg}");
    std::fs::write(half.join("model.safetensors"), b"not safetensors").unwrap();
    let msg = err_line(eval(half, &data));
    assert!(msg.contains("model.json"), "{msg}");
    // A good model evaluated on data that lack an output column.
    let good = dir.join("good");
    train::run(train_args(&config, &data, &good)).unwrap();
    let msg = err_line(eval(good.clone(), &no_ts3));
    assert!(msg.contains("missing data column `Ts_3`"), "{msg}");
    let msg = err_line(eval(good.clone(), &no_5));
    assert!(msg.contains("do not match"), "{msg}");
    // A model.json without `washout` needs --washout.
    let json = std::fs::read_to_string(good.join("model.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&json).unwrap();
    v.as_object_mut().unwrap().remove("washout");
    std::fs::write(good.join("model.json"), v.to_string()).unwrap();
    let msg = err_line(eval(good.clone(), &data));
    assert!(msg.contains("has no `washout`") && msg.contains("--washout"), "{msg}");
    evaluate::run(EvaluateArgs {
        model: good,
        data: data.clone(),
        split: "test".into(),
        washout: Some(10),
        record_validation_error: false,
        history: Default::default(),
    })
    .unwrap();
    // Data without `time_s`: the sample time is not guessed.
    let no_time = dir.join("no_time.csv");
    drop("time_s", &no_time);
    let msg = err_line(train::run(train_args(&config, &no_time, &dir.join("d"))));
    assert!(msg.contains("no `time_s` column") && msg.contains("no_time.csv"), "{msg}");
    // A bad number names the file, row and column.
    let bad_num = dir.join("bad_num.csv");
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut fields: Vec<&str> = lines[3].split(',').collect();
    fields[1] = "abc";
    lines[3] = fields.join(",");
    std::fs::write(&bad_num, lines.join("\n") + "\n").unwrap();
    let msg = err_line(train::run(train_args(&config, &bad_num, &dir.join("e"))));
    assert!(msg.contains("bad_num.csv: row 3: column `T0s`: `abc` is not a finite"), "{msg}");
    // Unknown config field.
    let bad_cfg = dir.join("bad.toml");
    std::fs::write(&bad_cfg, std::fs::read_to_string(&config).unwrap() + "colour = 1\n").unwrap();
    let msg = err_line(train::run(train_args(&bad_cfg, &data, &dir.join("c"))));
    assert!(msg.contains("bad.toml") && msg.contains("colour"), "{msg}");
}
