//! The model file: parameter names, save/load, the golden PyTorch forward, `[model]` tables
//! and the model.json layout of every family, and the typed errors.

use super::*;

#[test]
fn parameter_names_follow_the_contract() {
    let (net, reduced) = aroma();
    let file = layout(&net, &reduced, &pi_config(ModelKind::PiGru, HiddenSizes::Uniform(2), true));
    let model = Model::new(&file, 1).unwrap();
    let p = model.params();
    let names: Vec<&str> = p.ids().map(|id| p.name(id)).collect();
    for n in [
        "load3.gru.weight_ih_l0",
        "load3.gru.bias_hh_l0",
        "return.head.bias",
        "return.gru.weight_hh_l0",
    ] {
        assert!(names.contains(&n), "{n} in {names:?}");
    }
    // load4 sees 4 inputs: weight_ih [3H, 4]; return sees 10.
    assert_eq!(p.shape(p.id("load4.gru.weight_ih_l0").unwrap()), (6, 4));
    assert_eq!(p.shape(p.id("return.gru.weight_ih_l0").unwrap()), (6, 10));
    assert_eq!(p.shape(p.id("load1.head.weight").unwrap()), (3, 2));
    let lstm = layout(&net, &reduced, &pi_config(ModelKind::PiLstm, HiddenSizes::Uniform(2), true));
    let m = Model::new(&lstm, 1).unwrap();
    assert!(m.params().id("load2.lstm.weight_ih_l0").is_some());
}

#[test]
fn save_and_load_round_trip() {
    let (net, reduced) = aroma();
    for cfg in [
        pi_config(ModelKind::PiGru, HiddenSizes::List(vec![3, 3, 3, 4, 8, 9]), true),
        pi_config(ModelKind::Gru, HiddenSizes::Uniform(5), true),
    ] {
        let file = layout(&net, &reduced, &cfg);
        let model = Model::new(&file, 7).unwrap();
        let json = file.to_json_string().unwrap();
        let bytes = model.to_safetensors_bytes().unwrap();
        let (file2, model2) = Model::load(&json, &bytes).unwrap();
        assert_eq!(file2, file);
        assert_eq!(model2, model);
    }
}

#[test]
fn typed_errors() {
    let (net, reduced) = aroma();
    // Wrong number of hidden sizes.
    let cfg = pi_config(ModelKind::PiGru, HiddenSizes::List(vec![3, 3, 3]), true);
    assert!(matches!(
        model_file(&net, &reduced, &cfg, 300.0, 1),
        Err(PiRnnError::Config { field: "hidden", .. })
    ));
    // A distance rule for a standard model, an inverted rule.
    let rule = HiddenSizes::DistanceRule(HiddenRule { min: 1, max: 2, return_hidden: 3 });
    let cfg = pi_config(ModelKind::Gru, rule, true);
    assert!(matches!(cfg.validate(), Err(PiRnnError::Config { field: "hidden_rule", .. })));
    let rule = HiddenSizes::DistanceRule(HiddenRule { min: 3, max: 2, return_hidden: 3 });
    let cfg = pi_config(ModelKind::PiGru, rule, true);
    assert!(matches!(cfg.validate(), Err(PiRnnError::Config { field: "hidden_rule", .. })));
    // A sub-network input that nothing produces, and one produced later but not delayed.
    let good = layout(&net, &reduced, &pi_config(ModelKind::PiGru, HiddenSizes::Uniform(3), true));
    let mut bad = good.clone();
    subnets_mut(&mut bad)[3].inputs[0] = "Ts_9".into();
    let err = PiRnn::from_file(&bad).unwrap_err();
    assert!(
        matches!(&err, PiRnnError::Wiring { prefix, input, .. } if prefix == "load4." && input == "Ts_9")
    );
    assert!(err.to_string().contains("Ts_9"));
    let mut bad = good.clone();
    subnets_mut(&mut bad)[0].inputs[0] = "Ts_5".into();
    assert!(matches!(PiRnn::from_file(&bad), Err(PiRnnError::Wiring { .. })));
    // Missing tensor in safetensors.
    let std_file =
        layout(&net, &reduced, &pi_config(ModelKind::Gru, HiddenSizes::Uniform(3), true));
    let bytes = Model::new(&std_file, 1).unwrap().to_safetensors_bytes().unwrap();
    assert!(matches!(
        Model::load(&good.to_json_string().unwrap(), &bytes),
        Err(PiRnnError::Rnn(_))
    ));
    // Data columns for other loads than the network's.
    let cols: Vec<String> = ["time_s", "T0s", "P_1", "P_2", "P_7"].map(String::from).to_vec();
    assert!(matches!(check_loads(&net, &cols), Err(PiRnnError::LoadMismatch { .. })));
    // A missing column, a ragged table, a bad split.
    let table = Table::new(cols.clone(), vec![0.0; 10]).unwrap();
    assert!(matches!(table.signal("Ts_1", 0..2), Err(PiRnnError::MissingColumn { .. })));
    assert!(matches!(Table::new(cols, vec![0.0; 7]), Err(PiRnnError::Data { .. })));
    let split = SplitConfig { samples: None, train: 0.9, val: 0.2 };
    assert!(matches!(split.split(100, 5), Err(PiRnnError::Config { .. })));
}

/// The two golden models: AROMA's PI-GRU30 wiring and a cyclic generated network (delayed
/// inputs), with made-up statistics and seeded weights.
fn golden_models() -> Vec<(&'static str, ModelFile, Model)> {
    let (net, reduced) = aroma();
    let aroma_cfg = pi_config(ModelKind::PiGru, HiddenSizes::List(vec![3, 3, 3, 4, 8, 9]), true);
    let aroma_file = layout(&net, &reduced, &aroma_cfg);
    let cyclic = cyclic_network();
    let cyclic_file = layout(
        &cyclic,
        &reduce(&cyclic),
        &pi_config(ModelKind::PiGru, HiddenSizes::Uniform(3), true),
    );
    let a = Model::new(&aroma_file, 101).unwrap();
    let c = Model::new(&cyclic_file, 102).unwrap();
    vec![("aroma", aroma_file, a), ("cyclic", cyclic_file, c)]
}

// The golden test reads (and, to regenerate, writes) the committed PyTorch files under
// tests/golden/: the one file access of this crate, in a test.
#[allow(clippy::disallowed_methods, clippy::disallowed_types)]
#[test]
fn golden_pytorch_forward() {
    // tests/golden/pi_gru_torch.py re-implements the forward semantics of `docs/formats.md` §5 in
    // PyTorch from model.json + model.safetensors and wrote io.safetensors (inputs u and
    // outputs y, physical units, float64). Both sides compute in f64, so they agree to
    // rounding (1e-9 on values of order 10-100). With PI_RNN_WRITE_GOLDEN=1 the model files
    // are (re)written for the script instead.
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden");
    for (name, file, model) in golden_models() {
        let d = dir.join(name);
        if std::env::var_os("PI_RNN_WRITE_GOLDEN").is_some() {
            std::fs::create_dir_all(&d).unwrap();
            std::fs::write(d.join("model.json"), file.to_json_string().unwrap()).unwrap();
            std::fs::write(d.join("model.safetensors"), model.to_safetensors_bytes().unwrap())
                .unwrap();
            continue;
        }
        // The committed model files are the ones this code builds, and writes byte for byte.
        let json = std::fs::read_to_string(d.join("model.json")).unwrap();
        assert_eq!(json, file.to_json_string().unwrap(), "{name}: model.json bytes");
        let bytes = std::fs::read(d.join("model.safetensors")).unwrap();
        let (file2, model2) = Model::load(&json, &bytes).unwrap();
        assert_eq!(file2, file, "{name}: model.json");
        assert_eq!(model2, model, "{name}: weights");
        let io = rnn_core::ParamStore::from_safetensors_bytes(
            &std::fs::read(d.join("io.safetensors")).unwrap(),
        )
        .unwrap();
        let u = io.get(io.id("u").unwrap()).to_vec();
        let y_torch = io.get(io.id("y").unwrap()).to_vec();
        // The one loader of model directories gives the same model; the PyTorch check runs
        // on its physical-units model.
        let loaded = crate::LoadedModel::from_bytes(&json, &bytes).unwrap();
        assert_eq!((loaded.file(), loaded.normalised()), (&file, &model), "{name}: loader");
        assert_eq!((loaded.split(), loaded.washout()), (None, None));
        let phys = loaded.model();
        let dims = phys.dims();
        let mut y = vec![0.0; y_torch.len()];
        phys.simulate(&vec![0.0; dims.n_x], &u, &mut y, &mut vec![0.0; dims.n_x]);
        assert_eq!(y.len(), 40 * dims.n_y);
        let worst = y.iter().zip(&y_torch).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-9, "{name}: max |rust - torch| = {worst}");
    }
}

/// The trained-model JSON has exactly the keys (and layout) of the former writer, which
/// merged the extras into the model description's JSON object.
#[test]
fn trained_model_json_keeps_the_file_layout() {
    let (net, table) = teacher_table(300);
    let mut cfg = identify_config();
    cfg.train.epochs = 1;
    let out = crate::identify(&net, &table, &cfg, 1, &mut |_| {}).unwrap();
    let mut v = serde_json::to_value(&out.file.file).unwrap();
    let obj = v.as_object_mut().unwrap();
    obj.insert("split".into(), serde_json::to_value(&out.split).unwrap());
    obj.insert("washout".into(), out.washout.into());
    obj.insert("best_epoch".into(), out.report.best_epoch.into());
    obj.insert("best_val_fit".into(), serde_json::to_value(out.report.best_val_fit).unwrap());
    obj.insert("epochs_run".into(), out.report.history.len().into());
    obj.insert("test".into(), serde_json::to_value(&out.test).unwrap());
    let q = out.file.validation_error.as_ref().expect("the identification records it");
    obj.insert("validation_error".into(), serde_json::to_value(q).unwrap());
    // The one addition since: the network record that `--init-from` matches against.
    let network = out.file.network.as_ref().expect("the identification records it");
    obj.insert("network".into(), serde_json::to_value(network).unwrap());
    let former = serde_json::to_string_pretty(&v).unwrap() + "\n";
    assert_eq!(out.model_json().unwrap(), former);
    // A bare model description (no extras) loads too, without split and washout.
    let bare = out.file.file.to_json_string().unwrap();
    let loaded = crate::LoadedModel::from_bytes(&bare, &out.safetensors().unwrap()).unwrap();
    assert_eq!((loaded.split(), loaded.washout()), (None, None));
    assert_eq!(loaded.trained_file(), &crate::TrainedModelFile::new(out.file.file.clone()));
    // Non-finite metrics are written as null and read back.
    let mut nan = out.file.clone();
    nan.test.as_mut().unwrap().r2_min = f64::NAN;
    nan.best_val_fit = Some(f64::NAN);
    let text = nan.to_json_string().unwrap();
    assert!(text.contains("\"r2_min\": null"));
    let back = crate::TrainedModelFile::from_json_str(&text).unwrap();
    assert!(back.test.unwrap().r2_min.is_nan());
    assert_eq!(back.best_val_fit, None);
}

/// Sizes that set memory are bounded before allocation, and a negative size says so (not
/// "did not match any variant").
#[test]
fn model_sizes_are_bounded_and_negative_sizes_named() {
    let gru = |hidden: &str| {
        let text = format!("[model]\nkind = \"gru\"\nhidden = {hidden}\nlayers = 1\n");
        parse_model(&text).and_then(|m| m.validate().map_err(|e| e.to_string()))
    };
    assert!(gru("1024").is_ok());
    let e = gru("3000000").unwrap_err();
    assert!(e.contains("hidden") && e.contains("above the limit 1024"), "{e}");
    let e = gru("-3").unwrap_err();
    assert!(e.contains("hidden size -3: must be a positive integer"), "{e}");
    let pi = "[model]\nkind = \"pi_gru\"\nhidden = [4, -1, 3]\n";
    let e = parse_model(pi).unwrap_err();
    assert!(e.contains("hidden size -1"), "{e}");
    let ss = parse_model("[model]\nkind = \"ss\"\n[model.ss]\norder = 1000000\n").unwrap();
    let e = ss.validate().unwrap_err().to_string();
    assert!(e.contains("ss.order") && e.contains("above the limit 200"), "{e}");
}

#[test]
fn old_hidden_forms_parse_to_the_enum() {
    let uniform = parse_model("[model]\nkind = \"gru\"\nhidden = 9\nlayers = 6\n").unwrap();
    assert_eq!(uniform.hidden, HiddenSizes::Uniform(9));
    assert_eq!((uniform.layers, uniform.total_power_input), (Some(6), true));
    let list = parse_model("[model]\nkind = \"pi_gru\"\nhidden = [6, 6, 6, 8, 12, 16]\n").unwrap();
    assert_eq!(list.hidden, HiddenSizes::List(vec![6, 6, 6, 8, 12, 16]));
    let rule = parse_model(
        "[model]\nkind = \"pi_gru\"\ntotal_power_input = false\n\
         [model.hidden_rule]\nmin = 4\nmax = 12\nreturn_hidden = 16\n",
    )
    .unwrap();
    let want = HiddenRule { min: 4, max: 12, return_hidden: 16 };
    assert_eq!(rule.hidden, HiddenSizes::DistanceRule(want));
    assert!(!rule.total_power_input);
    // Serialising gives the same forms back.
    for cfg in [uniform, list, rule] {
        let text = toml::to_string(&cfg).unwrap();
        assert_eq!(toml::from_str::<ModelConfig>(&text).unwrap(), cfg, "{text}");
    }
    let both = "[model]\nkind = \"pi_gru\"\nhidden = 3\n[model.hidden_rule]\n\
                min = 1\nmax = 2\nreturn_hidden = 3\n";
    assert!(parse_model(both).unwrap_err().contains("either `hidden` or `hidden_rule`"));
    assert!(parse_model("[model]\nkind = \"gru\"\n").unwrap_err().contains("`hidden`"));
    assert!(parse_model("[model]\nkind = \"gru\"\nhidden = 3\nwidth = 2\n").is_err());
}

/// model.json (`docs/formats.md` §5): the written layout of every family (the common fields in
/// the documented order, the family's own fields between `signals` and `seed`, nothing of the
/// other families), the read-back, unknown fields ignored, and the errors naming the field.
#[test]
fn model_file_layout_of_every_family_and_errors() {
    use crate::{Architecture, MODEL_FORMAT};
    use rnn_core::{ArxOrders, Normalization, OeOrders, SsOrder};
    let inputs = vec!["T0s".to_string(), "P_1".to_string()];
    let outputs = vec!["T0r".to_string()];
    let mut file = ModelFile {
        format: MODEL_FORMAT.into(),
        tau_s: 300.0,
        inputs: inputs.clone(),
        outputs: outputs.clone(),
        signals: Default::default(),
        architecture: Architecture::Gru { hidden: 3, layers: 2 },
        seed: 8,
    };
    let un = Normalization::new(vec![75.0, 300.0], vec![5.0, 100.0]).unwrap();
    let yn = Normalization::new(vec![45.0], vec![2.0]).unwrap();
    file.set_signals(&inputs, &un).unwrap();
    file.set_signals(&outputs, &yn).unwrap();
    assert!(matches!(file.set_signals(&inputs, &yn), Err(PiRnnError::Rnn(_))));
    let common = r#""tau_s":300.0,"inputs":["T0s","P_1"],"outputs":["T0r"],"signals":{"P_1":[300.0,100.0],"T0r":[45.0,2.0],"T0s":[75.0,5.0]},"#;
    let sub = SubnetSpec {
        prefix: "return.".into(),
        inputs: inputs.clone(),
        outputs: outputs.clone(),
        hidden: 2,
        layers: 1,
        delayed_inputs: vec![],
        loads: vec![],
    };
    let sub_json = r#""subnets":[{"prefix":"return.","inputs":["T0s","P_1"],"outputs":["T0r"],"hidden":2,"layers":1,"delayed_inputs":[]}],"#;
    let cases = [
        (Architecture::Gru { hidden: 3, layers: 2 }, "gru", r#""hidden":3,"layers":2,"#),
        (Architecture::Lstm { hidden: 3, layers: 2 }, "lstm", r#""hidden":3,"layers":2,"#),
        (Architecture::PiGru { subnets: vec![sub.clone()] }, "pi_gru", sub_json),
        (Architecture::PiLstm { subnets: vec![sub] }, "pi_lstm", sub_json),
        (
            Architecture::Arx { arx: Some(ArxOrders { na: 1, nb: 2, nk: 0 }) },
            "arx",
            r#""arx":{"na":1,"nb":2,"nk":0},"#,
        ),
        (Architecture::Arx { arx: None }, "arx", ""),
        (
            Architecture::Oe { oe: OeOrders { nb: 2, nf: 1, nk: 0 } },
            "oe",
            r#""oe":{"nb":2,"nf":1,"nk":0},"#,
        ),
        (Architecture::Ss { ss: SsOrder { order: 3 } }, "ss", r#""ss":{"order":3},"#),
    ];
    for (architecture, kind, own) in cases {
        let f = ModelFile { architecture, ..file.clone() };
        let want = format!(r#"{{"format":"dhs-rnn/1","kind":"{kind}",{common}{own}"seed":8}}"#);
        assert_eq!(serde_json::to_string(&f).unwrap(), want);
        let back: ModelFile = serde_json::from_str(&want).unwrap();
        assert_eq!(back, f, "{kind}");
        assert_eq!(serde_json::to_value(back.kind()).unwrap(), kind);
        if own.is_empty() {
            // ARX before the identification has chosen its orders: readable, not valid.
            assert!(matches!(f.validate(), Err(PiRnnError::ModelFile { field: "arx", .. })));
            continue;
        }
        let text = f.to_json_string().unwrap();
        assert_eq!(ModelFile::from_json_str(&text).unwrap(), f, "{kind}");
        let extra = text.replacen('{', "{\n  \"comment\": [1, 2],", 1);
        assert_eq!(ModelFile::from_json_str(&extra).unwrap(), f, "{kind}: unknown field");
    }
    let text = file.to_json_string().unwrap();
    assert_eq!(ModelFile::from_json_str(&text).unwrap().normalization(&inputs).unwrap(), un);
    let field = |text: &str| match ModelFile::from_json_str(text) {
        Err(PiRnnError::ModelFile { field, .. }) => field,
        other => panic!("{other:?}"),
    };
    assert_eq!(field(&text.replace("dhs-rnn/1", "dhs-rnn/2")), "format");
    assert_eq!(field(&text.replace("\"P_1\": [", "\"P_9\": [")), "signals");
    assert_eq!(field(&text.replace("\"hidden\": 3", "\"hidden\": 0")), "hidden/layers");
    let json_err = |text: &str| match ModelFile::from_json_str(text) {
        Err(PiRnnError::Json(e)) => e.to_string(),
        other => panic!("{other:?}"),
    };
    json_err("{");
    assert!(json_err(&text.replace("\"hidden\": 3,", "")).contains("hidden"));
    assert!(json_err(&text.replace("\"gru\"", "\"tcn\"")).contains("tcn"));
    assert!(json_err(&text.replace("\"kind\": \"gru\",", "")).contains("kind"));
    let pi = text.replace("\"gru\"", "\"pi_gru\"");
    assert!(json_err(&pi).contains("subnets"));
    let no_subnets = pi.replacen("\"hidden\": 3,", "\"subnets\": [],", 1);
    assert_eq!(field(&no_subnets), "subnets");
}

#[test]
fn linear_model_tables_parse_and_round_trip() {
    let grid =
        parse_model("[model]\nkind = \"arx\"\n[model.arx]\nna = [1, 2]\nnb = 3\nnk = 0\n").unwrap();
    let want = rnn_core::ArxGrid { na: vec![1, 2], nb: vec![3], nk: vec![0] };
    assert_eq!(grid.hidden, HiddenSizes::Linear(crate::LinearOrders::Arx(want)));
    let oe = parse_model("[model]\nkind = \"oe\"\n[model.oe]\nnb = 4\nnf = 2\nnk = 1\n").unwrap();
    let ss = parse_model("[model]\nkind = \"ss\"\n[model.ss]\norder = 8\n").unwrap();
    for cfg in [grid, oe, ss] {
        cfg.validate().unwrap();
        let text = toml::to_string(&cfg).unwrap();
        assert_eq!(toml::from_str::<ModelConfig>(&text).unwrap(), cfg, "{text}");
    }
    let errors = [
        ("[model]\nkind = \"arx\"\n", "[model.arx]"),
        ("[model]\nkind = \"ss\"\nhidden = 3\n[model.ss]\norder = 2\n", "orders, not sizes"),
        ("[model]\nkind = \"gru\"\nhidden = 3\n[model.ss]\norder = 2\n", "linear kinds"),
        ("[model]\nkind = \"oe\"\n[model.ss]\norder = 2\n", "[model.oe]"),
    ];
    for (text, want) in errors {
        let err = parse_model(text).unwrap_err();
        assert!(err.contains(want), "{err:?} should contain {want:?}");
    }
    assert!(parse_model("[model]\nkind = \"ss\"\n[model.ss]\norder = 2\nn = 1\n").is_err());
    for text in [
        "[model]\nkind = \"arx\"\n[model.arx]\nna = []\nnb = 1\nnk = 0\n",
        "[model]\nkind = \"arx\"\n[model.arx]\nna = 0\nnb = 1\nnk = 0\n",
        "[model]\nkind = \"oe\"\n[model.oe]\nnb = 0\nnf = 1\nnk = 0\n",
        "[model]\nkind = \"ss\"\n[model.ss]\norder = 0\n",
    ] {
        assert!(parse_model(text).unwrap().validate().is_err(), "{text}");
    }
}
