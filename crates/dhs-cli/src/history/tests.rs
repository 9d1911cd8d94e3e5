//! `train`, `evaluate` and `predict` on a history CSV (ISO 8601 stamps, dropped rows, empty
//! cells) made from a short AROMA data set, and the history errors naming file and column.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::evaluate::{EvaluateArgs, read_model};
use crate::predict::PredictArgs;
use crate::train::TrainArgs;
use crate::{csvio, evaluate, predict, train};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The AROMA MPRBS data set of 400 samples as a history: `time` in ISO 8601 at +01:00 from
/// 2024-01-10T00:00+01:00, rows `drop` left out, the cells `(row, column)` of `empty` empty.
fn history_text(drop: &[usize], empty: &[(usize, &str)]) -> String {
    let net = csvio::read_network(&root().join("configs/aroma.toml")).unwrap();
    let cfg =
        crate::generate_data::read_mprbs_config(&root().join("configs/data/aroma_mprbs.toml"))
            .unwrap();
    let ds = dhs_sim::generate_mprbs(&net, &cfg, 400, 3).unwrap();
    let regular = csvio::format_dataset(&ds);
    let mut lines = regular.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header[0], "time_s");
    let mut out = String::from("time,");
    out.push_str(&header[1..].join(","));
    out.push('\n');
    let t0 = dhs_signals::history::parse_iso_time("2024-01-10T00:00+01:00").unwrap().0 as i64;
    for (k, line) in lines.enumerate() {
        if drop.contains(&k) {
            continue;
        }
        let fields: Vec<&str> = line.split(',').collect();
        let t = t0 + fields[0].parse::<f64>().unwrap() as i64;
        let _ = write!(out, "{}", dhs_signals::history::format_iso_time(t, 60));
        for (c, f) in fields.iter().enumerate().skip(1) {
            out.push(',');
            if !empty.contains(&(k, header[c])) {
                out.push_str(f);
            }
        }
        out.push('\n');
    }
    out
}

fn config(dir: &Path) -> PathBuf {
    let config = dir.join("pi_gru.toml");
    std::fs::write(
        &config,
        format!(
            "network = {:?}\n[model]\nkind = \"pi_gru\"\nhidden = [3, 3, 3, 4, 8, 9]\n\
             [split]\ntrain = 0.6\nval = 0.2\n\
             [train]\nepochs = 2\nwindow_len = 60\nwashout = 10\nbatch_size = 4\n",
            root().join("configs/aroma.toml").display().to_string()
        ),
    )
    .unwrap();
    config
}

fn train_args(config: &Path, data: &Path, out: &Path) -> TrainArgs {
    TrainArgs::for_test(config, data, out)
}

fn err_line(r: anyhow::Result<()>) -> String {
    let e = r.expect_err("an error");
    e.chain().map(|c| c.to_string()).collect::<Vec<_>>().join(": ")
}

/// Rows 100..=105 dropped (six samples, longer than the 900 s that are interpolated),
/// rows 200 and 201 dropped (two samples: interpolated), a T0r cell empty at row 300 (one
/// sample: interpolated): train, evaluate and predict read it, mask the long gap and report it.
#[test]
fn train_evaluate_predict_on_a_history() {
    let tmp = tempfile::Builder::new().prefix("xtask-history-").tempdir().unwrap();
    let dir = tmp.path();
    let drop: Vec<usize> = (100..106).chain([200, 201]).collect();
    let data = dir.join("history.csv");
    std::fs::write(&data, history_text(&drop, &[(300, "T0r")])).unwrap();
    let config = config(dir);
    let out = dir.join("model");
    train::run(train_args(&config, &data, &out)).unwrap();
    let model = read_model(&out).unwrap();
    assert_eq!(model.tau_s(), 300.0);
    let trained: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("model.json")).unwrap()).unwrap();
    let masked = &trained["masked"];
    // Only the six-sample gap is missing: all in the training block (rows 0..240).
    assert_eq!(masked["train"]["missing_rows"], 6, "{masked}");
    assert_eq!(masked["train"]["runs"], 2, "{masked}");
    assert_eq!(masked["val"]["missing_rows"], 0, "{masked}");
    assert_eq!(trained["test"]["masked"]["missing_rows"], 0);

    let eval = |split: &str| {
        evaluate::run(EvaluateArgs {
            model: out.clone(),
            data: data.clone(),
            split: split.into(),
            washout: None,
            record_validation_error: false,
            history: Default::default(),
        })
    };
    eval("all").unwrap();
    eval("test").unwrap();

    let pred = dir.join("pred.csv");
    predict::run(PredictArgs {
        model: out.clone(),
        inputs: data.clone(),
        out: pred.clone(),
        history: Default::default(),
    })
    .unwrap();
    let text = std::fs::read_to_string(&pred).unwrap();
    let rows: Vec<&str> = text.lines().skip(1).collect();
    assert_eq!(rows.len(), 400, "the resampled grid");
    for (k, row) in rows.iter().enumerate() {
        let empty = row.split(',').skip(1).all(str::is_empty);
        assert_eq!(empty, (100..106).contains(&k), "row {k}: {row}");
    }
    // The time stamps are the bin starts in seconds since 1970-01-01Z.
    let t0 = dhs_signals::history::parse_iso_time("2024-01-09T23:00Z").unwrap().0;
    assert_eq!(rows[1].split(',').next().unwrap().parse::<f64>().unwrap(), t0 + 300.0);
}

#[test]
fn history_errors_name_file_and_column() {
    let tmp = tempfile::Builder::new().prefix("xtask-history-err-").tempdir().unwrap();
    let dir = tmp.path();
    let config = config(dir);
    let out = dir.join("model");
    let run = |name: &str, text: &str| {
        let data = dir.join(name);
        std::fs::write(&data, text).unwrap();
        (err_line(train::run(train_args(&config, &data, &out))), data.display().to_string())
    };
    // T0r empty in every row.
    let all: Vec<(usize, &str)> = (0..400).map(|k| (k, "T0r")).collect();
    let (e, path) = run("no_t0r.csv", &history_text(&[], &all));
    assert!(e.starts_with(&path), "{e}");
    assert!(e.contains("column `T0r`: no value in any row"), "{e}");
    // Unknown column, unparsable cell, non-monotone time.
    let good = history_text(&[], &[]);
    let (e, _) = run(
        "unknown.csv",
        &good.replacen("time,", "time,flow_x,", 1).replace("+01:00,", "+01:00,1,"),
    );
    assert!(e.contains("column `flow_x`: unknown column"), "{e}");
    let bad_cell = {
        let mut l: Vec<String> = good.lines().map(str::to_string).collect();
        let mut f: Vec<String> = l[5].split(',').map(str::to_string).collect();
        f[1] = "7O.1".into();
        l[5] = f.join(",");
        l.join("\n") + "\n"
    };
    let (e, _) = run("cell.csv", &bad_cell);
    assert!(e.contains("row 5, column `T0s`: \"7O.1\" is not a finite number"), "{e}");
    let swapped = {
        let mut l: Vec<String> = good.lines().map(str::to_string).collect();
        l.swap(7, 8);
        l.join("\n") + "\n"
    };
    let (e, _) = run("order.csv", &swapped);
    assert!(e.contains("row 8, column `time`") && e.contains("is not after"), "{e}");
    // Too short for one window: a long gap every 50 samples leaves no run of 61.
    let drop: Vec<usize> = (0..400).filter(|k| k % 50 < 5).collect();
    let (e, path) = run("short.csv", &history_text(&drop, &[]));
    assert!(e.starts_with(&path), "{e}");
    assert!(e.contains("has no run of 61 samples without a missing value"), "{e}");
}
