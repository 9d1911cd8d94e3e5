//! A small closed loop across the layers through the `dhs-control` library: the `dhs-sim`
//! plant of a two-load network, a GRU identified on simulated MPRBS data by `rnn-core`'s
//! trainer inside the test, and the economic NMPC of `nmpc` on that model with the paper's
//! open-loop observer, over a short day with a price step.
//!
//! Asserted: every solve returns a status (no error, no panic); the applied T0s respects the
//! hard bounds and the rate limit exactly (also across fallbacks); the plant's energy
//! bookkeeping closes (station heat = delivered + ground loss + change of stored heat); and on
//! the price step the NMPC's plant cost is below the rule-based policy's (T0s = 75 °C) on the
//! same plant, demands and initial state. On a plant that loses more heat than the one the
//! model was identified on, the open-loop observer's day falls short of the supply-temperature
//! bound and the offset-free observer's does not (or by far less).

use dhs_control::{ControlModel, DayProfile, DayRun, Policy, Scenario, StepStatus, run_day};
use dhs_graph::Network;
use dhs_sim::{MprbsConfig, Multilevel, SimConfig, generate_mprbs};
use nmpc::SolveStatus;
use rnn_core::{
    CellKind, Normalization, Scaled, SeqData, StackedDims, StackedRnn, TrainConfig, train,
};

/// The two-load network of the tiny study (a station and two loads in a line, 400 m and 300 m).
const NET: &str = include_str!("../fixtures/tiny/network.toml");

/// Identification: 3000 MPRBS samples (T0s 65-85 °C, demands 30-100 % of design), inputs
/// `[T0s, P_1, P_2]`, outputs `[T0r, q0, Ts_1, Tc_1, qc_1, Ts_2, Tc_2, qc_2]` (`docs/formats.md` §5),
/// a one-layer GRU of 12 states (validation FIT about 65 %) trained on normalised signals, returned in physical units.
fn identify(net: &Network) -> (Scaled<StackedRnn>, Vec<f64>) {
    let cfg = MprbsConfig {
        warmup_samples: 48,
        supply_temperature_c: Multilevel {
            min: 65.0,
            max: 85.0,
            levels: 9,
            hold_min_samples: 3,
            hold_max_samples: 24,
        },
        demand_fraction: Multilevel {
            min: 0.3,
            max: 1.0,
            levels: 8,
            hold_min_samples: 3,
            hold_max_samples: 24,
        },
        sim: SimConfig::default(),
    };
    let ds = generate_mprbs(net, &cfg, 3000, 7).expect("MPRBS data");
    let u_cols = ["T0s", "P_1", "P_2"];
    let y_cols = ["T0r", "q0", "Ts_1", "Tc_1", "qc_1", "Ts_2", "Tc_2", "qc_2"];
    let pick = |cols: &[&str]| -> Vec<f64> {
        let idx: Vec<usize> = cols.iter().map(|c| ds.column_index(c).expect("column")).collect();
        let mut v = Vec::with_capacity(ds.n_rows() * idx.len());
        for k in 0..ds.n_rows() {
            v.extend(idx.iter().map(|&i| ds.row(k)[i]));
        }
        v
    };
    let (mut u, mut y) = (pick(&u_cols), pick(&y_cols));
    let n_train = 2500;
    let u_norm = Normalization::from_data(&u[..n_train * 3], 3).expect("u stats");
    let y_norm = Normalization::from_data(&y[..n_train * 8], 8).expect("y stats");
    u_norm.normalize_in_place(&mut u);
    y_norm.normalize_in_place(&mut y);
    let tr = SeqData::new("train", &u[..n_train * 3], &y[..n_train * 8], 3, 8).expect("train");
    let va = SeqData::new("val", &u[n_train * 3..], &y[n_train * 8..], 3, 8).expect("val");
    let dims = StackedDims { n_u: 3, hidden: 12, layers: 1, n_y: 8 };
    let mut model = StackedRnn::new(CellKind::Gru, dims, 3).expect("model");
    let tc = TrainConfig {
        epochs: 400,
        window_len: 120,
        windows_per_epoch: Some(16),
        washout: 12,
        batch_size: 8,
        seed: 5,
        ..TrainConfig::default()
    };
    let report = train(&mut model, &tr, &va, &tc, &mut |_| {}).expect("training");
    eprintln!("identified GRU12: best validation FIT {:.1} %", report.best_val_fit);
    let y_std = y_norm.std().to_vec();
    (Scaled::new(model, u_norm, y_norm).expect("scaled"), y_std)
}

/// The closed-loop scenario: 12 h of rule-based operation at 75 °C after the steady state
/// (the observer's washout from the zero state runs over the same samples), then 36 samples of
/// control; horizon N = 12 (1 h) in blocks of N_b = 3; the 65 °C night bound throughout (the
/// 70 °C day bound only at the day's last sample, which the test never reaches).
const SCENARIO: &str = r#"
day = "generated in the test"
steps = 36
tau_s = 300.0
seed = 1
[prerun]
steps = 144
t0s_c = 75.0
[forecast]
kind = "perfect"
[observer]
kind = "open_loop"
[rule]
t0s_c = 75.0
[nmpc]
horizon_steps = 12
block_steps = 3
day_first_step = 287
day_last_step = 287
steps_per_day = 288
"#;

#[test]
fn nmpc_closed_loop_on_a_tiny_network() {
    let net = Network::from_toml_str(NET).expect("network");
    let (model, y_std) = identify(&net);
    let sc = Scenario::from_toml_str(SCENARIO).expect("scenario");
    // Demands 70 % / 80 % of design; price 40 €/MWh for the first hour, then 200 €/MWh.
    let price: Vec<f64> = (0..288).map(|k| if k < 12 { 40.0 } else { 200.0 }).collect();
    let day = DayProfile::new(price, [70.0, 120.0].repeat(288), 2).expect("day");
    let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let cm = ControlModel {
        model: Box::new(model),
        inputs: names(&["T0s", "P_1", "P_2"]),
        outputs: names(&["T0r", "q0", "Ts_1", "Tc_1", "qc_1", "Ts_2", "Tc_2", "qc_2"]),
        output_std: y_std,
        tau_s: 300.0,
        description: "GRU12".into(),
        validation_error: None,
    };
    let t0 = std::time::Instant::now();
    let nmpc = run_day(&net, &sc, &day, Policy::Nmpc(&cm), &mut |_, _| {}).expect("NMPC day");
    let wall = t0.elapsed().as_secs_f64();
    let rule = run_day(&net, &sc, &day, Policy::Rule, &mut |_, _| {}).expect("rule day");
    let t0s = |r: &DayRun| r.records.iter().map(|s| s.t0s_c).collect::<Vec<_>>();
    let statuses: Vec<SolveStatus> = nmpc
        .records
        .iter()
        .map(|r| match r.status {
            StepStatus::Solver(s) => s,
            StepStatus::Rule | StepStatus::HeatingCurve => {
                panic!("the NMPC day has a rule-based sample")
            }
        })
        .collect();
    let (mn, mr) = (&nmpc.metrics, &rule.metrics);
    eprintln!(
        "closed loop: {} solves in {wall:.2} s; NMPC {:.3} EUR (stored {:+.1} kWh), rule {:.3} \
         EUR (stored {:+.1} kWh); T0s {:?}; statuses {statuses:?}",
        statuses.len(),
        mn.cost_eur,
        mn.stored_heat_change_mwh * 1000.0,
        mr.cost_eur,
        mr.stored_heat_change_mwh * 1000.0,
        t0s(&nmpc),
    );
    // Every solve ended with a status; the usable ones are the vast majority.
    let steps = sc.steps;
    assert_eq!(statuses.len(), steps);
    let usable = statuses.iter().filter(|s| s.is_usable()).count();
    assert!(usable * 10 >= steps * 9, "usable solves {usable}/{steps}: {statuses:?}");
    // Hard bounds and rate limits on the applied input, from the pre-run's 75 °C on.
    let cfg = &sc.nmpc;
    let mut last = 75.0;
    for (k, &t) in t0s(&nmpc).iter().enumerate() {
        assert!((cfg.t0s_min_c..=cfg.t0s_max_c).contains(&t), "T0s({k}) = {t}");
        assert!((t - last).abs() <= cfg.dt0s_max_k + 1e-9, "rate at {k}: {last} -> {t}");
        last = t;
    }
    // Energy bookkeeping on the plant closes for both policies.
    for (name, m) in [("nmpc", mn), ("rule", mr)] {
        assert!(m.energy_residual_mwh.abs() <= 1e-9 * m.heat_mwh, "{name}: {m:?}");
    }
    // The price step: the NMPC spends less on the plant than the rule-based policy, also when
    // the heat it drew from the water is bought back at the day's mean price / η, and it
    // supplies hotter water while electricity is cheap than while it is dear.
    assert!(mn.cost_eur < mr.cost_eur, "nmpc {} >= rule {}", mn.cost_eur, mr.cost_eur);
    assert!(
        mn.cost_corrected_eur < mr.cost_corrected_eur,
        "storage-corrected: nmpc {} >= rule {}",
        mn.cost_corrected_eur,
        mr.cost_corrected_eur
    );
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let applied = t0s(&nmpc);
    let (cheap, dear) = (mean(&applied[..12]), mean(&applied[12..]));
    assert!(cheap > dear, "T0s cheap hour {cheap} <= dear hours {dear}");

    // Plant-model mismatch: the same model on a plant whose pipes lose ten times more heat
    // (U = 3.5 instead of 0.35 W/(m² K)), so the model overestimates the supply temperatures.
    // With the paper's open-loop observer the NMPC rides the bound on the model's prediction
    // and the plant falls short of it; the offset-free observer's output disturbances cancel
    // the bias.
    let leaky = Network::from_toml_str(&NET.replace("u_w_m2k = 0.35", "u_w_m2k = 3.5"))
        .expect("leaky network");
    let free = SCENARIO.replacen("kind = \"open_loop\"", "kind = \"offset_free\"", 1);
    let sc_free = Scenario::from_toml_str(&free).expect("offset-free scenario");
    let day_on = |sc: &Scenario| {
        run_day(&leaky, sc, &day, Policy::Nmpc(&cm), &mut |_, _| {}).expect("NMPC day").metrics
    };
    let (mo, mf) = (day_on(&sc), day_on(&sc_free));
    eprintln!(
        "leaky plant: violation {:.4} K h open loop, {:.4} offset-free; largest shortfall \
         {:.3} K / {:.3} K; cost {:.3} / {:.3} EUR",
        mo.violation_kh,
        mf.violation_kh,
        mo.max_ts_shortfall_k,
        mf.max_ts_shortfall_k,
        mo.cost_eur,
        mf.cost_eur
    );
    assert!(mo.max_ts_shortfall_k > 0.5, "the open-loop day shows the bias: {mo:?}");
    assert!(mf.max_ts_shortfall_k < 0.2 * mo.max_ts_shortfall_k, "offset-free: {mf:?}");
    assert!(mf.violation_kh < 0.2 * mo.violation_kh, "offset-free: {mf:?}");
}
