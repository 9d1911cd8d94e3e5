//! A small closed loop across the layers: the `dhs-sim` plant of a two-load network, a GRU
//! identified on simulated MPRBS data by `rnn-core`'s trainer inside the test, and the economic
//! NMPC of `nmpc` on that model with the paper's open-loop observer, over a short day with a
//! price step.
//!
//! Asserted: every solve returns a status (no error, no panic); the applied T0s respects the
//! hard bounds and the rate limit exactly (also across fallbacks); the plant's energy
//! bookkeeping closes (station heat = delivered + ground loss + change of stored heat); and on
//! the price step the NMPC's plant cost is below the rule-based policy's (T0s = 75 °C) on the
//! same plant, demands and initial state.

use dhs_graph::Network;
use dhs_sim::{MprbsConfig, Multilevel, SimConfig, Simulator, generate_mprbs};
use nmpc::{Controller, NmpcConfig, SignalMap, SolveInput, SolveStatus};
use rnn_core::{
    CellKind, Normalization, Scaled, SeqData, SequenceModel, StackedDims, StackedRnn, TrainConfig,
    train,
};

const NET: &str = r#"
name = "two-loads"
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
length_m = 400.0
diameter_m = 0.08
u_w_m2k = 0.35
[[pipe]]
from = 1
to = 2
length_m = 300.0
diameter_m = 0.06
u_w_m2k = 0.35
"#;

const TAU_S: f64 = 300.0;
const ETA: f64 = 2.5;

/// Identification: 3000 MPRBS samples (T0s 65-85 °C, demands 30-100 % of design), inputs
/// `[T0s, P_1, P_2]`, outputs `[T0r, q0, Ts_1, Tc_1, qc_1, Ts_2, Tc_2, qc_2]` (CONTRACT §5),
/// a one-layer GRU of 12 states (validation FIT about 65 %) trained on normalised signals, returned in physical units.
fn identify(net: &Network) -> Scaled<StackedRnn> {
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
    Scaled::new(model, u_norm, y_norm).expect("scaled")
}

/// Result of one closed-loop run.
struct Run {
    t0s: Vec<f64>,
    statuses: Vec<SolveStatus>,
    cost_eur: f64,
    heat_kj: f64,
    delivered_kj: f64,
    ground_kj: f64,
    stored_change_kj: f64,
}

/// Runs `steps` samples from the plant state `start`, with the NMPC when `ctl` is given
/// (open-loop observer started from `x0`), else the rule T0s = 75 °C.
#[allow(clippy::too_many_arguments)]
fn run(
    net: &Network,
    start: &dhs_sim::Snapshot,
    model: &Scaled<StackedRnn>,
    mut ctl: Option<&mut Controller>,
    x0: &[f64],
    price: &dyn Fn(usize) -> f64,
    demand: &dyn Fn(usize) -> [f64; 2],
    steps: usize,
) -> Run {
    let mut sim = Simulator::new(net, SimConfig::default()).expect("plant");
    sim.restore(start).expect("restore");
    let stored0 = sim.outputs().stored_heat_kj;
    let n = 12;
    let mut x = x0.to_vec();
    let mut xn = vec![0.0; x.len()];
    let mut y = vec![0.0; 8];
    let mut scratch = vec![0.0; model.scratch_len()];
    let mut last = 75.0;
    let mut r = Run {
        t0s: Vec::new(),
        statuses: Vec::new(),
        cost_eur: 0.0,
        heat_kj: 0.0,
        delivered_kj: 0.0,
        ground_kj: 0.0,
        stored_change_kj: 0.0,
    };
    for k in 0..steps {
        let t0s = match ctl.as_deref_mut() {
            None => 75.0,
            Some(c) => {
                let p: Vec<f64> = (0..n).map(|j| price(k + j)).collect();
                let d: Vec<f64> = (0..n).flat_map(|j| demand(k + j)).collect();
                let input = SolveInput {
                    x0: &x,
                    last_t0s_c: last,
                    price_eur_mwh: &p,
                    demand_kw: &d,
                    day_step: k,
                };
                let rep = c.solve(model, &input).expect("valid solve data");
                r.statuses.push(rep.status);
                rep.applied_t0s_c
            }
        };
        let d = demand(k);
        let out = sim.step(t0s, &d).expect("plant step");
        r.cost_eur += price(k) * out.mean_p0_kw / 1000.0 * (TAU_S / 3600.0) / ETA;
        r.heat_kj += out.mean_p0_kw * TAU_S;
        r.delivered_kj += out.mean_load_kw * TAU_S;
        r.ground_kj += out.mean_p_loss_kw * TAU_S;
        model.step(&x, &[t0s, d[0], d[1]], &mut xn, &mut y, &mut scratch);
        std::mem::swap(&mut x, &mut xn);
        r.t0s.push(t0s);
        last = t0s;
    }
    r.stored_change_kj = sim.outputs().stored_heat_kj - stored0;
    r
}

#[test]
fn nmpc_closed_loop_on_a_tiny_network() {
    let net = Network::from_toml_str(NET).expect("network");
    let model = identify(&net);
    // Demands 70 % / 80 % of design; price 40 €/MWh for the first hour, then 200 €/MWh.
    let demand = |_k: usize| [70.0, 120.0];
    let price = |k: usize| if k < 12 { 40.0 } else { 200.0 };
    // Initial plant state: 12 h at 75 °C after the steady state; the observer's washout runs
    // the model over the same samples from the zero state.
    let mut sim = Simulator::new(&net, SimConfig::default()).expect("plant");
    sim.init_steady(75.0, &demand(0)).expect("steady");
    let n_x = model.dims().n_x;
    let (mut x, mut xn, mut y) = (vec![0.0; n_x], vec![0.0; n_x], vec![0.0; 8]);
    let mut scratch = vec![0.0; model.scratch_len()];
    for k in 0..144 {
        let d = demand(k);
        sim.step(75.0, &d).expect("pre-run");
        model.step(&x, &[75.0, d[0], d[1]], &mut xn, &mut y, &mut scratch);
        std::mem::swap(&mut x, &mut xn);
    }
    let start = sim.snapshot();
    // Short horizon N = 12 (1 h), blocks of N_b = 3; night bounds (Ts >= 65 °C) throughout.
    let cfg = NmpcConfig {
        horizon_steps: 12,
        block_steps: 3,
        day_first_step: 287,
        day_last_step: 287,
        ..NmpcConfig::default()
    };
    let mut ctl = Controller::new(&model, cfg.clone(), SignalMap::contract(2)).expect("ctl");
    let steps = 36;
    let t0 = std::time::Instant::now();
    let nmpc = run(&net, &start, &model, Some(&mut ctl), &x, &price, &demand, steps);
    let wall = t0.elapsed().as_secs_f64();
    let rule = run(&net, &start, &model, None, &x, &price, &demand, steps);
    eprintln!(
        "closed loop: {steps} solves in {wall:.2} s; NMPC {:.3} EUR (stored {:+.1} kWh), \
         rule {:.3} EUR (stored {:+.1} kWh); T0s {:?}; statuses {:?}",
        nmpc.cost_eur,
        nmpc.stored_change_kj / 3600.0,
        rule.cost_eur,
        rule.stored_change_kj / 3600.0,
        nmpc.t0s,
        nmpc.statuses
    );
    // Every solve ended with a status; the usable ones are the vast majority.
    assert_eq!(nmpc.statuses.len(), steps);
    let usable = nmpc.statuses.iter().filter(|s| s.is_usable()).count();
    assert!(usable * 10 >= steps * 9, "usable solves {usable}/{steps}: {:?}", nmpc.statuses);
    // Hard bounds and rate limits on the applied input, from the pre-run's 75 °C on.
    let mut last = 75.0;
    for (k, &t) in nmpc.t0s.iter().enumerate() {
        assert!((cfg.t0s_min_c..=cfg.t0s_max_c).contains(&t), "T0s({k}) = {t}");
        assert!((t - last).abs() <= cfg.dt0s_max_k + 1e-9, "rate at {k}: {last} -> {t}");
        last = t;
    }
    // Energy bookkeeping on the plant closes for both policies.
    for (name, r) in [("nmpc", &nmpc), ("rule", &rule)] {
        let residual = r.heat_kj - r.delivered_kj - r.ground_kj - r.stored_change_kj;
        assert!(residual.abs() <= 1e-9 * r.heat_kj, "{name}: residual {residual} kJ");
    }
    // The price step: the NMPC spends less on the plant than the rule-based policy, also when
    // the heat it drew from the water is bought back at the run's mean price / η, and it
    // supplies hotter water while electricity is cheap than while it is dear.
    assert!(nmpc.cost_eur < rule.cost_eur, "nmpc {} >= rule {}", nmpc.cost_eur, rule.cost_eur);
    let mean_price = (0..steps).map(price).sum::<f64>() / steps as f64;
    let corrected = |r: &Run| r.cost_eur - r.stored_change_kj / 3.6e6 * mean_price / ETA;
    assert!(
        corrected(&nmpc) < corrected(&rule),
        "storage-corrected: nmpc {} >= rule {}",
        corrected(&nmpc),
        corrected(&rule)
    );
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (cheap, dear) = (mean(&nmpc.t0s[..12]), mean(&nmpc.t0s[12..]));
    assert!(cheap > dear, "T0s cheap hour {cheap} <= dear hours {dear}");
}
