//! Tests of the control command's pieces: metric functions against hand computations,
//! scenario and day parsing (values and one-line errors), the observers, and a short rule-based
//! day on a tiny network whose energy bookkeeping closes.

use std::path::Path;

use rnn_core::{ModelDims, SequenceModel, StepJacobians};

use super::metrics::{MetricParams, StepSample, day_metrics};
use super::observer::Observer;
use super::*;

const SCENARIO: &str = include_str!("../../../configs/control/aroma_day.toml");
const DAY: &str = include_str!("../../../configs/control/day.csv");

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
    let sc = Scenario::parse(Path::new("aroma_day.toml"), SCENARIO).expect("valid scenario");
    assert_eq!((sc.steps, sc.tau_s, sc.prerun.steps, sc.prerun.t0s_c), (288, 300.0, 288, 75.0));
    assert_eq!(sc.rule.t0s_c, 75.0);
    assert_eq!(sc.forecast.kind, ForecastKind::Perfect);
    assert_eq!(sc.observer.kind, ObserverKind::OpenLoop);
    // Every NMPC number equals nmpc's default (the paper's table).
    assert_eq!(sc.nmpc, nmpc::NmpcConfig::default());
    assert_eq!(sc.nmpc.horizon_steps, 72);
    assert_eq!(sc.nmpc.n_blocks(), 12);
    assert_eq!(sc.steps_per_hour(), 12);
}

#[track_caller]
fn check_scenario_error(edit: (&str, &str), needle: &str) {
    let text = SCENARIO.replacen(edit.0, edit.1, 1);
    assert_ne!(text, SCENARIO, "the edit {edit:?} must change the scenario");
    let err = Scenario::parse(Path::new("s.toml"), &text).expect_err("must fail");
    let msg = err.chain().map(|c| c.to_string()).collect::<Vec<_>>().join(": ");
    assert!(msg.contains(needle), "message {msg:?} lacks {needle:?}");
    assert!(msg.contains("s.toml"), "message {msg:?} lacks the file");
    assert!(!msg.contains('\n'), "one line: {msg:?}");
}

#[test]
fn scenario_errors_name_the_file_and_field() {
    check_scenario_error(("steps = 288\n", "steps = 288\nbogus = 1\n"), "bogus");
    check_scenario_error(("[rule]\nt0s_c = 75.0", "[rule]\nt0s_c = 75.0\nextra = 2"), "extra");
    check_scenario_error(("kind = \"perfect\"", "kind = \"psychic\""), "psychic");
    check_scenario_error(("kind = \"open_loop\"", "kind = \"luenberger\""), "luenberger");
    check_scenario_error(("steps = 288\n", "steps = 0\n"), "steps");
    check_scenario_error(("tau_s = 300.0\n", "tau_s = 420.0\n"), "tau_s");
    check_scenario_error(("horizon_steps = 72", "horizon_steps = 0"), "horizon_steps");
    check_scenario_error(("block_steps = 6", "block_steps = 100"), "block_steps");
    check_scenario_error(("relative_std = 0.0", "relative_std = -0.1"), "relative_std");
    check_scenario_error(("ekf_process_std = 0.01", "ekf_process_std = 0.0"), "ekf_process_std");
    check_scenario_error(("[prerun]\n", "[prerun]\nsteps_x = 3\n"), "steps_x");
}

#[test]
fn day_profile_holds_hours_and_wraps() {
    let ids = [1, 2, 3, 4, 5];
    let design = [100.0, 150.0, 150.0, 300.0, 300.0];
    let p = DayProfile::parse(DAY, &ids, &design, 12).expect("day.csv parses");
    assert_eq!(p.len(), 288);
    // Hour 0: price 95, load 2 fraction 0.494 of 150 kW; hour 23 (samples 276..288): 100.
    assert_eq!(p.price(0), 95.0);
    assert_eq!(p.price(11), 95.0);
    assert_eq!(p.price(12), 90.0);
    assert_eq!(p.price(287), 100.0);
    assert_eq!(p.price(288), 95.0, "wraps to the day's start");
    check_close("demand", p.demand(5)[1], 0.494 * 150.0, 1e-12);
    assert_eq!(p.demand(288 + 13), p.demand(13));
    // Mean price of the shape, about 115 €/MWh (aroma.md).
    assert!((110.0..120.0).contains(&p.mean_price()), "{}", p.mean_price());
}

#[test]
fn day_profile_errors_name_column_or_row() {
    let ids = [1, 2];
    let design = [100.0, 100.0];
    let err = |text: &str| {
        let e = DayProfile::parse(text, &ids, &design, 12).expect_err("must fail");
        e.chain().map(|c| c.to_string()).collect::<Vec<_>>().join(": ")
    };
    assert!(err("hour,price_eur_mwh,demand_frac_1\n0,1,0.5\n").contains("demand_frac_2"));
    let e = err("hour,price_eur_mwh,demand_frac_1,demand_frac_2\n0,1,0.5,0.5\n2,1,0.5,0.5\n");
    assert!(e.contains("row 2"), "{e}");
    let e = err("hour,price_eur_mwh,demand_frac_1,demand_frac_2\n0,x,0.5,0.5\n");
    assert!(e.contains("row 1") && e.contains("price_eur_mwh"), "{e}");
    let e = err("hour,price_eur_mwh,demand_frac_1,demand_frac_2,demand_frac_9\n0,1,0.5,0.5,0.5\n");
    assert!(e.contains("demand_frac_9"), "{e}");
    let e = err("hour,price_eur_mwh,demand_frac_1,demand_frac_2\n0,1,-0.5,0.5\n");
    assert!(e.contains("negative"), "{e}");
}

/// Scalar linear model x+ = a x + b u, y = [c x, x + u]: the open-loop observer is the model
/// itself; the EKF on a model whose state starts wrong (true x0 = 5, estimate 0) converges to
/// the true state from the measured outputs (observable: c ≠ 0).
struct Scalar;

impl SequenceModel for Scalar {
    fn dims(&self) -> ModelDims {
        ModelDims { n_x: 1, n_u: 1, n_y: 2 }
    }
    fn scratch_len(&self) -> usize {
        0
    }
    fn step(&self, x: &[f64], u: &[f64], xn: &mut [f64], y: &mut [f64], _: &mut [f64]) {
        xn[0] = 0.9 * x[0] + 0.5 * u[0];
        y[0] = 2.0 * x[0];
        y[1] = x[0] + u[0];
    }
    fn step_jacobians(
        &self,
        x: &[f64],
        u: &[f64],
        xn: &mut [f64],
        y: &mut [f64],
        j: &mut StepJacobians,
        s: &mut [f64],
    ) {
        self.step(x, u, xn, y, s);
        j.a[(0, 0)] = 0.9;
        j.b[(0, 0)] = 0.5;
        j.c[(0, 0)] = 2.0;
        j.c[(1, 0)] = 1.0;
        j.d[(1, 0)] = 1.0;
    }
}

#[test]
fn open_loop_observer_reproduces_the_model_and_ekf_converges() {
    let model = Scalar;
    let mut ol = Observer::open_loop(&model);
    let mut ekf = Observer::ekf(&model, &[1.0, 1.0], 0.01, 1e-4, 10.0);
    let mut x_true = 5.0;
    let mut x_ol = 0.0;
    for k in 0..30 {
        let u = [(k as f64 * 0.3).sin()];
        let y = [2.0 * x_true, x_true + u[0]];
        ol.update(&model, &u, &y);
        ekf.update(&model, &u, &y);
        x_true = 0.9 * x_true + 0.5 * u[0];
        x_ol = 0.9 * x_ol + 0.5 * u[0];
        check_close("open loop", ol.state()[0], x_ol, 1e-14);
    }
    check_close("ekf", ekf.state()[0], x_true, 1e-4);
    assert!((ol.state()[0] - x_true).abs() > 0.1, "open loop keeps the initial error");
    assert_eq!(ekf.skipped_updates(), 0);
}

// The prediction error along a trajectory: zero when the "plant" is the model itself, and
// when the measured outputs are the model's shifted by δ, a bias of −δ and an RMS of |δ| at
// every horizon step. A wrong initial estimate (x̂ = x + 1) gives the error the model's
// dynamics propagate: 2 · 0.9^j on y0 = 2x after j steps.
#[test]
fn prediction_error_matches_the_models_own_trajectory() {
    let model = Scalar;
    let horizon = 6;
    for (delta, x_err) in [(0.0, 0.0), (0.25, 0.0), (0.0, 1.0)] {
        let mut log = super::prediction::PredictionLog::new(1, 1, 2);
        let mut x = 3.0;
        for k in 0..20 {
            let u = [(k as f64 * 0.7).cos()];
            let y = [2.0 * x + delta, x + u[0]];
            log.push(&[x + x_err], &u, &y);
            x = 0.9 * x + 0.5 * u[0];
        }
        let e = super::prediction::prediction_error(&model, &log, horizon, &[0], 1);
        for j in 0..horizon {
            let y0_err = 2.0 * x_err * 0.9f64.powi(j as i32) - delta;
            check_close("ts rms", e.ts.rms[j], y0_err.abs(), 1e-12);
            check_close("ts bias", e.ts.bias[j], y0_err, 1e-12);
            check_close("t0r bias", e.t0r.bias[j], x_err * 0.9f64.powi(j as i32), 1e-12);
            assert_eq!(e.ts.count[j], 20 - j, "every start whose j-th step is logged");
        }
        let js = e.to_json();
        assert_eq!(js["horizon_steps"], serde_json::json!([1, 6]));
        check_close("json", js["ts_bias_k"][1].as_f64().unwrap(), e.ts.bias[5], 0.0);
    }
}

/// With no initial uncertainty (P = 0) and exact measurements (R = 0) the innovation
/// covariance S = C P Cᵀ + R is zero, not positive definite: every measurement update is
/// skipped and counted, and the estimate follows the model exactly.
#[test]
fn ekf_skips_updates_whose_innovation_covariance_is_singular() {
    let model = Scalar;
    let mut ekf = Observer::ekf(&model, &[1.0, 1.0], 0.0, 0.0, 0.0);
    let mut x = 0.0;
    for k in 0..5 {
        let u = [k as f64];
        ekf.update(&model, &u, &[10.0, 10.0]);
        x = 0.9 * x + 0.5 * u[0];
        check_close("ekf without updates", ekf.state()[0], x, 1e-14);
    }
    assert_eq!(ekf.skipped_updates(), 5);
}

const TINY: &str = r#"
name = "tiny"
[[node]]
id = 0
kind = "station"
[[node]]
id = 1
kind = "load"
design_power_kw = 100.0
return_setpoint_c = 45.0
max_flow_kg_s = 0.8
[[node]]
id = 2
kind = "load"
design_power_kw = 150.0
return_setpoint_c = 45.0
max_flow_kg_s = 1.2
[[pipe]]
from = 0
to = 1
length_m = 300.0
diameter_m = 0.08
u_w_m2k = 0.35
[[pipe]]
from = 1
to = 2
length_m = 200.0
diameter_m = 0.06
u_w_m2k = 0.35
"#;

/// The rule-based day on a two-load network: every sample applies 75 °C, the energy
/// bookkeeping closes (heat = delivered + ground loss + Δstored, the plant conserves energy
/// exactly), the cost is Σ c_el P0 τ/η recomputed from the trajectory, and the CSV has one
/// row per sample with the contract's columns first.
#[test]
fn rule_day_on_a_tiny_network_closes_the_energy_balance() {
    let net = Network::from_toml_str(TINY).expect("tiny network");
    let text = SCENARIO.replacen("steps = 288\n", "steps = 48\n", 1).replacen(
        "[prerun]\nsteps = 288",
        "[prerun]\nsteps = 24",
        1,
    );
    let sc = Scenario::parse(Path::new("s.toml"), &text).expect("scenario");
    let day = "hour,price_eur_mwh,demand_frac_1,demand_frac_2\n".to_string()
        + &(0..24).map(|h| format!("{h},{},0.6,0.8\n", 50 + 5 * h)).collect::<String>();
    let profile = DayProfile::parse(&day, &[1, 2], &[100.0, 150.0], 12).expect("day");
    let run = run_day(&net, &sc, &profile, ControllerKind::Rule, None, &|_, _| {}).expect("run");
    assert_eq!(run.records.len(), 48);
    assert!(run.records.iter().all(|r| r.t0s_c == 75.0 && r.status == "rule"));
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
    let summary = summary_json(&run, ControllerKind::Rule, "none", 1, "h");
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
        assert!(summary.get(key).is_some(), "summary lacks {key}");
    }
    assert_eq!(summary["statuses"]["rule"], 48);
}

#[test]
fn nmpc_without_a_model_is_an_error() {
    let net = Network::from_toml_str(TINY).expect("tiny network");
    let sc = Scenario::parse(Path::new("s.toml"), SCENARIO).expect("scenario");
    let day = "hour,price_eur_mwh,demand_frac_1,demand_frac_2\n".to_string()
        + &(0..24).map(|h| format!("{h},100,0.6,0.8\n")).collect::<String>();
    let profile = DayProfile::parse(&day, &[1, 2], &[100.0, 150.0], 12).expect("day");
    let err = run_day(&net, &sc, &profile, ControllerKind::Nmpc, None, &|_, _| {})
        .expect_err("needs a model");
    assert!(err.to_string().contains("--model"), "{err}");
}

#[test]
fn plant_signal_names_map_to_outputs() {
    let ids = [1, 4];
    assert_eq!(PlantSignal::parse("T0r", &ids), Some(PlantSignal::T0r));
    assert_eq!(PlantSignal::parse("Ts_4", &ids), Some(PlantSignal::Ts(1)));
    assert_eq!(PlantSignal::parse("qc_1", &ids), Some(PlantSignal::Qc(0)));
    assert_eq!(PlantSignal::parse("Ts_3", &ids), None);
    assert_eq!(PlantSignal::parse("Xy_1", &ids), None);
}

/// Writes a seeded, untrained 4-state GRU for the tiny network as a model directory
/// (CONTRACT §5) under the system's temporary directory.
fn write_tiny_model(tag: &str) -> std::path::PathBuf {
    use rnn_core::{CellKind, ModelFile, ModelKind, StackedDims, StackedRnn};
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
    let dims = StackedDims { n_u: 3, hidden: 4, layers: 1, n_y: 8 };
    let model = StackedRnn::new(CellKind::Gru, dims, 11).expect("model");
    let file = ModelFile {
        format: rnn_core::MODEL_FORMAT.to_string(),
        kind: ModelKind::Gru,
        tau_s: 300.0,
        inputs,
        outputs,
        signals: stats.iter().map(|(n, s)| (n.to_string(), *s)).collect(),
        subnets: Vec::new(),
        hidden: Some(4),
        layers: Some(1),
        seed: 11,
    };
    let dir = std::env::temp_dir().join(format!("xtask-control-{tag}-{}", std::process::id()));
    write_atomic(&dir.join("model.json"), file.to_json_string().expect("json").as_bytes())
        .expect("write json");
    write_atomic(&dir.join("model.safetensors"), &model.to_safetensors_bytes().expect("st"))
        .expect("write weights");
    dir
}

/// The NMPC day through `run_day` on a model directory, with both observers: a status per
/// sample, the hard box and the rate limit hold on every applied T0s (from the pre-run's
/// 75 °C on), and the plan's first block is the applied value when no fallback was used.
#[test]
fn nmpc_day_from_a_model_directory_respects_bounds_with_both_observers() {
    let dir = write_tiny_model("nmpc");
    let model = load_model(&dir).expect("model directory loads");
    assert!(model.description.starts_with("gru (4 states)"), "{}", model.description);
    let net = Network::from_toml_str(TINY).expect("tiny network");
    let day = "hour,price_eur_mwh,demand_frac_1,demand_frac_2\n".to_string()
        + &(0..24)
            .map(|h| format!("{h},{},0.7,0.8\n", if h < 1 { 40 } else { 200 }))
            .collect::<String>();
    let profile = DayProfile::parse(&day, &[1, 2], &[100.0, 150.0], 12).expect("day");
    for observer in ["open_loop", "ekf"] {
        let text = SCENARIO
            .replacen("steps = 288\n", "steps = 8\n", 1)
            .replacen("[prerun]\nsteps = 288", "[prerun]\nsteps = 12", 1)
            .replacen("kind = \"open_loop\"", &format!("kind = \"{observer}\""), 1)
            .replacen("horizon_steps = 72", "horizon_steps = 12", 1)
            .replacen("block_steps = 6", "block_steps = 3", 1);
        let sc = Scenario::parse(Path::new("s.toml"), &text).expect("scenario");
        let run = run_day(&net, &sc, &profile, ControllerKind::Nmpc, Some(&model), &|_, _| {})
            .expect("nmpc day");
        assert_eq!(run.records.len(), 8);
        let mut last = 75.0;
        for r in &run.records {
            assert!(r.status != "rule", "{observer}: a solver status per sample");
            assert!((65.0..=85.0).contains(&r.t0s_c), "{observer}: T0s {}", r.t0s_c);
            assert!((r.t0s_c - last).abs() <= 5.0 + 1e-9, "{observer}: rate {last} -> {}", r.t0s_c);
            if r.fallback.is_none() {
                check_close("plan", r.plan_blocks_t0s_c[0], r.t0s_c, 1e-12);
                assert_eq!(r.plan_blocks_t0s_c.len(), 4);
            }
            last = r.t0s_c;
        }
        assert!(run.metrics.energy_residual_mwh.abs() <= 1e-9 * run.metrics.heat_mwh);
        assert_eq!(run.ekf_skipped, 0);
        let pred = run.prediction.as_ref().expect("an NMPC day reports its model's prediction");
        assert_eq!(pred.ts.count[0], 8 * 2, "8 starts, 2 loads");
        assert!(pred.ts.rms.iter().take(8).all(|r| r.is_finite()));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn model_directory_errors_name_the_file() {
    let dir = write_tiny_model("bad");
    std::fs::remove_file(dir.join("model.safetensors")).expect("remove");
    let msg = load_model(&dir).err().expect("missing weights").to_string();
    assert!(msg.contains("model.safetensors"), "{msg}");
    let json = dir.join("model.json");
    let text = std::fs::read_to_string(&json).expect("json");
    std::fs::write(&json, text.replace("\"gru\"", "\"pi_gru\"")).expect("write");
    std::fs::write(dir.join("model.safetensors"), b"").expect("write");
    let msg = format!("{:#}", load_model(&dir).err().expect("pi kind"));
    assert!(msg.contains("model.json"), "{msg}");
    let _ = std::fs::remove_dir_all(&dir);
}
