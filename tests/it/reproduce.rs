//! `cargo xtask reproduce-paper` end to end on the tiny study (`tests/fixtures/tiny/`: two
//! loads, 1440 MPRBS samples, three grid entries of 30 epochs, an 8-step control day), through
//! the `xtask` library.
//!
//! - every stage runs and every artefact exists, parses and is consistent: the manifest lists
//!   every unit directory and each holds the summary of its key; the test FIT in the grid
//!   summaries is the free-run FIT recomputed here from `model.json` + `model.safetensors` and
//!   the data CSV; `results.md` shows those numbers; the physics-informed loss stage compares
//!   the grid's GRU with its penalised twin, whose FIT and order violations recompute from
//!   the saved models; the plant-fidelity stage trains the grid's models on the data of the
//!   tiny network with pipe walls, whose differences from stage 2's data recompute from the
//!   two CSVs; the control days close their energy balance; the figures (FIT curves,
//!   prediction traces, the control day and its inputs) are SVG documents.
//!
//! The resume, shard and stale-unit tests on the same study: `reproduce_resume`.
//!
//! Nothing here asserts a timing.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::Value;

pub(super) fn study() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/tiny/study.toml")
}

/// A fresh scratch directory for one test, removed when the guard drops.
pub(super) fn scratch(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new().prefix(&format!("dhs-it-{name}-")).tempdir().unwrap()
}

/// The quick profile of the tiny study into `dir/results` and `dir/docs`, with criterion
/// results read from `dir/criterion` (none unless a test writes some).
pub(super) fn run_tiny(dir: &Path) {
    let mut args = xtask::ReproduceArgs::new(true);
    args.study = study();
    args.out = Some(dir.join("results"));
    args.docs = Some(dir.join("docs"));
    args.criterion = Some(dir.join("criterion"));
    xtask::reproduce_paper(args).expect("reproduce-paper on the tiny study");
}

/// The quick profile of the tiny study into `results` and `docs`, with a shard and a policy
/// for stale units.
pub(super) fn run_tiny_with(
    results: &Path,
    docs: &Path,
    shard: Option<xtask::Shard>,
    stale: xtask::StalePolicy,
) -> Result<(), String> {
    let mut args = xtask::ReproduceArgs::new(true);
    args.study = study();
    args.out = Some(results.to_path_buf());
    args.docs = Some(docs.to_path_buf());
    args.criterion = Some(results.join("no-criterion"));
    args.shard = shard;
    args.stale = stale;
    xtask::reproduce_paper(args).map_err(|e| format!("{e:#}"))
}

/// One benchmark result as criterion 0.8 writes it (`<dir>/new/`, times in ns).
fn write_criterion_result(criterion: &Path, id: &str, mean_ns: f64) {
    let new = criterion.join(id).join("new");
    std::fs::create_dir_all(&new).unwrap();
    let est = |c: f64| {
        serde_json::json!({"confidence_interval": {"confidence_level": 0.95,
            "lower_bound": 0.8 * c, "upper_bound": 1.25 * c},
            "point_estimate": c, "standard_error": 0.05 * c})
    };
    let estimates = serde_json::json!({"mean": est(mean_ns), "median": est(mean_ns),
        "median_abs_dev": est(0.1 * mean_ns), "slope": est(mean_ns), "std_dev": est(0.1 * mean_ns)});
    std::fs::write(new.join("estimates.json"), estimates.to_string()).unwrap();
    let bench = serde_json::json!({"group_id": id, "function_id": null, "value_str": null,
        "throughput": null, "full_id": id, "directory_name": id, "title": id});
    std::fs::write(new.join("benchmark.json"), bench.to_string()).unwrap();
}

pub(super) fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

pub(super) fn json(path: &Path) -> Value {
    serde_json::from_str(&read(path)).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A numeric CSV: header and rows (a field that is not a number is NaN).
fn numeric_csv(text: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    let header = reader.headers().unwrap().iter().map(str::to_string).collect();
    let rows = reader
        .records()
        .map(|r| r.unwrap().iter().map(|v| v.parse().unwrap_or(f64::NAN)).collect())
        .collect();
    (header, rows)
}

/// Position of column `name` in a CSV header.
fn column(header: &[String], name: &str) -> usize {
    header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column `{name}`"))
}

/// Unit directories of a results directory by unit name without the key (`grid-gru-seed1`).
pub(super) fn units(results: &Path) -> BTreeMap<String, PathBuf> {
    let mut map = BTreeMap::new();
    for e in std::fs::read_dir(results).unwrap().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if e.path().join("summary.json").is_file() && !name.starts_with('.') {
            let (stem, key) = name.rsplit_once('-').unwrap();
            assert_eq!(key.len(), 16, "{name}: unit names end in a 16-digit key");
            map.insert(stem.to_string(), e.path());
        }
    }
    map
}

fn assert_svg(path: &Path) {
    let text = read(path);
    assert!(
        text.starts_with("<svg") && text.trim_end().ends_with("</svg>"),
        "{}: not an SVG document",
        path.display()
    );
    assert!(text.contains("<text") && (text.contains("<path") || text.contains("<polyline")));
}

/// Free-run test FIT of a trained model, recomputed like `cargo xtask evaluate --split test`.
fn recomputed_test_fit(model_dir: &Path, data_csv: &Path) -> f64 {
    let model_json = read(&model_dir.join("model.json"));
    let bytes = std::fs::read(model_dir.join("model.safetensors")).unwrap();
    let loaded = pi_rnn::LoadedModel::from_bytes(&model_json, &bytes).expect("model loads");
    let rows = loaded.split().expect("a trained model records its split").block("test").unwrap();
    let washout = loaded.washout().expect("a trained model records its washout");
    let table = pi_rnn::Table::from_csv_str(&read(data_csv)).unwrap();
    let file = loaded.file();
    let (u, y) = pi_rnn::normalised_io(file, &table, rows).unwrap();
    let (metrics, _) =
        pi_rnn::free_run_metrics(loaded.normalised(), &file.outputs, &u, &y, washout).unwrap();
    metrics.fit_mean
}

/// Share (%) of the test samples after the washout in which the free-run prediction of a
/// trained model has `Tc_<id> > Ts_<id>` for some load, and the largest `Tc_<id> − Ts_<id>`
/// (K), recomputed from the column names without `pi_rnn::SupplyReturnPairs`.
fn recomputed_violations(model_dir: &Path, data_csv: &Path) -> (f64, f64) {
    let model_json = read(&model_dir.join("model.json"));
    let bytes = std::fs::read(model_dir.join("model.safetensors")).unwrap();
    let loaded = pi_rnn::LoadedModel::from_bytes(&model_json, &bytes).expect("model loads");
    let rows = loaded.split().unwrap().block("test").unwrap();
    let washout = loaded.washout().unwrap();
    let table = pi_rnn::Table::from_csv_str(&read(data_csv)).unwrap();
    let file = loaded.file();
    let (u, y) = pi_rnn::normalised_io(file, &table, rows).unwrap();
    let (_, pred) =
        pi_rnn::free_run_metrics(loaded.normalised(), &file.outputs, &u, &y, washout).unwrap();
    let n_y = file.outputs.len();
    let stats: Vec<[f64; 2]> = file.outputs.iter().map(|n| file.signals[n]).collect();
    let pairs: Vec<(usize, usize)> = file
        .outputs
        .iter()
        .enumerate()
        .filter_map(|(i, n)| {
            let id = n.strip_prefix("Ts_")?;
            Some((i, file.outputs.iter().position(|m| *m == format!("Tc_{id}"))?))
        })
        .collect();
    assert!(!pairs.is_empty());
    let (mut bad, mut worst, mut n) = (0, f64::NEG_INFINITY, 0);
    for row in pred.chunks_exact(n_y).skip(washout) {
        let phys = |j: usize| stats[j][0] + stats[j][1] * row[j];
        let gaps: Vec<f64> = pairs.iter().map(|&(ts, tc)| phys(tc) - phys(ts)).collect();
        bad += usize::from(gaps.iter().any(|&g| g > 0.0));
        worst = gaps.iter().copied().fold(worst, f64::max);
        n += 1;
    }
    (100.0 * bad as f64 / n as f64, worst)
}

#[test]
fn tiny_study_runs_every_stage_with_consistent_artefacts() {
    let tmp = scratch("reproduce-e2e");
    let dir = tmp.path();
    run_tiny(dir);
    let results = dir.join("results");
    let docs = dir.join("docs");

    // The manifest lists every unit, each exists with the summary of its own key.
    let manifest = json(&results.join("manifest.json"));
    assert_eq!(manifest["format"], "dhs-reproduce/1");
    assert_eq!(manifest["profile"], "quick");
    let listed = manifest["units"].as_array().unwrap();
    let found = units(&results);
    assert_eq!(listed.len(), found.len(), "manifest lists every unit directory");
    for u in listed {
        let unit_dir = PathBuf::from(u["dir"].as_str().unwrap());
        let record = json(&unit_dir.join("summary.json"));
        let name = u["unit"].as_str().unwrap();
        assert!(name.ends_with(record["key"].as_str().unwrap()), "{name}");
        assert_eq!(
            format!("{}-{}", record["name"].as_str().unwrap(), record["key"].as_str().unwrap()),
            name
        );
        assert_eq!(u["cached"], false, "a fresh directory computes everything");
    }
    // The plan listed every unit before any ran, and the run ran exactly those.
    let plan = json(&results.join("plan.json"));
    let mut planned: Vec<&str> =
        plan.as_array().unwrap().iter().map(|u| u["unit"].as_str().unwrap()).collect();
    let mut ran: Vec<&str> = listed.iter().map(|u| u["unit"].as_str().unwrap()).collect();
    planned.sort_unstable();
    ran.sort_unstable();
    assert_eq!(planned, ran, "the run's units are the plan's");
    let stages: Vec<&str> = found.keys().map(String::as_str).collect();
    assert_eq!(
        stages,
        [
            "control-gru",
            "control-pi_gru",
            "control-rule",
            "data",
            "fidelity-data",
            "fidelity-gru-seed1",
            "fidelity-pi_gru-seed1",
            "grid-gru-seed1",
            "grid-pi_gru-seed1",
            "grid-pi_gru_half-seed1",
            "linear",
            "network",
            "physics-gru-seed1",
            "robustness-pi_gru-seed1-v1",
            "robustness-pi_gru-seed1-v2",
            "robustness-pi_gru-seed1-v3",
            "robustness-pi_gru-seed1-v4",
            "selection-gru-rmsprop-seed1",
            "selection-lstm-adam-seed1",
            "selection-lstm-rmsprop-seed1",
        ]
    );
    let hashes = manifest["config_hashes"].as_object().unwrap();
    for f in [
        "study.toml",
        "network.toml",
        "mprbs.toml",
        "scenario.toml",
        "day.csv",
        "pi_gru.toml",
        "gru_physics_loss.toml",
        "lstm.toml",
        "network_walls.toml",
    ] {
        assert!(hashes.keys().any(|k| k.ends_with(f)), "config hash of {f}");
    }

    // Stage 1: the network.
    let net = json(&found["network"].join("summary.json"))["summary"].clone();
    assert_eq!(net["loads"], 2);
    assert_eq!(net["reduced_edges"], serde_json::json!([[0, 1], [1, 2]]));
    json(&found["network"].join("graph.json"));
    assert_svg(&found["network"].join("graphs.svg"));

    // Stage 2: the data sets, the half is the first half of the full one.
    let data = json(&found["data"].join("summary.json"))["summary"].clone();
    assert_eq!(data["samples"], 1440);
    assert_eq!(data["half_samples"], 720);
    let full_csv = found["data"].join("mprbs.csv");
    let (header, rows) = numeric_csv(&read(&full_csv));
    let (half_header, half_rows) = numeric_csv(&read(&found["data"].join("mprbs_half.csv")));
    assert_eq!(rows.len(), 1440);
    assert_eq!((half_header, half_rows.len()), (header.clone(), 720));
    assert_eq!(&rows[..720], &half_rows[..]);
    for c in ["time_s", "T0s", "P_1", "P_2", "T0r", "q0", "Ts_1", "Tc_1", "qc_2"] {
        assert!(header.iter().any(|h| h == c), "data column {c}");
    }
    assert_eq!(json(&found["data"].join("mprbs.meta.json"))["seed"], 3);

    // Stage 3: the grid. FIT recomputed from the saved model = the summary's.
    let doc = read(&docs.join("results.md"));
    for (entry, label) in [
        ("pi_gru", "PI-GRU 10 (full data)"),
        ("gru", "GRU 4 (full data)"),
        ("pi_gru_half", "PI-GRU 10 (half data)"),
    ] {
        let unit = &found[&format!("grid-{entry}-seed1")];
        let s = json(&unit.join("summary.json"))["summary"].clone();
        let fit = s["fit"].as_f64().unwrap();
        let again = recomputed_test_fit(unit, &full_csv);
        assert!((fit - again).abs() < 1e-9, "{entry}: summary FIT {fit}, recomputed {again}");
        let (history_header, history) = numeric_csv(&read(&unit.join("history.csv")));
        let val_fit = column(&history_header, "val_fit");
        assert_eq!(history.len(), s["epochs_run"].as_u64().unwrap() as usize);
        assert_eq!(history.len(), 30);
        // The kept model is the best validation epoch of the history.
        let best = s["best_epoch"].as_u64().unwrap() as usize;
        let best_val = history.iter().map(|r| r[val_fit]).fold(f64::MIN, f64::max);
        assert_eq!(history[best - 1][val_fit], best_val);
        assert_eq!(s["best_val_fit"].as_f64().unwrap(), best_val);
        // The table row of results.md shows these numbers.
        let row = doc.lines().find(|l| l.starts_with(&format!("| {label} |"))).unwrap();
        assert!(row.contains(&format!("| {fit:.1} ± 0.0 |")), "{row}");
        assert!(row.contains(&format!("| {} |", s["n_v"])), "{row}");
        if entry == "pi_gru_half" {
            assert_eq!(s["split"]["test"][1], 720, "the half entry uses the first half");
        }
    }
    assert_svg(&docs.join("figures/tiny_fit.svg"));

    // Stage 3a: the model selection. The GRU with Adam is the grid's unit (no
    // `selection-gru-adam`); the others are trained with the optimizer of the study, so the
    // GRU with RMSProp is another model than the grid's; their rows show their numbers.
    let grid_gru = json(&found["grid-gru-seed1"].join("summary.json"))["summary"].clone();
    for (unit, kind, label) in [
        ("selection-gru-rmsprop-seed1", "gru", "| GRU | `tests/fixtures/tiny/train/gru.toml` |"),
        ("selection-lstm-adam-seed1", "lstm", "| LSTM | `tests/fixtures/tiny/train/lstm.toml` |"),
        (
            "selection-lstm-rmsprop-seed1",
            "lstm",
            "| LSTM | `tests/fixtures/tiny/train/lstm.toml` |",
        ),
    ] {
        let dir = &found[unit];
        let s = json(&dir.join("summary.json"))["summary"].clone();
        let fit = s["fit"].as_f64().unwrap();
        let again = recomputed_test_fit(dir, &full_csv);
        assert!((fit - again).abs() < 1e-9, "{unit}: summary FIT {fit}, recomputed {again}");
        assert_eq!(json(&dir.join("model.json"))["kind"], kind, "{unit}");
        assert_eq!(s["n_x"], 4, "{unit}");
        let optimizer = if unit.contains("rmsprop") { "RMSProp" } else { "Adam" };
        let row = doc
            .lines()
            .find(|l| l.starts_with(label) && l.contains(&format!("| {optimizer} |")))
            .unwrap_or_else(|| panic!("{unit}: no row in section 3a"));
        assert!(row.contains(&format!("| {fit:.1} ± 0.0 |")), "{row}");
    }
    let rms = json(&found["selection-gru-rmsprop-seed1"].join("summary.json"))["summary"].clone();
    assert_ne!(rms["fit"], grid_gru["fit"], "RMSProp trains another GRU than the grid's Adam");
    let adam_row = doc
        .lines()
        .find(|l| {
            l.starts_with("| GRU | `tests/fixtures/tiny/train/gru.toml` |")
                && l.contains("Adam (grid `gru`)")
        })
        .expect("the GRU with Adam is the grid's unit");
    assert!(adam_row.contains(&format!("| {:.1} ± 0.0 |", grid_gru["fit"].as_f64().unwrap())));
    assert!(doc.contains("## 3a. Model selection"), "section 3a");

    // Stage 3b: the physics-informed loss. The model without it is the grid's GRU (same FIT),
    // the one with it is saved in the unit and its FIT and order violations recompute from it.
    let unit = &found["physics-gru-seed1"];
    let s = json(&unit.join("summary.json"))["summary"].clone();
    let grid_gru = json(&found["grid-gru-seed1"].join("summary.json"))["summary"].clone();
    assert_eq!(s["without"]["fit"], grid_gru["fit"]);
    assert_eq!(s["weight"], 1.0);
    // The plant itself keeps every load's supply above its outlet temperature.
    assert_eq!(s["data_violation_pct"], 0.0);
    assert!(s["data_max_violation_k"].as_f64().unwrap() < 0.0, "{}", s["data_max_violation_k"]);
    let with_fit = s["with"]["fit"].as_f64().unwrap();
    let again = recomputed_test_fit(unit, &full_csv);
    assert!((with_fit - again).abs() < 1e-9, "physics: summary FIT {with_fit}, recomputed {again}");
    for (which, dir) in [("with", unit), ("without", &found["grid-gru-seed1"])] {
        let (share, worst) = recomputed_violations(dir, &full_csv);
        let got = s[which]["violation_pct"].as_f64().unwrap();
        assert!((got - share).abs() < 1e-9, "{which}: violation {got} %, recomputed {share} %");
        assert_eq!(s[which]["max_violation_k"].as_f64().unwrap(), worst, "{which}");
    }
    assert!(doc.contains("## 3b. Physics-informed loss"));
    assert!(doc.contains("On our data the penalty"), "section 3b states the outcome");
    for (label, which) in
        [("GRU 4 (full data)", "without"), ("GRU 4 + physics-informed loss (full data)", "with")]
    {
        let fit = s[which]["fit"].as_f64().unwrap();
        let v = s[which]["violation_pct"].as_f64().unwrap();
        let row = doc
            .lines()
            .find(|l| l.starts_with(&format!("| {label} | {fit:.1} ± 0.0 |")))
            .unwrap_or_else(|| panic!("a section 3b row for {label}"));
        assert!(row.contains(&format!("| {v:.2} ± 0.00 |")), "{row}");
    }
    // Stage 3c: the linear baselines. FIT recomputed from each saved model = the summary's,
    // and results.md shows the row with the recorded orders.
    let lin = json(&found["linear"].join("summary.json"))["summary"].clone();
    assert_eq!(lin["seed"], 1);
    assert!(doc.contains("## 3c. Linear baselines"));
    for (r, (name, label, epochs)) in lin["rows"].as_array().unwrap().iter().zip([
        ("arx", "ARX", 0),
        ("oe", "OE", 30),
        ("ss", "SS 4", 30),
    ]) {
        assert_eq!(r["name"], name);
        let model = found["linear"].join(name);
        let fit = r["fit"].as_f64().unwrap();
        let again = recomputed_test_fit(&model, &full_csv);
        assert!((fit - again).abs() < 1e-9, "{name}: summary FIT {fit}, recomputed {again}");
        assert_eq!(r["epochs_run"], epochs, "{name}");
        let file = json(&model.join("model.json"));
        assert_eq!(file["kind"], name);
        let row = doc.lines().find(|l| l.starts_with(&format!("| {label} |"))).unwrap();
        let orders = r["orders"].as_str().unwrap();
        assert!(row.contains(&format!("| {orders} | {fit:.1} |")), "{row}");
    }
    assert_eq!(
        json(&found["linear"].join("arx/model.json"))["arx_search"].as_array().unwrap().len(),
        4
    );

    // Stage 3d: plant fidelity. The data set of the network with pipe walls has stage 2's
    // inputs and other outputs; the recorded differences recompute from the two CSVs; each
    // model trained on it is saved in its unit (FIT recomputed on the fidelity data), and the
    // section shows both plants' FITs and the PI-minus-standard gap of each plant.
    let fid = json(&found["fidelity-data"].join("summary.json"))["summary"].clone();
    assert!(fid["network"].as_str().unwrap().ends_with("network_walls.toml"));
    assert_eq!(fid["data"]["samples"], 1440);
    assert_eq!(fid["data"]["seed"], 3);
    let walls_csv = found["fidelity-data"].join("mprbs.csv");
    let (walls_header, walls_rows) = numeric_csv(&read(&walls_csv));
    assert_eq!(walls_header, header);
    assert_eq!(walls_rows.len(), rows.len());
    let diff: BTreeMap<String, (f64, f64)> = fid["difference"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            let d = &e[1];
            (
                e[0].as_str().unwrap().to_string(),
                (d["mean_abs"].as_f64().unwrap(), d["max_abs"].as_f64().unwrap()),
            )
        })
        .collect();
    for c in ["T0s", "P_1", "P_2", "T0r", "q0", "Ts_1", "Tc_1", "qc_1", "Ts_2", "Tc_2", "qc_2"] {
        let j = column(&header, c);
        let d: Vec<f64> = rows.iter().zip(&walls_rows).map(|(a, b)| (a[j] - b[j]).abs()).collect();
        let mean = d.iter().sum::<f64>() / d.len() as f64;
        let max = d.iter().copied().fold(0.0, f64::max);
        let (m, x) = diff[c];
        assert!((m - mean).abs() < 1e-9 && (x - max).abs() < 1e-9, "{c}: {m} {x} vs {mean} {max}");
        if c == "T0s" || c.starts_with("P_") {
            assert_eq!(max, 0.0, "{c}: both plants get the same inputs");
        }
    }
    assert!(diff["Ts_2"].0 > 0.0, "the pipe walls change the load supply temperature");
    assert!(doc.contains("## 3d. Plant fidelity: the grid on tiny with pipe walls"));
    assert!(doc.contains("Both data sets have the same inputs"), "section 3d states the inputs");
    let mut fits = BTreeMap::new();
    for (entry, label) in [("pi_gru", "PI-GRU 10 (full data)"), ("gru", "GRU 4 (full data)")] {
        let unit = &found[&format!("fidelity-{entry}-seed1")];
        let s = json(&unit.join("summary.json"))["summary"].clone();
        let fit = s["fit"].as_f64().unwrap();
        let again = recomputed_test_fit(unit, &walls_csv);
        assert!((fit - again).abs() < 1e-9, "fidelity {entry}: FIT {fit}, recomputed {again}");
        assert_eq!(s["epochs_run"], 30);
        let grid_fit = json(&found[&format!("grid-{entry}-seed1")].join("summary.json"))["summary"]
            ["fit"]
            .as_f64()
            .unwrap();
        assert_ne!(fit, grid_fit, "{entry}: another data set, another model");
        let row = format!("| {label} | {} | {grid_fit:.1} ± 0.0 | {fit:.1} ± 0.0 | – |", s["n_x"]);
        assert!(doc.contains(&row), "section 3d row {row}");
        fits.insert(entry, (grid_fit, fit));
    }
    let (pi, gru) = (fits["pi_gru"], fits["gru"]);
    let gaps = format!("| pi_gru − gru | {:+.1} | {:+.1} | – |", pi.0 - gru.0, pi.1 - gru.1);
    assert!(doc.contains(&gaps), "section 3d gap row {gaps}");

    // Stage 4: the control day, cut to the profile's 8 steps; the energy balance closes.
    for (stage, label) in [
        ("control-pi_gru", "NMPC (PI-GRU)"),
        ("control-gru", "NMPC (GRU)"),
        ("control-rule", "rule-based (T0s = 75 °C)"),
    ] {
        let s = json(&found[stage].join("summary.json"))["summary"].clone();
        assert_eq!(s["steps"], 8, "{stage}");
        let (_, traj) = numeric_csv(&read(&found[stage].join("trajectory.csv")));
        assert_eq!(traj.len(), 8, "{stage}");
        let residual = s["energy_residual_mwh"].as_f64().unwrap();
        let heat = s["heat_mwh"].as_f64().unwrap();
        assert!(residual.abs() < 1e-6 * heat.max(1e-3), "{stage}: residual {residual} MWh");
        let row = doc.lines().find(|l| l.starts_with(&format!("| {label} |"))).unwrap();
        let cost = s["cost_eur"].as_f64().unwrap();
        assert!(row.contains(&format!("| {cost:.2} |")), "{row}");
    }

    // Stage 4b: the robustness days. The open-loop variant is the control day of stage 4 (the
    // tiny scenario's observer is the open-loop one), to the bit; the offset-free one with
    // measurement noise another day; both rows are in the document.
    let open = json(&found["robustness-pi_gru-seed1-v1"].join("summary.json"))["summary"].clone();
    let noisy = json(&found["robustness-pi_gru-seed1-v2"].join("summary.json"))["summary"].clone();
    let control = json(&found["control-pi_gru"].join("summary.json"))["summary"].clone();
    assert_eq!(open["cost_eur"], control["cost_eur"]);
    assert_eq!(open["violation_kh"], control["violation_kh"]);
    assert_eq!(
        (open["observer"].as_str(), noisy["observer"].as_str()),
        (Some("open_loop"), Some("offset_free"))
    );
    assert_eq!(noisy["noise"]["temperature_std_k"], 0.1);
    assert!(noisy["mean_ts_disturbance_k"].as_f64().unwrap().is_finite());
    assert!(doc.contains("## 4b. Robustness of the supply-temperature bound"));
    // The validation-error back-off: each load's bound raised by max(0, Q_0.9) of the horizon
    // statistic that the grid model's model.json records for its T_s.
    let backed = json(&found["robustness-pi_gru-seed1-v3"].join("summary.json"))["summary"].clone();
    let model = json(&found["grid-pi_gru-seed1"].join("model.json"));
    let q = &model["validation_error"];
    let level = q["levels"].as_array().unwrap().iter().position(|l| l == 0.9).unwrap();
    let by_load: Vec<f64> = backed["backoff_ts_by_load_k"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let ids: Vec<String> = model["outputs"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|o| o.as_str().unwrap().strip_prefix("Ts_").map(String::from))
        .collect();
    assert_eq!(by_load.len(), ids.len());
    for (b, id) in by_load.iter().zip(&ids) {
        let qv = q["horizon"][format!("Ts_{id}")][level].as_f64().unwrap();
        assert_eq!(*b, qv.max(0.0), "load {id}");
    }
    assert!(by_load.iter().any(|&b| b > 0.0), "{by_load:?}");
    assert_eq!(backed["backoff_model_quantile"], 0.9);
    assert!(doc.contains("- offset-free, validation-error back-off: met on"), "goal line");
    // The adaptive margins start from the same model's horizon quantile at 0.9 and report
    // their state by load and lead bin.
    let adaptive =
        json(&found["robustness-pi_gru-seed1-v4"].join("summary.json"))["summary"].clone();
    let m = &adaptive["ts_margins"];
    assert_eq!((m["level"].as_f64(), m["initial_level"].as_f64()), (Some(0.9), Some(0.9)));
    for (i, id) in ids.iter().enumerate() {
        let qv = q["horizon"][format!("Ts_{id}")][level].as_f64().unwrap();
        let initial = m["initial_k_by_load"][i].as_f64().unwrap();
        assert_eq!(initial, qv.max(0.0), "load {id}");
    }
    let rates = m["miss_rate_by_bin"].as_array().unwrap();
    assert_eq!(rates.len(), m["lead_bins"].as_array().unwrap().len());
    assert!(rates.iter().all(|r| r.as_f64().is_some_and(|r| (0.0..=1.0).contains(&r))), "{m}");
    assert!(doc.contains("| PI-GRU 10 (full data) | offset-free, adaptive margins |"));
    for (variant, s) in [("open loop", &open), ("offset-free, noise", &noisy)] {
        let row = doc
            .lines()
            .find(|l| l.starts_with(&format!("| PI-GRU 10 (full data) | {variant} |")))
            .unwrap_or_else(|| panic!("a row for {variant}"));
        let v = s["violation_kh"].as_f64().unwrap();
        assert!(row.contains(&format!("| {v:.3} |")), "{row}");
    }

    // Stage 5: no criterion results, so the document says so and gives the commands; the
    // run's own timings are those of the units.
    assert!(doc.contains("No criterion results were found"));
    assert!(doc.contains("cargo bench -p dhs-sim --bench main"));
    let speed = json(&results.join("speed.json"));
    assert_eq!(speed["benches"], serde_json::json!([]));
    let measured = speed["measured"].as_array().unwrap();
    let to_best = measured
        .iter()
        .find(|t| t["what"].as_str().unwrap().starts_with("GRU 4 (full data): training to"))
        .unwrap();
    let s = json(&found["grid-gru-seed1"].join("summary.json"))["summary"].clone();
    assert_eq!(to_best["ours_s"], s["time_to_best_s"]);

    // Every figure the document shows exists and is SVG.
    for line in doc.lines().filter(|l| l.starts_with("![")) {
        let file = line.split("](").nth(1).unwrap().trim_end_matches(')');
        assert_svg(&docs.join(file));
    }
    for f in [
        "tiny_graphs.svg",
        "tiny_mprbs.svg",
        "control_day.svg",
        "control_inputs.svg",
        "tiny_traces.svg",
        "robustness_tradeoff.svg",
    ] {
        assert!(doc.contains(&format!("figures/{f}")), "results.md shows {f}");
    }
    // The trade-off figure: the model's panel with the quantile and adaptive margins (one
    // level each here, a single marked point) against the open-loop reference.
    let tradeoff = read(&docs.join("figures/robustness_tradeoff.svg"));
    for text in [
        "PI-GRU 10 (full data): violation against cost",
        "adaptive margins",
        "validation-error quantile",
    ] {
        assert!(tradeoff.contains(text), "trade-off figure lacks {text}");
    }
    assert!(tradeoff.contains("<circle"), "the points are marked");

    // The trace figure has one panel per signal and model, signals outermost.
    let traces = read(&docs.join("figures/tiny_traces.svg"));
    let titles = ["Ts_2, GRU 4", "Ts_2, PI-GRU 10", "qc_2, GRU 4", "qc_2, PI-GRU 10"];
    let at: Vec<usize> = titles
        .iter()
        .map(|t| traces.find(t).unwrap_or_else(|| panic!("trace panel {t}")))
        .collect();
    assert!(at.windows(2).all(|w| w[0] < w[1]), "panel order {at:?}");
    let inputs = read(&docs.join("figures/control_inputs.svg"));
    assert!(inputs.contains("P_1") && inputs.contains("P_2") && inputs.contains("price"));

    // A second run finds every unit done; with criterion results on disk, stage 5 turns them
    // into the table and the bar chart.
    write_criterion_result(&dir.join("criterion"), "sim_step", 2.5e6);
    write_criterion_result(&dir.join("criterion"), "epoch", 1.5e8);
    run_tiny(dir);
    let manifest = json(&results.join("manifest.json"));
    assert!(manifest["units"].as_array().unwrap().iter().all(|u| u["cached"] == true));
    let doc = read(&docs.join("results.md"));
    assert!(doc.contains("| `epoch` | 150.000 ms | 120.000 ms | 187.500 ms |"), "{doc}");
    assert!(doc.contains("| `sim_step` | 2.500 ms | 2.000 ms | 3.125 ms |"), "{doc}");
    assert!(!doc.contains("No criterion results"));
    let chart = docs.join("figures/tiny_benchmarks.svg");
    assert_svg(&chart);
    assert!(read(&chart).contains("sim_step"));
    assert_eq!(json(&results.join("speed.json"))["benches"].as_array().unwrap().len(), 2);
}
