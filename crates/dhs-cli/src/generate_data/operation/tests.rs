//! The operating-data experiment on two days of the Mannheim season: the history it writes
//! is read back by the history reader and trained on; the excitation is ±2 K on the first
//! day only; noise and missing cells follow the seed.

use std::path::{Path, PathBuf};

use dhs_signals::history::History;

use super::{OperationArgs, OperationKind, run};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn args(excite_days: usize, noise: bool, missing: f64) -> OperationArgs {
    OperationArgs {
        operation: Some(OperationKind::HeatingCurve),
        scenario: Some(root().join("configs/control/season_mannheim.toml")),
        start: Some("01-10".into()),
        days: Some(2),
        excite_days,
        excite_k: 2.0,
        excite_hold_h: 1.0,
        noise_k: if noise { 0.1 } else { 0.0 },
        noise_rel: if noise { 0.01 } else { 0.0 },
        missing,
        year: 2023,
    }
}

fn generate(dir: &Path, name: &str, a: &OperationArgs, seed: u64) -> (String, serde_json::Value) {
    let out = dir.join(format!("{name}.csv"));
    let meta = dir.join(format!("{name}.meta.json"));
    run(&root().join("configs/aroma.toml"), seed, &out, &meta, a).unwrap();
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&meta).unwrap()).unwrap();
    (std::fs::read_to_string(&out).unwrap(), meta)
}

fn column(h: &History, name: &str) -> Vec<f64> {
    let n = h.columns().len();
    let c = h.columns().iter().position(|x| x == name).unwrap();
    h.values().iter().skip(c).step_by(n).copied().collect()
}

#[test]
fn heating_curve_history_with_excitation_noise_and_gaps() {
    let tmp = tempfile::Builder::new().prefix("xtask-operation-").tempdir().unwrap();
    let dir = tmp.path();
    // Clean runs: the excitation alone changes T0s, by ±2 K (clamped to [65, 85] °C) on the
    // first day, not at all on the second.
    let (plain, _) = generate(dir, "plain", &args(0, false, 0.0), 3);
    let (excited, meta) = generate(dir, "excited", &args(1, false, 0.0), 3);
    let (hp, he) =
        (History::from_csv_str(&plain).unwrap(), History::from_csv_str(&excited).unwrap());
    assert_eq!((hp.n_rows(), he.n_rows()), (576, 576));
    assert!(plain.lines().nth(1).unwrap().starts_with("2023-01-10T00:00:00+01:00,"));
    assert_eq!(hp.time_s()[1] - hp.time_s()[0], 300.0);
    let (t_p, t_e) = (column(&hp, "T0s"), column(&he, "T0s"));
    let mut signs = [0, 0];
    for k in 0..576 {
        let d = t_e[k] - t_p[k];
        if k < 288 {
            let clamped = (t_p[k] + 2.0 > 85.0) || (t_p[k] - 2.0 < 65.0);
            assert!(clamped || (d.abs() - 2.0).abs() < 1e-3, "sample {k}: {d}");
            signs[usize::from(d > 0.0)] += 1;
        } else {
            assert!(d.abs() < 1e-3, "sample {k}: {d} after the excitation");
        }
    }
    assert!(signs[0] > 0 && signs[1] > 0, "{signs:?}");
    assert_eq!(meta["seed"], 3);
    assert_eq!(meta["excitation"]["hold_steps"], 12);
    // The customers' demand is untouched by the excitation.
    assert_eq!(column(&hp, "P_1"), column(&he, "P_1"));
    assert!(hp.columns().iter().any(|c| c == "T_out"));

    // Noise and 1 % missing cells, seeded: the same seed gives the same file.
    let (noisy, meta) = generate(dir, "noisy", &args(1, true, 0.01), 3);
    let (again, _) = generate(dir, "again", &args(1, true, 0.01), 3);
    assert_eq!(noisy, again);
    let (cells, empty) = (
        meta["missing"]["cells"].as_u64().unwrap(),
        meta["missing"]["empty_cells"].as_u64().unwrap(),
    );
    assert_eq!(cells, 576 * 26);
    // Binomial(14976, 0.01): mean 150, std 12.
    assert!((100..200).contains(&empty), "{empty} empty cells");
    let hn = History::from_csv_str(&noisy).unwrap();
    let nan = hn.values().iter().filter(|v| v.is_nan()).count() as u64;
    assert_eq!(nan, empty);
    let d: Vec<f64> = column(&hn, "Ts_1")
        .iter()
        .zip(column(&he, "Ts_1"))
        .filter(|(a, _)| !a.is_nan())
        .map(|(a, b)| a - b)
        .collect();
    let std = (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt();
    assert!((0.08..0.12).contains(&std), "temperature noise std {std}");

    // The history trains through the history path.
    let config = dir.join("pi_gru.toml");
    std::fs::write(
        &config,
        format!(
            "network = {:?}\n[model]\nkind = \"pi_gru\"\nhidden = [3, 3, 3, 4, 8, 9]\n\
             [split]\ntrain = 0.6\nval = 0.2\n\
             [train]\nepochs = 1\nwindow_len = 60\nwashout = 10\nbatch_size = 4\n",
            root().join("configs/aroma.toml").display().to_string()
        ),
    )
    .unwrap();
    let model = dir.join("model");
    crate::train::run(crate::train::TrainArgs::for_test(&config, &dir.join("noisy.csv"), &model))
        .unwrap();
    assert!(model.join("model.json").exists());
}
