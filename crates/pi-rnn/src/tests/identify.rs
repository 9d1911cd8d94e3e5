//! Identification end to end on teacher data: the recorded metrics reproduced by the saved
//! model, the error quantiles of a known error, the physics-informed loss, the linear kinds, the
//! epoch benchmark's body and the data-table errors.

use super::*;

#[test]
fn free_run_of_the_model_itself_fits_perfectly() {
    // y = the model's own free-run outputs: FIT and every R² are 100 %.
    let (net, reduced) = aroma();
    let file = layout(&net, &reduced, &pi_config(ModelKind::PiGru, HiddenSizes::Uniform(3), true));
    let model = Model::new(&file, 2).unwrap();
    let d = model.dims();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let t = 50;
    let u = random(t * d.n_u, &mut rng, 1.0);
    let mut y = vec![0.0; t * d.n_y];
    model.simulate(&vec![0.0; d.n_x], &u, &mut y, &mut vec![0.0; d.n_x]);
    let (m, _) = free_run_metrics(&model, &file.outputs, &u, &y, 5).unwrap();
    assert!((m.fit_mean - 100.0).abs() < 1e-9 && (m.r2_min - 100.0).abs() < 1e-9);
    assert_eq!(m.per_output.len(), 17);
}

/// The error quantiles against data built from the model's own free run: y = ŷ − δ with a
/// known δ per output, so e = δ σ in physical units. A constant δ gives every free-run
/// quantile δ σ and a zero horizon statistic; a ramp δ(k) = a k gives the type-7 quantiles of
/// a k σ over the block, and of a j σ with j = 1..=H taken (n − j) times (the starts that
/// reach j steps) for the horizon.
#[test]
fn error_quantiles_of_a_known_error() {
    let (net, reduced) = aroma();
    let file = layout(&net, &reduced, &pi_config(ModelKind::PiGru, HiddenSizes::Uniform(3), true));
    let model = Model::new(&file, 2).unwrap();
    let d = model.dims();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (t, washout, h) = (60, 5, 7);
    let u = random(t * d.n_u, &mut rng, 1.0);
    let mut pred = vec![0.0; t * d.n_y];
    model.simulate(&vec![0.0; d.n_x], &u, &mut pred, &mut vec![0.0; d.n_x]);
    let std: Vec<f64> = (0..d.n_y).map(|j| 0.5 + j as f64).collect();
    let (c, a) = (0.3, 0.01);
    // output 0: constant δ = c; output 1: ramp δ = a (k − washout); the rest exact.
    let mut y = pred.clone();
    for k in 0..t {
        y[k * d.n_y] -= c;
        y[k * d.n_y + 1] -= a * (k as f64 - washout as f64);
    }
    let q =
        crate::ErrorQuantiles::compute(&model, &file.outputs, &std, &u, &y, washout, h).unwrap();
    q.validate().unwrap();
    assert_eq!((q.levels.as_slice(), q.horizon_steps), (&crate::QUANTILE_LEVELS[..], h));
    let type7 = |mut v: Vec<f64>, p: f64| {
        v.sort_by(f64::total_cmp);
        let hh = p * (v.len() - 1) as f64;
        let lo = hh.floor() as usize;
        v[lo] + (hh - lo as f64) * (v[(lo + 1).min(v.len() - 1)] - v[lo])
    };
    let n = t - washout;
    let ramp: Vec<f64> = (0..n).map(|k| a * k as f64 * std[1]).collect();
    let steps: Vec<f64> =
        (1..=h).flat_map(|j| std::iter::repeat_n(a * j as f64 * std[1], n - j)).collect();
    use crate::ErrorStatistic::{FreeRun, Horizon};
    for &p in &crate::QUANTILE_LEVELS {
        let close = |x: Option<f64>, want: f64| {
            let x = x.expect("recorded");
            assert!((x - want).abs() < 1e-9, "level {p}: {x} vs {want}");
        };
        close(q.quantile(FreeRun, &file.outputs[0], p), c * std[0]);
        close(q.quantile(Horizon, &file.outputs[0], p), 0.0);
        close(q.quantile(FreeRun, &file.outputs[1], p), type7(ramp.clone(), p));
        close(q.quantile(Horizon, &file.outputs[1], p), type7(steps.clone(), p));
        close(q.quantile(FreeRun, &file.outputs[2], p), 0.0);
    }
    assert_eq!(q.quantile(FreeRun, &file.outputs[0], 0.97), None);
    assert_eq!(q.quantile(FreeRun, "Ts_99", 0.95), None);
    assert!(
        crate::ErrorQuantiles::compute(&model, &file.outputs, &std, &u, &y, washout, 0).is_err()
    );
    let mut bad = q.clone();
    bad.levels[0] = 0.9;
    assert!(bad.validate().is_err());
}

/// The epoch benchmark's body (`benches/main.rs`) at its smallest size: 2100 samples of
/// smooth synthetic signals (every block of the split longer than a window), four training
/// windows in one batch, then validation; one epoch runs and gives a finite loss and FIT.
#[test]
fn epoch_bench_body_runs_at_smallest_size() {
    let aroma = dhs_graph::AROMA_TOML;
    let mut columns = vec!["time_s".to_string(), "T0s".into(), "T0r".into(), "q0".into()];
    for i in 1..=5 {
        columns.extend(["P", "Ts", "Tc", "qc"].map(|s| format!("{s}_{i}")));
    }
    let n = 2100;
    let data = (0..n)
        .flat_map(|k| {
            (0..columns.len()).map(move |c| {
                if c == 0 { 300.0 * k as f64 } else { (0.05 * k as f64 + c as f64).sin() }
            })
        })
        .collect();
    let table = Table::new(columns, data).unwrap();
    let model = ModelConfig {
        kind: ModelKind::PiGru,
        hidden: HiddenSizes::List(vec![3, 3, 3, 4, 8, 9]),
        layers: None,
        total_power_input: true,
        clusters: None,
        substation_hidden: None,
    };
    let split = SplitConfig { samples: None, train: 0.7, val: 0.15 };
    let train = rnn_core::TrainConfig { batch_size: 4, ..Default::default() };
    let mut bench =
        crate::bench_support::aroma_epoch_bench(aroma, &model, &split, &train, &table, 1).unwrap();
    assert_eq!(bench.windows_per_epoch(), 4);
    assert_eq!(bench.steps_per_epoch(), 4 * 300 + 315);
    let (loss, fit) = bench.run_epoch().unwrap();
    assert!(loss.is_finite() && fit.is_finite());
}

/// `identify` gives a model whose recorded test FIT is exactly the one of a separate free
/// run of the model loaded back from the serialised model.json + safetensors bytes.
#[test]
fn identify_then_load_reproduces_the_test_metrics_bit_exactly() {
    let (net, table) = teacher_table(400);
    let cfg = identify_config();
    let mut epochs = 0;
    let out = crate::identify(&net, &table, &cfg, 5, &mut |_| epochs += 1).unwrap();
    assert_eq!(epochs, out.report.history.len());
    assert_eq!(out.split, SplitConfig::default().split(400, 30).unwrap());
    assert_eq!((out.split.train, out.split.test), ([0, 280], [340, 400]));
    assert_eq!((out.washout, out.file.file.seed, out.file.file.tau_s), (8, 5, 300.0));
    assert!(out.test.fit_mean.is_finite());

    let json = out.model_json().unwrap();
    let loaded = crate::LoadedModel::from_bytes(&json, &out.safetensors().unwrap()).unwrap();
    assert_eq!(loaded.trained_file(), &out.file);
    assert_eq!((loaded.kind(), loaded.tau_s(), loaded.seed()), (ModelKind::PiGru, 300.0, 5));
    assert_eq!((loaded.split(), loaded.washout()), (Some(&out.split), Some(8)));
    assert_eq!(loaded.inputs(), ["T0s", "P_3", "P_4", "P_5"].map(String::from));
    assert_eq!(loaded.signals(), &out.file.file.signals);
    let rows = out.split.block("test").unwrap();
    let (u, y) = crate::normalised_io(loaded.file(), &table, rows.clone()).unwrap();
    let (test, pred) =
        free_run_metrics(loaded.normalised(), loaded.outputs(), &u, &y, out.washout).unwrap();
    assert_eq!(test, out.test, "bit-exact metrics after the JSON + safetensors round trip");
    assert_eq!(Some(&test), out.file.test.as_ref());
    // The recorded validation error is what the loaded model computes from the data again.
    let recorded = loaded.validation_error().expect("recorded by the identification");
    assert_eq!(recorded.horizon_steps, 72);
    assert_eq!(&loaded.compute_validation_error(&table).unwrap(), recorded);

    // The physical model is the normalised one with the file's statistics.
    let phys = loaded.model();
    let d = phys.dims();
    let u_phys = table.select(loaded.inputs(), rows).unwrap();
    let mut y_phys = vec![0.0; u_phys.len() / d.n_u * d.n_y];
    phys.simulate(&vec![0.0; d.n_x], &u_phys, &mut y_phys, &mut vec![0.0; d.n_x]);
    let mut expect = pred;
    loaded.normalization(loaded.outputs()).unwrap().denormalize_in_place(&mut expect);
    for (a, b) in y_phys.iter().zip(&expect) {
        assert!((a - b).abs() <= 1e-9 * (1.0 + b.abs()), "{a} vs {b}");
    }

    // A second seed from the same preparation trains another model; the same seed again
    // gives the same bytes.
    let prep = crate::Identification::prepare(&net, &table, &cfg).unwrap();
    let again = prep.train(5, &mut |_| {}).unwrap();
    assert_eq!(again.safetensors().unwrap(), out.safetensors().unwrap());
    assert_ne!(
        prep.train(6, &mut |_| {}).unwrap().safetensors().unwrap(),
        again.safetensors().unwrap()
    );
}

#[test]
fn identification_needs_a_uniform_time_column() {
    let (net, table) = teacher_table(300);
    let cfg = identify_config();
    let (mut columns, mut values) = table.clone().into_parts();
    let n = columns.len();
    // Without time_s.
    let no_time = Table::new(
        columns[1..].to_vec(),
        values.chunks_exact(n).flat_map(|r| r[1..].to_vec()).collect(),
    )
    .unwrap();
    let err = crate::identify(&net, &no_time, &cfg, 1, &mut |_| {}).unwrap_err();
    assert!(err.to_string().contains("no `time_s` column"), "{err}");
    // Non-uniform spacing at data row 51.
    values[50 * n] += 1.0;
    let bumpy = Table::new(columns.clone(), values.clone()).unwrap();
    let err = crate::identify(&net, &bumpy, &cfg, 1, &mut |_| {}).unwrap_err();
    assert!(matches!(&err, PiRnnError::Csv { row: 51, .. }), "{err}");
    assert!(err.to_string().starts_with("row 51: column `time_s`"), "{err}");
    // One row only.
    columns.truncate(n);
    let one = Table::new(columns, values[..n].to_vec()).unwrap();
    assert!(matches!(one.tau_s(), Err(PiRnnError::Data { .. })));
    assert_eq!(table.tau_s().unwrap(), 300.0);
}

#[test]
fn csv_tables_and_their_errors_name_the_row() {
    let t = Table::from_csv_str("time_s, T0s ,P_1\n0,70,1.5\n300,71,2\n").unwrap();
    assert_eq!(t.columns(), ["time_s", "T0s", "P_1"]);
    assert_eq!(t.signal("T0s", 0..2).unwrap(), [70.0, 71.0]);
    let cases = [
        ("time_s,T0s\n0,70\n300,x\n", "row 2: column `T0s`: `x` is not a finite number"),
        ("time_s,T0s\n0,70\n300,NaN\n", "row 2: column `T0s`"),
        ("time_s,T0s\n0,70\n300,71\n600\n", "row 3: "),
        ("time_s,T0s\n", "row 1: no data rows"),
        ("time_s,time_s\n0,1\n", "column `time_s` appears twice"),
        // Physical ranges (`docs/formats.md` §4) and a strictly increasing time.
        ("time_s,T0s\n0,70\n300,-500\n", "row 2: column `T0s`: -500.0 is out of range"),
        ("time_s,Ts_3\n0,1e300\n", "row 1: column `Ts_3`: 1e300 is out of range"),
        ("time_s,P_1\n0,1\n300,-2\n", "row 2: column `P_1`: -2.0 is out of range"),
        ("time_s,T0r,q0\n0,50,1\n300,50,1e300\n", "row 2: column `q0`: 1e300 is out of range"),
        ("time_s,T0s\n0,70\n300,70\n300,70\n", "row 3: column `time_s`: 300.0 is not larger"),
        ("time_s,T0s\n0,70\n300,70\n200,70\n", "row 3: column `time_s`: 200.0 is not larger"),
    ];
    for (text, want) in cases {
        let err = Table::from_csv_str(text).unwrap_err().to_string();
        assert!(err.contains(want), "{err:?} should contain {want:?}");
    }
    assert!(matches!(
        Table::from_csv_str("a,b\n1,2\n1,inf\n"),
        Err(PiRnnError::Csv { row: 2, column: Some(c), .. }) if c == "b"
    ));
}

/// The supply/return pairs of the physics-informed loss come from the output names: one per
/// load (ascending id, whatever the output order), typed errors for a lone temperature or
/// no pair, and the violation share counts rows where any load has `Tc > Ts`.
#[test]
fn supply_return_pairs_from_output_names() {
    let outputs = dhs_signals::model_outputs(&[2, 1]);
    let pairs = crate::SupplyReturnPairs::from_outputs(&outputs).unwrap();
    let at = |name: &str| outputs.iter().position(|n| n == name).unwrap();
    assert_eq!(pairs.pairs(), &[(1, at("Ts_1"), at("Tc_1")), (2, at("Ts_2"), at("Tc_2"))]);
    let lone: Vec<String> = ["T0r", "Ts_1", "Tc_1", "Ts_3"].map(String::from).to_vec();
    let err = crate::SupplyReturnPairs::from_outputs(&lone).unwrap_err().to_string();
    assert!(err.contains("Tc_3"), "{err}");
    let none: Vec<String> = ["T0r", "q0"].map(String::from).to_vec();
    assert!(crate::SupplyReturnPairs::from_outputs(&none).is_err());
    // Rows of [Ts_1, Tc_1, Ts_3, Tc_3]: ordered, load 3 broken, both broken, equal (allowed).
    let names: Vec<String> = ["Ts_1", "Tc_1", "Ts_3", "Tc_3"].map(String::from).to_vec();
    let p = crate::SupplyReturnPairs::from_outputs(&names).unwrap();
    let y = [
        70.0, 40.0, 68.0, 41.0, 70.0, 40.0, 40.0, 41.0, 39.0, 40.0, 38.0, 41.0, 50.0, 50.0, 45.0,
        45.0,
    ];
    assert_eq!(p.violation_share(&y).unwrap(), 0.5);
    assert_eq!(p.max_violation(&y).unwrap(), 3.0);
    assert_eq!(p.max_violation(&y[..4]).unwrap(), -27.0);
    assert!(p.violation_share(&y[..3]).is_err());
}

/// `[train] physics_loss`: absent and `weight = 0` identify the same model bit for bit; a
/// positive weight trains with the penalty (a different training loss) and its model is
/// still a valid identification.
#[test]
fn identify_with_the_physics_loss() {
    let (net, table) = teacher_table(400);
    let cfg = identify_config();
    let run = |physics_loss| {
        let mut cfg = cfg.clone();
        cfg.train.physics_loss = physics_loss;
        crate::identify(&net, &table, &cfg, 5, &mut |_| {}).unwrap()
    };
    let plain = run(None);
    let zero = run(Some(rnn_core::PhysicsLossConfig { weight: 0.0 }));
    let losses = |r: &rnn_core::TrainReport| -> Vec<[u64; 3]> {
        r.history
            .iter()
            .map(|e| [e.train_loss.to_bits(), e.val_loss.to_bits(), e.val_fit.to_bits()])
            .collect()
    };
    assert_eq!(losses(&zero.report), losses(&plain.report));
    assert_eq!(zero.file, plain.file);
    assert_eq!(zero.safetensors().unwrap(), plain.safetensors().unwrap());
    let on = run(Some(rnn_core::PhysicsLossConfig { weight: 1.0 }));
    assert_ne!(on.report.history[0].train_loss, plain.report.history[0].train_loss);
    assert!(on.test.fit_mean.is_finite());
}

/// The linear kinds through the whole path: `[model]` TOML, identification on the teacher
/// data, `model.json` + safetensors bytes, the loader (bit-exact test metrics again), exact
/// step Jacobians of the physical model, and the ARX order search on the validation block.
#[test]
fn linear_kinds_identify_save_and_load() {
    let (net, table) = teacher_table(400);
    let cases = [
        (
            "[model]\nkind = \"arx\"\n[model.arx]\nna = [1, 2]\nnb = 2\nnk = [0, 1]\n",
            ModelKind::Arx,
        ),
        ("[model]\nkind = \"oe\"\n[model.oe]\nnb = 2\nnf = 1\nnk = 0\n", ModelKind::Oe),
        ("[model]\nkind = \"ss\"\n[model.ss]\norder = 3\n", ModelKind::Ss),
    ];
    for (text, kind) in cases {
        let mut cfg = identify_config();
        cfg.model = parse_model(text).unwrap();
        let mut epochs = 0;
        let out = crate::identify(&net, &table, &cfg, 3, &mut |_| epochs += 1).unwrap();
        assert_eq!(out.file.file.kind(), kind);
        let json = out.model_json().unwrap();
        let loaded = crate::LoadedModel::from_bytes(&json, &out.safetensors().unwrap()).unwrap();
        assert_eq!(loaded.trained_file(), &out.file, "{kind:?}");
        let rows = out.split.block("test").unwrap();
        let (u, y) = crate::normalised_io(loaded.file(), &table, rows).unwrap();
        let (test, _) =
            free_run_metrics(loaded.normalised(), loaded.outputs(), &u, &y, out.washout).unwrap();
        assert_eq!(test, out.test, "{kind:?}: bit-exact metrics after the round trip");
        check_jacobians_fd(loaded.model(), 4);
        match kind {
            ModelKind::Arx => {
                let trials = out.file.arx_search.as_ref().expect("ARX records its search");
                assert_eq!(trials.len(), 4);
                let best = trials.iter().map(|t| t.val_fit).fold(f64::NEG_INFINITY, f64::max);
                assert_eq!(out.report.best_val_fit, best);
                let crate::Architecture::Arx { arx: Some(chosen) } = out.file.file.architecture
                else {
                    panic!("an ARX file with its orders")
                };
                let t = trials.iter().find(|t| t.val_fit == best).unwrap();
                assert_eq!((chosen.na, chosen.nb, chosen.nk), (t.na, t.nb, t.nk));
                assert_eq!((epochs, out.report.best_epoch), (0, 0));
                assert!(json.contains("\"arx_search\""));
            }
            ModelKind::Oe => {
                let crate::Architecture::Oe { oe: o } = out.file.file.architecture else {
                    panic!("OE")
                };
                assert_eq!((o.nb, o.nf, o.nk), (2, 1, 0));
                assert_eq!(epochs, cfg.train.epochs);
            }
            _ => {
                assert_eq!(
                    out.file.file.architecture,
                    crate::Architecture::Ss { ss: rnn_core::SsOrder { order: 3 } }
                );
                assert_eq!(SequenceModel::dims(loaded.normalised()).n_x, 3);
                assert_eq!(epochs, cfg.train.epochs);
            }
        }
    }
}
