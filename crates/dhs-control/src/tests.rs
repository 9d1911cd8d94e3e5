//! Tests of the closed-loop pieces: the metrics against a hand computation, scenario and day
//! parsing (values and errors that name the field or row), the forecast's statistics, the
//! model wiring, the prediction error on a model that is its own plant, a rule-based day whose
//! energy bookkeeping closes, and NMPC days with both observers on a small GRU.

use dhs_graph::Network;
use nmpc::test_support::ScalarModel;

use crate::metrics::{MetricParams, StepSample, day_metrics};
use crate::prediction::{PredictionLog, prediction_error};
use crate::wiring::PlantSignal;
use crate::*;

/// The AROMA control day: the crate's copies of `configs/control/aroma_day.toml` and
/// `configs/control/day.csv` (a tidy test of the workspace keeps them equal).
const COMMITTED_SCENARIO: &str = include_str!("../tests/fixtures/aroma_day.toml");
/// The committed scenario's adaptive margins, which [`scenario`] removes.
const COMMITTED_MARGINS: &str = "\nadaptive = { level = 0.95 }";

/// The committed scenario without its adaptive margins: each test adds the back-off it tests.
pub(crate) fn scenario() -> String {
    assert!(COMMITTED_SCENARIO.contains(COMMITTED_MARGINS), "the committed margins moved");
    COMMITTED_SCENARIO.replacen(COMMITTED_MARGINS, "", 1)
}
const DAY: &str = include_str!("../tests/fixtures/day.csv");

#[track_caller]
fn check_close(what: &str, got: f64, want: f64, tol: f64) {
    assert!((got - want).abs() <= tol * (1.0 + want.abs()), "{what}: got {got}, want {want}");
}

fn params() -> MetricParams {
    MetricParams {
        tau_s: 300.0,
        eta: 2.5,
        ts_max_c: 85.0,
        t0r_min_c: 40.0,
        t0r_max_c: 70.0,
        mean_price_eur_mwh: 100.0,
    }
}

fn sample(price: f64, p0: f64, ts: Vec<f64>, ts_min: f64, t0r: f64) -> StepSample {
    StepSample {
        price_eur_mwh: price,
        p0_kw: p0,
        demand_kw: 900.0,
        delivered_kw: 880.0,
        ground_loss_kw: 30.0,
        unmet_kw: 20.0,
        t0r_c: t0r,
        ts_c: ts,
        ts_min_c: ts_min,
    }
}

/// Two samples of 5 min = 1/12 h each:
/// cost = (100 €/MWh · 1 MW + 200 €/MWh · 0.5 MW) · (1/12 h) / 2.5 = 200/30 = 6.6667 €;
/// P_loss = mean(1000 − 900, 500 − 900) = −150 kW; heat = 1.5 MW · 1/12 h = 0.125 MWh;
/// ground = 2 · 30 kW · 1/12 h = 0.005 MWh; delivered = 2 · 880 / 12 kWh = 0.146667 MWh;
/// violations: sample 1 Ts = [68, 86] with lower bound 70: 2 K low + 1 K high, T0r 38: 2 K;
/// sample 2 Ts = [66] with bound 65: none, T0r 71: 1 K. Total (2 + 1 + 2 + 1) / 12 = 0.5 K h;
/// stored change −0.01 MWh (−36 000 kJ): corrected cost = 6.6667 + 0.01 · 100 / 2.5 = 7.0667 €.
#[test]
fn metrics_match_a_hand_computation() {
    let s = vec![
        sample(100.0, 1000.0, vec![68.0, 86.0], 70.0, 38.0),
        sample(200.0, 500.0, vec![66.0], 65.0, 71.0),
    ];
    let m = day_metrics(&s, &params(), 100_000.0, 64_000.0);
    check_close("cost", m.cost_eur, 200.0 / 30.0, 1e-12);
    check_close("mean loss", m.mean_loss_kw, -150.0, 1e-12);
    check_close("heat", m.heat_mwh, 0.125, 1e-12);
    check_close("ground", m.ground_loss_mwh, 0.005, 1e-12);
    check_close("delivered", m.delivered_mwh, 2.0 * 880.0 / 12.0 / 1000.0, 1e-12);
    check_close("unmet", m.unmet_mwh, 2.0 * 20.0 / 12.0 / 1000.0, 1e-12);
    check_close("ts low", m.violation_ts_low_kh, 2.0 / 12.0, 1e-12);
    check_close("ts high", m.violation_ts_high_kh, 1.0 / 12.0, 1e-12);
    check_close("t0r", m.violation_t0r_kh, 3.0 / 12.0, 1e-12);
    check_close("violation", m.violation_kh, 0.5, 1e-12);
    check_close("max shortfall", m.max_ts_shortfall_k, 2.0, 1e-12);
    check_close("stored", m.stored_heat_change_mwh, -0.01, 1e-12);
    check_close("corrected", m.cost_corrected_eur, 200.0 / 30.0 + 0.4, 1e-12);
    check_close("residual", m.energy_residual_mwh, 0.125 - 2.0 * 0.88 / 12.0 - 0.005 + 0.01, 1e-12);
    // Split: delivered (100 + 200) €/MWh · 0.88 MW / 12 h / 2.5, ground likewise with 0.03 MW,
    // stored Ṡ = P0 − 880 − 30 = 90 and −410 kW, net −0.01 MWh at 100 €/MWh / 2.5 = −0.4 €.
    let per_mw = (1.0 / 12.0) / 2.5;
    check_close("delivered €", m.cost_delivered_eur, 300.0 * 0.88 * per_mw, 1e-12);
    check_close("ground €", m.cost_ground_loss_eur, 300.0 * 0.03 * per_mw, 1e-12);
    check_close("net €", m.cost_storage_net_eur, -0.4, 1e-12);
    let stored = (100.0 * 0.09 - 200.0 * 0.41) * per_mw;
    check_close("timing €", m.cost_storage_timing_eur, stored + 0.4, 1e-12);
    let parts = m.cost_delivered_eur
        + m.cost_ground_loss_eur
        + m.cost_storage_timing_eur
        + m.cost_storage_net_eur;
    check_close("parts add up", parts, m.cost_eur, 1e-12);
}

#[test]
fn committed_scenario_has_the_papers_numbers() {
    let sc = Scenario::from_toml_str(&scenario()).expect("valid scenario");
    assert_eq!((sc.steps, sc.tau_s, sc.prerun.steps, sc.prerun.t0s_c), (288, 300.0, 288, 75.0));
    assert_eq!(sc.rule.t0s_c, 75.0);
    assert_eq!(sc.forecast.kind, ForecastKind::Perfect);
    assert_eq!(sc.observer.kind, ObserverKind::OffsetFree);
    assert_eq!(sc.observer.ekf, nmpc::EkfConfig::default());
    assert_eq!(sc.observer.disturbance, nmpc::DisturbanceConfig::default());
    // Every NMPC number equals nmpc's default (the paper's table), and so does the bound's
    // day/night schedule (70 °C from 07:00 to 19:00, else 65 °C).
    assert_eq!(sc.nmpc, nmpc::NmpcConfig::default());
    assert_eq!(sc.ts_min, nmpc::DayNightBound::default());
    assert_eq!(sc.nmpc.horizon_steps, 72);
    assert_eq!(sc.nmpc.n_blocks(), 12);
    assert_eq!(sc.steps_per_hour(), 12);
}

#[track_caller]
fn check_scenario_error(edit: (&str, &str), needle: &str) {
    let text = scenario().replacen(edit.0, edit.1, 1);
    assert_ne!(text, scenario(), "the edit {edit:?} must change the scenario");
    let msg = Scenario::from_toml_str(&text).expect_err("must fail").to_string();
    assert!(msg.contains(needle), "message {msg:?} lacks {needle:?}");
    assert!(!msg.contains('\n'), "one line: {msg:?}");
}

#[test]
fn scenario_errors_name_the_field() {
    check_scenario_error(("steps = 288\n", "steps = 288\nbogus = 1\n"), "bogus");
    check_scenario_error(("steps = 288\n", "steps = 288\nbogus = 1\n"), "line ");
    check_scenario_error(("[rule]\nt0s_c = 75.0", "[rule]\nt0s_c = 75.0\nextra = 2"), "extra");
    check_scenario_error(("kind = \"perfect\"", "kind = \"psychic\""), "psychic");
    check_scenario_error(("kind = \"offset_free\"", "kind = \"luenberger\""), "luenberger");
    check_scenario_error(("steps = 288\n", "steps = 0\n"), "steps");
    check_scenario_error(("tau_s = 300.0\n", "tau_s = 420.0\n"), "tau_s");
    check_scenario_error(("horizon_steps = 72", "horizon_steps = 0"), "nmpc.horizon_steps");
    check_scenario_error(("block_steps = 6", "block_steps = 100"), "nmpc.block_steps");
    check_scenario_error(("block_steps = 6", "block_steps = 6\nblok = 1"), "blok");
    check_scenario_error(("day_last_step = 228", "day_last_step = 300"), "day_last_step");
    check_scenario_error(("ts_min_day_c = 70.0", "ts_min_day_c = 90.0"), "ts_min_day_c");
    check_scenario_error(("relative_std = 0.0", "relative_std = -0.1"), "relative_std");
    check_scenario_error(("ekf_process_std = 0.01", "ekf_process_std = 0.0"), "ekf_process_std");
    check_scenario_error(("[prerun]\n", "[prerun]\nsteps_x = 3\n"), "steps_x");
}

#[test]
fn day_profile_holds_hours_and_wraps() {
    let ids = [1, 2, 3, 4, 5];
    let design = [100.0, 150.0, 150.0, 300.0, 300.0];
    let p = DayProfile::from_csv_str(DAY, &ids, &design, 12).expect("day.csv parses");
    assert_eq!(p.len(), 288);
    // Hour 0: price 95, load 2 fraction 0.494 of 150 kW; hour 23 (samples 276..288): 100.
    assert_eq!(p.price(0), 95.0);
    assert_eq!(p.price(11), 95.0);
    assert_eq!(p.price(12), 90.0);
    assert_eq!(p.price(287), 100.0);
    assert_eq!(p.price(288), 95.0, "wraps to the day's start");
    check_close("demand", p.demand(5)[1], 0.494 * 150.0, 1e-12);
    assert_eq!(p.demand(288 + 13), p.demand(13));
    assert!((110.0..120.0).contains(&p.mean_price()), "{}", p.mean_price());
}

#[test]
fn day_profile_errors_name_column_or_row() {
    let ids = [1, 2];
    let design = [100.0, 100.0];
    let err = |text: &str| {
        DayProfile::from_csv_str(text, &ids, &design, 12).expect_err("must fail").to_string()
    };
    assert!(err("hour,price_eur_mwh,demand_frac_1\n0,1,0.5\n").contains("demand_frac_2"));
    let e = err("hour,price_eur_mwh,demand_frac_1,demand_frac_2\n0,1,0.5,0.5\n2,1,0.5,0.5\n");
    assert!(e.contains("row 2"), "{e}");
    let e = err("hour,price_eur_mwh,demand_frac_1,demand_frac_2\n0,x,0.5,0.5\n");
    assert!(e.contains("row 1") && e.contains("price_eur_mwh"), "{e}");
    let e = err("hour,price_eur_mwh,demand_frac_1,demand_frac_2,demand_frac_9\n0,1,0.5,0.5,0.5\n");
    assert!(e.contains("demand_frac_9"), "{e}");
    let e = err("hour,price_eur_mwh,demand_frac_1,demand_frac_2\n0,1,-0.5,0.5\n");
    assert!(e.contains("row 1") && e.contains("must be in [0, 10]"), "{e}");
    let e = err("hour,price_eur_mwh,demand_frac_1,demand_frac_2\n0,1,0.5,1e300\n");
    assert!(e.contains("demand_frac_2") && e.contains("must be in [0, 10]"), "{e}");
    let e = err("hour,price_eur_mwh,demand_frac_1,demand_frac_2\n0,1e300,0.5,0.5\n");
    assert!(e.contains("price_eur_mwh"), "{e}");
    assert!(DayProfile::new(vec![1.0; 3], vec![1.0; 5], 2).is_err());
    assert!(DayProfile::new(vec![1.0], vec![-1.0], 1).is_err());
}

/// The perfect forecast is the truth; the multiplicative one has, over 40 000 draws, a mean
/// relative error within 4σ/√n of 0 and a std within 2 % of σ, is reproducible from its seed,
/// and maps each forecast slot to its plant load.
#[test]
fn forecast_is_the_truth_or_seeded_gaussian_noise() {
    let day = DayProfile::new(
        vec![50.0; 4],
        vec![100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0],
        2,
    )
    .expect("day");
    let slot_load = [1, 0];
    let mut out = vec![0.0; 3 * 2];
    let perfect = ForecastConfig::perfect();
    DemandForecast::new(perfect, 1).fill(&day, 3, 3, &slot_load, &mut out);
    assert_eq!(out, vec![800.0, 700.0, 200.0, 100.0, 400.0, 300.0], "wrapping, slots swapped");
    let sigma = 0.1;
    let noisy = ForecastConfig::multiplicative(sigma);
    let mut f = DemandForecast::new(noisy, 7);
    let mut e = Vec::new();
    let mut buf = vec![0.0; 4 * 2];
    for k in 0..5000 {
        f.fill(&day, k, 4, &[0, 1], &mut buf);
        for j in 0..4 {
            for s in 0..2 {
                e.push(buf[j * 2 + s] / day.demand(k + j)[s] - 1.0);
            }
        }
    }
    let n = e.len() as f64;
    let mean = e.iter().sum::<f64>() / n;
    let std = (e.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
    assert!(mean.abs() < 4.0 * sigma / n.sqrt(), "mean {mean}");
    assert!((std / sigma - 1.0).abs() < 0.02, "std {std}");
    let (mut a, mut b) = (vec![0.0; 8], vec![0.0; 8]);
    DemandForecast::new(noisy, 7).fill(&day, 0, 4, &[0, 1], &mut a);
    DemandForecast::new(noisy, 7).fill(&day, 0, 4, &[0, 1], &mut b);
    assert_eq!(a, b, "same seed, same draws");
}

#[test]
fn plant_signal_names_map_to_outputs() {
    let ids = [1, 4];
    assert_eq!(PlantSignal::parse("T0r", &ids), Some(PlantSignal::T0r));
    assert_eq!(PlantSignal::parse("Ts_4", &ids), Some(PlantSignal::Ts(1)));
    assert_eq!(PlantSignal::parse("qc_1", &ids), Some(PlantSignal::Qc(0)));
    assert_eq!(PlantSignal::parse("Ts_3", &ids), None);
    assert_eq!(PlantSignal::parse("Xy_1", &ids), None);
    let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    // Inputs in another order than the plant's: the demand of load 4 comes first.
    let w = ModelWiring::new(
        &names(&["P_4", "T0s", "P_1"]),
        &names(&["Ts_1", "T0r", "q0", "Ts_4"]),
        &ids,
    )
    .expect("valid wiring");
    assert_eq!(w.demand_loads(), &[1, 0]);
    let mut u = [0.0; 3];
    w.input(70.0, &[10.0, 40.0], &mut u);
    assert_eq!(u, [40.0, 70.0, 10.0]);
    let bad = ModelWiring::new(&names(&["T0s", "P_1"]), &names(&["T0r", "q0", "Ts_1"]), &ids);
    assert!(bad.expect_err("load 4 has no demand").to_string().contains("2 loads"));
    let bad = ModelWiring::new(
        &names(&["T0s", "P_1", "P_4"]),
        &names(&["T0r", "q0", "Ts_1", "Ts_4", "Zz_1"]),
        &ids,
    );
    assert!(bad.expect_err("unknown output").to_string().contains("Zz_1"));
}

// The prediction error along a trajectory: zero when the "plant" is the model itself, and
// when the measured outputs are the model's shifted by δ, a bias of −δ and an RMS of |δ| at
// every horizon step. A wrong initial estimate (x̂ = x + 1) gives the error the model's
// dynamics propagate: 2 · 0.9^j on y0 = 2x after j steps.
#[test]
fn prediction_error_matches_the_models_own_trajectory() {
    let model = ScalarModel;
    let horizon = 6;
    for (delta, x_err) in [(0.0, 0.0), (0.25, 0.0), (0.0, 1.0)] {
        let mut log = PredictionLog::new(1, 1, 2);
        let mut x = 3.0;
        for k in 0..20 {
            let u = [(k as f64 * 0.7).cos()];
            let y = [2.0 * x + delta, x + u[0]];
            log.push(&[x + x_err], &[0.0, 0.0], &u, &y);
            x = 0.9 * x + 0.5 * u[0];
        }
        let e = prediction_error(&model, &log, horizon, &[0], 1);
        for j in 0..horizon {
            let y0_err = 2.0 * x_err * 0.9f64.powi(j as i32) - delta;
            check_close("ts rms", e.ts.rms[j], y0_err.abs(), 1e-12);
            check_close("ts bias", e.ts.bias[j], y0_err, 1e-12);
            check_close("t0r bias", e.t0r.bias[j], x_err * 0.9f64.powi(j as i32), 1e-12);
            assert_eq!(e.ts.count[j], 20 - j, "every start whose j-th step is logged");
        }
        let s = e.summary();
        assert_eq!(s.horizon_steps, vec![1, 6]);
        assert_eq!(s.ts_bias_k[1], Some(e.ts.bias[5]));
    }
}

/// The two-load network of the tiny end-to-end study (the crate's copy of
/// `tests/fixtures/tiny/network.toml`, kept equal by a tidy test of the workspace).
pub(crate) const TINY: &str = include_str!("../tests/fixtures/tiny_network.toml");

pub(crate) fn tiny_day(price: impl Fn(usize) -> f64, f1: f64, f2: f64) -> DayProfile {
    let day = "hour,price_eur_mwh,demand_frac_1,demand_frac_2\n".to_string()
        + &(0..24).map(|h| format!("{h},{},{f1},{f2}\n", price(h))).collect::<String>();
    DayProfile::from_csv_str(&day, &[1, 2], &[100.0, 150.0], 12).expect("day")
}

/// The rule-based day on a two-load network: every sample applies 75 °C, the energy
/// bookkeeping closes (heat = delivered + ground loss + Δstored, the plant conserves energy
/// exactly), the cost is Σ c_el P0 τ/η recomputed from the trajectory, the CSV has one row per
/// sample with the plant's columns first, and the summary holds the documented keys.
#[test]
fn rule_day_on_a_tiny_network_closes_the_energy_balance() {
    let net = Network::from_toml_str(TINY).expect("tiny network");
    let text = scenario().replacen("steps = 288\n", "steps = 48\n", 1).replacen(
        "[prerun]\nsteps = 288",
        "[prerun]\nsteps = 24",
        1,
    );
    let sc = Scenario::from_toml_str(&text).expect("scenario");
    let profile = tiny_day(|h| 50.0 + 5.0 * h as f64, 0.6, 0.8);
    let mut calls = 0;
    let run = run_day(&net, &sc, &profile, Policy::Rule, &mut |k, _| calls = k).expect("run");
    assert_eq!(calls, 48);
    assert_eq!(run.records.len(), 48);
    assert!(run.records.iter().all(|r| r.t0s_c == 75.0 && r.status == StepStatus::Rule));
    assert!(run.prediction.is_none());
    let m = &run.metrics;
    assert!(m.energy_residual_mwh.abs() <= 1e-9 * m.heat_mwh, "{m:?}");
    let cost: f64 = run
        .records
        .iter()
        .map(|r| r.price_eur_mwh * r.out.mean_p0_kw / 1000.0 * (300.0 / 3600.0) / 2.5)
        .sum();
    check_close("cost", m.cost_eur, cost, 1e-12);
    assert!(m.heat_mwh > m.delivered_mwh && m.ground_loss_mwh > 0.0);
    let csv = trajectory_csv(&net, &run, 300.0);
    assert_eq!(csv.lines().count(), 49);
    assert!(csv.starts_with("time_s,T0s,P_1,P_2,T0r,q0,P0,P_loss,Ts_1,Tc_1,qc_1,Ts_2,Tc_2,qc_2,"));
    let summary = DaySummary::new(&run, &sc, Policy::Rule, "h");
    let json = serde_json::to_value(&summary).expect("serialisable");
    for key in [
        "cost_eur",
        "mean_solve_s",
        "max_solve_s",
        "mean_loss_kw",
        "violation_kh",
        "heat_mwh",
        "controller",
        "model",
    ] {
        assert!(json.get(key).is_some(), "summary lacks {key}");
    }
    assert_eq!(json["statuses"]["rule"], 48);
    assert_eq!(json["prediction"], serde_json::Value::Null);
    let back: DaySummary = serde_json::from_value(json.clone()).expect("reads back");
    assert_eq!(back, summary);
    // A missing key is an error, also for the optional prediction (null is not missing).
    for key in ["cost_corrected_eur", "prediction", "cost_split_eur"] {
        let mut j = json.clone();
        j.as_object_mut().expect("an object").remove(key);
        let e = serde_json::from_value::<DaySummary>(j).expect_err("missing key").to_string();
        assert!(e.contains(&format!("missing field `{key}`")), "{e}");
    }
}

/// The `model.json` description of a 4-state GRU for the tiny network.
fn tiny_file() -> pi_rnn::ModelFile {
    use pi_rnn::{Architecture, ModelFile};
    let inputs: Vec<String> = ["T0s", "P_1", "P_2"].map(String::from).to_vec();
    let outputs: Vec<String> =
        ["T0r", "q0", "Ts_1", "Tc_1", "qc_1", "Ts_2", "Tc_2", "qc_2"].map(String::from).to_vec();
    let stats = [
        ("T0s", [75.0, 5.0]),
        ("P_1", [70.0, 15.0]),
        ("P_2", [100.0, 25.0]),
        ("T0r", [45.0, 2.0]),
        ("q0", [1.5, 0.4]),
        ("Ts_1", [74.0, 5.0]),
        ("Tc_1", [45.0, 1.0]),
        ("qc_1", [0.6, 0.1]),
        ("Ts_2", [73.0, 5.0]),
        ("Tc_2", [45.0, 1.0]),
        ("qc_2", [0.9, 0.2]),
    ];
    ModelFile {
        format: pi_rnn::MODEL_FORMAT.to_string(),
        tau_s: 300.0,
        inputs,
        outputs,
        signals: stats.iter().map(|(n, s)| (n.to_string(), *s)).collect(),
        architecture: Architecture::Gru { hidden: 4, layers: 1 },
        seed: 11,
    }
}

/// The committed scenario cut to a short test day of `steps` samples after a `prerun`-sample
/// pre-run, with a 12-step horizon in blocks of 3.
pub(crate) fn short_day(steps: usize, prerun: usize) -> String {
    scenario()
        .replacen("steps = 288\n", &format!("steps = {steps}\n"), 1)
        .replacen("[prerun]\nsteps = 288", &format!("[prerun]\nsteps = {prerun}"), 1)
        .replacen("horizon_steps = 72", "horizon_steps = 12", 1)
        .replacen("block_steps = 6", "block_steps = 3", 1)
}

/// A seeded, untrained 4-state GRU for the tiny network, as model-directory bytes.
pub(crate) fn tiny_model() -> ControlModel {
    use rnn_core::{CellKind, StackedDims, StackedRnn};
    let dims = StackedDims { n_u: 3, hidden: 4, layers: 1, n_y: 8 };
    let model = StackedRnn::new(CellKind::Gru, dims, 11).expect("model");
    let file = tiny_file();
    let json = file.to_json_string().expect("json");
    let bytes = model.to_safetensors_bytes().expect("safetensors");
    ControlModel::from_model_files(&json, &bytes).expect("model files load")
}

/// The NMPC day on a model from its files, with every observer: a solver status per sample,
/// the hard box and the rate limit hold on every applied T0s (from the pre-run's 75 °C on),
/// the plan's first block is the applied value when no fallback was used, the per-solve QP
/// counts add up, the energy bookkeeping closes, and the offset-free observers report their
/// supply-temperature disturbance per load.
#[test]
fn nmpc_day_respects_the_hard_bounds_with_every_observer() {
    let model = tiny_model();
    assert_eq!(model.description, "gru (4 states)");
    let net = Network::from_toml_str(TINY).expect("tiny network");
    let profile = tiny_day(|h| if h < 1 { 40.0 } else { 200.0 }, 0.7, 0.8);
    for observer in ["open_loop", "ekf", "offset_free", "ekf_offset_free"] {
        let text = short_day(8, 12).replacen(
            "kind = \"offset_free\"",
            &format!("kind = \"{observer}\""),
            1,
        );
        let sc = Scenario::from_toml_str(&text).expect("scenario");
        let run =
            run_day(&net, &sc, &profile, Policy::Nmpc(&model), &mut |_, _| {}).expect("nmpc day");
        assert_eq!(run.records.len(), 8);
        let mut last = 75.0;
        for r in &run.records {
            assert!(matches!(r.status, StepStatus::Solver(_)), "{observer}: {:?}", r.status);
            assert!((65.0..=85.0).contains(&r.t0s_c), "{observer}: T0s {}", r.t0s_c);
            assert!((r.t0s_c - last).abs() <= 5.0 + 1e-9, "{observer}: rate {last} -> {}", r.t0s_c);
            if r.fallback.is_none() {
                check_close("plan", r.plan_blocks_t0s_c[0], r.t0s_c, 1e-12);
                assert_eq!(r.plan_blocks_t0s_c.len(), 4);
            }
            assert_eq!(r.qp.solver_builds + r.qp.in_place_updates, r.qp.clarabel_solves);
            assert!(r.qp.clarabel_solves >= r.qp_solves);
            last = r.t0s_c;
        }
        assert!(run.metrics.energy_residual_mwh.abs() <= 1e-9 * run.metrics.heat_mwh);
        assert_eq!(run.ekf_skipped, 0);
        let pred = run.prediction.as_ref().expect("an NMPC day reports its model's prediction");
        assert_eq!(pred.ts.count[0], 8 * 2, "8 starts, 2 loads");
        assert!(pred.ts.rms.iter().take(8).all(|r| r.is_finite()));
        let offset_free = observer.ends_with("offset_free");
        for r in &run.records {
            assert_eq!(r.ts_disturbance_k.len(), if offset_free { 2 } else { 0 });
            assert!(r.ts_disturbance_k.iter().all(|d| d.is_finite()));
        }
        let s = DaySummary::new(&run, &sc, Policy::Nmpc(&model), "h");
        assert_eq!(s.observer, observer);
        assert_eq!(s.mean_ts_disturbance_k.is_some(), offset_free);
        assert_eq!(s.statuses.values().sum::<usize>(), 8);
        assert_eq!(
            s.qp_clarabel_solves,
            run.records.iter().map(|r| r.qp.clarabel_solves).sum::<usize>()
        );
    }
}

/// A linear baseline (`arx`, `oe` or `ss`) of the tiny network from its files, with small
/// deterministic parameters (lag coefficients of at most 0.05 in magnitude: stable), as
/// `tiny_model` builds the GRU.
fn tiny_linear_model(kind: pi_rnn::ModelKind) -> ControlModel {
    use pi_rnn::{Architecture, ModelFile, ModelKind};
    use rnn_core::TrainableModel;
    use rnn_core::{ArxOrders, LagModel, LinearSs, OeOrders, SsOrder};
    let mut file: ModelFile = tiny_file();
    let (n_u, n_y) = (file.inputs.len(), file.outputs.len());
    let mut params = match kind {
        ModelKind::Arx => {
            let o = ArxOrders { na: 2, nb: 2, nk: 0 };
            file.architecture = Architecture::Arx { arx: Some(o) };
            LagModel::arx_zeros(n_u, n_y, o).expect("arx").params().clone()
        }
        ModelKind::Oe => {
            let o = OeOrders { nb: 2, nf: 2, nk: 0 };
            file.architecture = Architecture::Oe { oe: o };
            LagModel::oe_zeros(n_u, n_y, o).expect("oe").params().clone()
        }
        _ => {
            let o = SsOrder { order: 3 };
            file.architecture = Architecture::Ss { ss: o };
            LinearSs::zeros(n_u, n_y, o).expect("ss").params().clone()
        }
    };
    for (i, v) in params.values_mut().iter_mut().enumerate() {
        *v = 0.05 * ((i as f64) * 0.7).sin();
    }
    let json = file.to_json_string().expect("json");
    let bytes = params.to_safetensors_bytes().expect("safetensors");
    ControlModel::from_model_files(&json, &bytes).expect("model files load")
}

/// The NMPC runs on the linear baselines through the same files and trait: a solver status
/// per sample, the hard box and the rate limit on every applied T0s, the energy bookkeeping.
#[test]
fn nmpc_day_runs_on_linear_models() {
    use pi_rnn::ModelKind;
    let net = Network::from_toml_str(TINY).expect("tiny network");
    let profile = tiny_day(|h| if h < 1 { 40.0 } else { 200.0 }, 0.7, 0.8);
    let text = short_day(6, 12);
    let sc = Scenario::from_toml_str(&text).expect("scenario");
    // n_x = na n_y + (nk + nb - 1) n_u = 2 * 8 + 1 * 3 for ARX and OE.
    for (kind, description) in [
        (ModelKind::Arx, "arx (19 states)"),
        (ModelKind::Oe, "oe (19 states)"),
        (ModelKind::Ss, "ss (3 states)"),
    ] {
        let model = tiny_linear_model(kind);
        assert_eq!(model.description, description);
        let run =
            run_day(&net, &sc, &profile, Policy::Nmpc(&model), &mut |_, _| {}).expect("nmpc day");
        assert_eq!(run.records.len(), 6);
        let mut last = 75.0;
        for r in &run.records {
            assert!(matches!(r.status, StepStatus::Solver(_)), "{kind:?}: {:?}", r.status);
            assert!((65.0..=85.0).contains(&r.t0s_c), "{kind:?}: T0s {}", r.t0s_c);
            assert!((r.t0s_c - last).abs() <= 5.0 + 1e-9, "{kind:?}: rate {last} -> {}", r.t0s_c);
            last = r.t0s_c;
        }
        assert!(run.metrics.energy_residual_mwh.abs() <= 1e-9 * run.metrics.heat_mwh);
    }
}

/// The NMPC on a clustered PI-GRU (`[model] clusters = 1`: both loads of the tiny network in
/// one sub-network) from its files: the model keeps an output per load, so the controller
/// holds its bound on each; a solver status per sample and the hard box and rate limit hold.
#[test]
fn nmpc_day_runs_on_a_clustered_pi_model() {
    use pi_rnn::{HiddenSizes, Model, ModelConfig, ModelKind};
    let net = Network::from_toml_str(TINY).expect("tiny network");
    let cfg = ModelConfig {
        kind: ModelKind::PiGru,
        hidden: HiddenSizes::Uniform(3),
        layers: None,
        total_power_input: true,
        clusters: Some(1),
        substation_hidden: None,
    };
    let mut file =
        pi_rnn::model_file(&net, &dhs_graph::reduce(&net), &cfg, 300.0, 11).expect("layout");
    assert_eq!(file.subnets().len(), 2, "one cluster, then return");
    assert_eq!(file.subnets()[0].loads, [1, 2]);
    file.signals = tiny_file().signals;
    let model = Model::new(&file, 11).expect("model");
    let json = file.to_json_string().expect("json");
    let bytes = model.to_safetensors_bytes().expect("safetensors");
    let model = ControlModel::from_model_files(&json, &bytes).expect("model files load");
    assert_eq!(model.description, "pi_gru (6 states)");
    let profile = tiny_day(|h| if h < 1 { 40.0 } else { 200.0 }, 0.7, 0.8);
    let sc = Scenario::from_toml_str(&short_day(6, 12)).expect("scenario");
    let run = run_day(&net, &sc, &profile, Policy::Nmpc(&model), &mut |_, _| {}).expect("day");
    assert_eq!(run.records.len(), 6);
    let mut last = 75.0;
    for r in &run.records {
        assert!(matches!(r.status, StepStatus::Solver(_)), "{:?}", r.status);
        assert!((65.0..=85.0).contains(&r.t0s_c), "T0s {}", r.t0s_c);
        assert!((r.t0s_c - last).abs() <= 5.0 + 1e-9, "rate {last} -> {}", r.t0s_c);
        last = r.t0s_c;
    }
    let pred = run.prediction.as_ref().expect("an NMPC day reports its model's prediction");
    assert_eq!(pred.ts.count[0], 6 * 2, "6 starts, 2 loads");
}

/// A model whose sample time or signals do not fit is an error naming what does not fit.
#[test]
fn mismatched_models_are_errors() {
    let net = Network::from_toml_str(TINY).expect("tiny network");
    let sc = Scenario::from_toml_str(&scenario().replacen("steps = 288\n", "steps = 2\n", 1))
        .expect("scenario");
    let profile = tiny_day(|_| 100.0, 0.6, 0.8);
    let mut model = tiny_model();
    model.tau_s = 600.0;
    let e = run_day(&net, &sc, &profile, Policy::Nmpc(&model), &mut |_, _| {}).expect_err("tau");
    assert!(e.to_string().contains("tau_s"), "{e}");
    let mut model = tiny_model();
    model.inputs[2] = "P_7".into();
    let e = run_day(&net, &sc, &profile, Policy::Nmpc(&model), &mut |_, _| {}).expect_err("P_7");
    assert!(e.to_string().contains("_7"), "{e}");
    let e = ControlModel::from_model_files("{}", &[]).expect_err("not a model file");
    assert!(e.to_string().contains("model file"), "{e}");
}

/// The optional `[backoff]` and `[noise]` tables and the disturbance levels parse, default to
/// none, and out-of-range values are errors naming the field.
#[test]
fn backoff_noise_and_disturbance_fields() {
    let committed = Scenario::from_toml_str(COMMITTED_SCENARIO).expect("committed scenario");
    let margins = committed.backoff.adaptive.expect("the committed scenario's adaptive margins");
    assert_eq!((margins.level, committed.backoff.model_quantile), (0.95, None));
    let base = scenario();
    let sc = Scenario::from_toml_str(&base).expect("scenario");
    assert_eq!(sc.backoff.ts_min_k, 0.0);
    assert!(sc.backoff.adaptive.is_none());
    assert!(sc.noise.is_zero());
    assert_eq!(sc.observer.kind, crate::ObserverKind::OffsetFree);
    let start = base.find("[backoff]").expect("a [backoff] table");
    let end = base.find("[rule]").expect("a [rule] table");
    let bare = Scenario::from_toml_str(&format!("{}{}", &base[..start], &base[end..]))
        .expect("scenario without the optional tables");
    assert_eq!((bare.backoff, bare.noise), (sc.backoff, sc.noise));
    let text = scenario()
        .replacen("ts_min_k = 0.0", "ts_min_k = 0.2", 1)
        .replacen("temperature_std_k = 0.0", "temperature_std_k = 0.1", 1)
        .replacen("flow_std_kg_s = 0.0", "flow_std_kg_s = 0.01", 1);
    let sc = Scenario::from_toml_str(&text).expect("scenario with backoff and noise");
    assert_eq!(sc.backoff.ts_min_k, 0.2);
    assert_eq!((sc.noise.temperature_std_k, sc.noise.flow_std_kg_s), (0.1, 0.01));
    for (from, to, field) in [
        ("ts_min_k = 0.0", "ts_min_k = -1.0", "backoff.ts_min_k"),
        ("flow_std_kg_s = 0.0", "flow_std_kg_s = -0.1", "noise.flow_std_kg_s"),
        ("disturbance_std = 0.02", "disturbance_std = 0.0", "observer.disturbance_std"),
        (
            "disturbance_initial_std = 1.0",
            "disturbance_initial_std = -2.0",
            "observer.disturbance_initial_std",
        ),
    ] {
        let e = Scenario::from_toml_str(&scenario().replacen(from, to, 1)).expect_err(field);
        assert!(e.to_string().contains(field), "{field}: {e}");
    }
    let e = Scenario::from_toml_str(&scenario().replacen("power_std_kw", "bogus", 1))
        .expect_err("unknown field");
    assert!(e.to_string().contains("bogus"), "{e}");
}

/// Measurement noise reaches the observer only: the same seed gives the same day, another
/// seed another one, and the metrics are computed on the plant's true outputs (the energy
/// balance still closes). A back-off raises the bound the NMPC gets, never the one the
/// plant's violation is measured against.
#[test]
fn measurement_noise_is_seeded_and_backoff_tightens_only_the_controller() {
    let model = tiny_model();
    let net = Network::from_toml_str(TINY).expect("tiny network");
    let profile = tiny_day(|h| if h < 1 { 40.0 } else { 200.0 }, 0.7, 0.8);
    let base = short_day(6, 6);
    let noisy = |seed: u64| {
        base.replacen("seed = 1", &format!("seed = {seed}"), 1)
            .replacen("temperature_std_k = 0.0", "temperature_std_k = 0.5", 1)
            .replacen("flow_std_kg_s = 0.0", "flow_std_kg_s = 0.05", 1)
    };
    let day = |text: &str| {
        let sc = Scenario::from_toml_str(text).expect("scenario");
        run_day(&net, &sc, &profile, Policy::Nmpc(&model), &mut |_, _| {}).expect("nmpc day")
    };
    let t0s = |run: &crate::DayRun| run.records.iter().map(|r| r.t0s_c).collect::<Vec<_>>();
    let dist = |run: &crate::DayRun| run.records[5].ts_disturbance_k.clone();
    let (quiet, a, b, c) = (day(&base), day(&noisy(1)), day(&noisy(1)), day(&noisy(2)));
    assert_eq!(t0s(&a), t0s(&b), "same seed, same day");
    assert_eq!(dist(&a), dist(&b));
    assert_ne!(dist(&a), dist(&c), "another seed, other measurements");
    assert_ne!(dist(&quiet), dist(&a), "the noise reaches the observer");
    assert!(a.metrics.energy_residual_mwh.abs() <= 1e-9 * a.metrics.heat_mwh);
    // A margin large enough to make the bound active on this small model.
    let backoff = day(&base.replacen("ts_min_k = 0.0", "ts_min_k = 10.0", 1));
    for (r, q) in backoff.records.iter().zip(&quiet.records) {
        assert_eq!(r.ts_min_c, q.ts_min_c, "the plant's bound is not tightened");
    }
    assert_ne!(t0s(&backoff), t0s(&quiet), "the controller's bound is");
}

/// `backoff.model_quantile` adds each load's quantile of the model's validation error to its
/// bound: the free-run statistic with the open-loop observer, the horizon statistic with the
/// offset-free one, negative quantiles clipped at zero; a model without the statistics or a
/// level it does not record is an error naming what is missing.
#[test]
fn model_quantile_backoff_per_load() {
    let mut model = tiny_model();
    let net = Network::from_toml_str(TINY).expect("tiny network");
    let profile = tiny_day(|h| if h < 1 { 40.0 } else { 200.0 }, 0.7, 0.8);
    let base =
        short_day(4, 6).replacen("ts_min_k = 0.0", "ts_min_k = 0.5\nmodel_quantile = 0.95", 1);
    let sc = |observer: &str| {
        Scenario::from_toml_str(&base.replacen(
            "kind = \"offset_free\"",
            &format!("kind = \"{observer}\""),
            1,
        ))
        .expect("scenario")
    };
    let wiring = ModelWiring::new(&model.inputs, &model.outputs, &[1, 2]).expect("wiring");
    let e = crate::ts_backoff(&sc("offset_free"), &model, &wiring).unwrap_err().to_string();
    assert!(e.contains("validation_error"), "{e}");
    let q = |a: f64, b: f64| vec![0.0, a, b];
    model.validation_error = Some(pi_rnn::ErrorQuantiles {
        levels: vec![0.05, 0.5, 0.95],
        horizon_steps: 12,
        free_run: [("Ts_1".to_string(), q(0.1, 2.0)), ("Ts_2".to_string(), q(-0.5, -0.2))].into(),
        horizon: [("Ts_1".to_string(), q(0.0, 3.0)), ("Ts_2".to_string(), q(0.0, 4.0))].into(),
    });
    let b = |o: &str| crate::ts_backoff(&sc(o), &model, &wiring).expect("back-off");
    assert_eq!(b("open_loop"), [2.5, 0.5]);
    assert_eq!(b("offset_free"), [3.5, 4.5]);
    assert_eq!(b("ekf"), [3.5, 4.5]);
    let mut other = sc("offset_free");
    other.backoff.model_quantile = Some(0.9);
    let e = crate::ts_backoff(&other, &model, &wiring).unwrap_err().to_string();
    assert!(e.contains("level 0.9") && e.contains("Ts_1"), "{e}");
    let run = run_day(&net, &sc("offset_free"), &profile, Policy::Nmpc(&model), &mut |_, _| {})
        .expect("nmpc day");
    assert_eq!(run.ts_backoff_by_load, [3.5, 4.5]);
    let bad = base.replacen("model_quantile = 0.95", "model_quantile = 1.5", 1);
    let e = Scenario::from_toml_str(&bad).unwrap_err().to_string();
    assert!(e.contains("backoff.model_quantile"), "{e}");
}

/// `backoff.adaptive`: the table parses with defaults for the keys it omits, its ranges are
/// errors naming `backoff.adaptive.<field>`, and it excludes `model_quantile`. On the tiny
/// network the margins start from the model's horizon quantile at the recorded level nearest
/// `level` (0.95 for 0.9; 3 and 4 K), or from `initial_k` when the model records none; they
/// adapt over the pre-run and the day, the plant's bound stays the schedule, and the day's
/// summary reports them by load and lead bin and survives a JSON round trip.
#[test]
fn adaptive_margins_parse_start_from_the_model_and_are_reported() {
    let with =
        |table: &str| scenario().replacen("ts_min_k = 0.0", &format!("ts_min_k = 0.0\n{table}"), 1);
    let sc = Scenario::from_toml_str(&with("adaptive = { level = 0.9, gain = 0.3 }")).expect("sc");
    let a = sc.backoff.adaptive.expect("adaptive");
    assert_eq!((a.level, a.gain, a.max_k), (0.9, 0.3, nmpc::AdaptiveConfig::default().max_k));
    for (table, needle) in [
        ("adaptive = { level = 1.5 }", "backoff.adaptive.level"),
        ("adaptive = { gain = -1.0 }", "backoff.adaptive.gain"),
        ("adaptive = { min_k = 2.0, max_k = 1.0 }", "backoff.adaptive.min_k"),
        ("adaptive = { bogus = 1.0 }", "bogus"),
        ("model_quantile = 0.9\nadaptive = {}", "backoff.model_quantile"),
    ] {
        let e = Scenario::from_toml_str(&with(table)).expect_err(needle).to_string();
        assert!(e.contains(needle), "{needle}: {e}");
    }
    let mut model = tiny_model();
    let net = Network::from_toml_str(TINY).expect("tiny network");
    let profile = tiny_day(|h| if h < 1 { 40.0 } else { 200.0 }, 0.7, 0.8);
    let text = short_day(5, 8).replacen(
        "ts_min_k = 0.0",
        "ts_min_k = 0.25\nadaptive = { level = 0.9, initial_k = 2.0 }",
        1,
    );
    let sc = Scenario::from_toml_str(&text).expect("scenario");
    let day = |m: &ControlModel| {
        run_day(&net, &sc, &profile, Policy::Nmpc(m), &mut |_, _| {}).expect("nmpc day")
    };
    let plain = day(&model);
    let s = plain.ts_margins.as_ref().expect("adaptive margins reported");
    assert_eq!((s.initial_level, s.initial_k_by_load.as_slice()), (None, &[2.0, 2.0][..]));
    let q = |a: f64, b: f64| vec![0.0, a, b];
    model.validation_error = Some(pi_rnn::ErrorQuantiles {
        levels: vec![0.05, 0.5, 0.95],
        horizon_steps: 12,
        free_run: [("Ts_1".to_string(), q(0.1, 2.0)), ("Ts_2".to_string(), q(-0.5, -0.2))].into(),
        horizon: [("Ts_1".to_string(), q(0.0, 3.0)), ("Ts_2".to_string(), q(0.0, 4.0))].into(),
    });
    let run = day(&model);
    let s = run.ts_margins.as_ref().expect("adaptive margins reported");
    assert_eq!((s.level, s.initial_level), (0.9, Some(0.95)));
    assert_eq!(s.initial_k_by_load, [3.0, 4.0]);
    assert_eq!(s.lead_bins, [[1, 1], [2, 3], [4, 6], [7, 12]]);
    assert_eq!(run.ts_backoff_by_load, [0.25, 0.25], "the fixed part");
    assert_eq!((s.final_k_by_load.len(), s.final_k_by_load[0].len()), (2, 4));
    assert_eq!((s.mean_k_by_bin.len(), s.miss_rate_by_bin.len()), (4, 4));
    assert!(s.miss_rate_by_bin.iter().all(|r| r.is_some_and(|r| (0.0..=1.0).contains(&r))));
    assert_ne!(s.final_k_by_load[0], [3.0; 4], "the margins adapted");
    for (r, p) in run.records.iter().zip(&plain.records) {
        assert_eq!(r.ts_min_c, p.ts_min_c, "the plant's bound is the schedule");
    }
    let summary = DaySummary::new(&run, &sc, Policy::Nmpc(&model), "hash");
    let json = serde_json::to_string(&summary).expect("json");
    let back: DaySummary = serde_json::from_str(&json).expect("parse");
    assert_eq!(back.ts_margins, summary.ts_margins);
    assert_eq!(back.ts_margins.as_ref(), Some(s));
}

/// The time stamp convention, the same as `simulate`'s and `generate-data`'s
/// (`docs/formats.md` §4): record k and `trajectory.csv` row k have `time_s = k τs`, the T0s
/// and the demands applied from k τs to (k + 1) τs and the plant outputs at (k + 1) τs. The
/// plant is replayed here sample by sample; demands that change every sample make a row
/// shifted by one sample differ.
#[test]
fn trajectory_rows_hold_the_sample_inputs_and_the_outputs_at_its_end() {
    let net = Network::from_toml_str(TINY).expect("tiny network");
    let text = scenario().replacen("steps = 288\n", "steps = 6\n", 1).replacen(
        "[prerun]\nsteps = 288",
        "[prerun]\nsteps = 3",
        1,
    );
    let sc = Scenario::from_toml_str(&text).expect("scenario");
    let demand: Vec<f64> = (0..288)
        .flat_map(|k| [40.0 + 5.0 * (k % 7) as f64, 120.0 - 9.0 * (k % 5) as f64])
        .collect();
    let profile = DayProfile::new(vec![50.0; 288], demand, 2).expect("profile");
    let run = run_day(&net, &sc, &profile, Policy::Rule, &mut |_, _| {}).expect("run");
    let mut sim = dhs_sim::Simulator::new(&net, sc.sim).expect("plant");
    sim.init_steady(sc.prerun.t0s_c, profile.demand(0)).expect("steady");
    for k in 0..sc.prerun.steps {
        sim.step(sc.prerun.t0s_c, profile.demand(k)).expect("pre-run");
    }
    let csv = trajectory_csv(&net, &run, sc.tau_s);
    for (k, (rec, line)) in run.records.iter().zip(csv.lines().skip(1)).enumerate() {
        let out = sim.step(rec.t0s_c, profile.demand(k)).expect("sample");
        assert_eq!(rec.out, *out, "record {k}");
        let fields: Vec<f64> =
            line.split(',').take(11).map(|f| f.parse().expect("number")).collect();
        let d = profile.demand(k);
        assert_eq!(fields[..4], [k as f64 * sc.tau_s, rec.t0s_c, d[0], d[1]]);
        assert_eq!(format!("{:.4}", fields[8]), format!("{:.4}", out.ts_c[0]), "row {k}");
    }
    let text = text.replacen("[prerun]", "[sim]\ninput_interpolation = \"linear\"\n\n[prerun]", 1);
    let err = Scenario::from_toml_str(&text).expect_err("linear is not for the closed loop");
    assert!(err.to_string().contains("sim.input_interpolation"), "{err}");
}

/// A profile of several days with `T_out` and `T_ground`: hours beyond 23 parse, the
/// temperatures are held per hour and wrap like the price, days split out whole; a profile
/// without the columns has none; out-of-range temperatures name row and column.
#[test]
fn day_profile_reads_several_days_and_temperatures() {
    let ids = [1];
    let design = [200.0];
    let mut text = String::from("hour,price_eur_mwh,demand_frac_1,T_out,T_ground\n");
    for h in 0..48 {
        text.push_str(&format!("{h},{},{},{},{}\n", 50 + h, 0.5, -5.0 + h as f64 * 0.25, 8.0));
    }
    let p = DayProfile::from_csv_str(&text, &ids, &design, 2).expect("two days parse");
    assert_eq!(p.len(), 96);
    assert_eq!(p.days(48), Some(2));
    assert_eq!(p.days(50), None);
    assert_eq!(p.t_out_c(0), Some(-5.0));
    assert_eq!(p.t_out_c(1), Some(-5.0), "held for the hour");
    assert_eq!(p.t_out_c(2), Some(-4.75));
    assert_eq!(p.t_out_c(95), Some(-5.0 + 47.0 * 0.25));
    assert_eq!(p.t_out_c(96), Some(-5.0), "wraps like the price");
    assert_eq!(p.t_ground_c(7), Some(8.0));
    let d1 = p.day(1, 48).expect("second day");
    assert_eq!(d1.len(), 48);
    assert_eq!(d1.price(0), 74.0);
    assert_eq!(d1.t_out_c(0), Some(-5.0 + 24.0 * 0.25));
    assert_eq!(d1.demand(3), p.demand(51));
    assert!(p.day(2, 48).is_none());

    let plain = DayProfile::from_csv_str(DAY, &[1, 2, 3, 4, 5], &[1.0; 5], 12).expect("day");
    assert_eq!(plain.t_out_c(0), None);
    assert_eq!(plain.t_ground_c(0), None);

    let err = |text: &str| {
        DayProfile::from_csv_str(text, &ids, &design, 1).expect_err("must fail").to_string()
    };
    let e = err("hour,price_eur_mwh,demand_frac_1,T_out\n0,1,0.5,-3\n1,1,0.5,75\n");
    assert!(e.contains("row 2") && e.contains("T_out"), "{e}");
    let e = err("hour,price_eur_mwh,demand_frac_1,T_out\n0,1,0.5,NaN\n");
    assert!(e.contains("row 1") && e.contains("T_out"), "{e}");
    let e = err("hour,price_eur_mwh,demand_frac_1,T_ground\n0,1,0.5,-40\n");
    assert!(e.contains("row 1") && e.contains("T_ground"), "{e}");
    let day = DayProfile::new(vec![1.0; 2], vec![1.0; 2], 1).expect("day");
    assert!(day.clone().with_t_out(vec![1.0]).is_err(), "one value per sample");
    assert!(day.clone().with_t_out(vec![1.0, 61.0]).is_err());
    assert_eq!(day.with_t_out(vec![1.0, 2.0]).expect("valid").t_out_c(3), Some(2.0));
}
