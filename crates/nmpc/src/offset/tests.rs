//! The closed loop of offset-free NMPC on a one-load plant whose heat loss the model
//! underestimates: with the paper's open-loop observer the plant's supply temperature settles
//! below its bound by the model's steady-state error; with the offset-free observer and the
//! prediction on [`OutputOffset`] the bound holds on the plant.

use faer::Mat;
use rnn_core::SequenceModel;

use crate::observer::{DisturbanceConfig, Observer};
use crate::test_support::LinearModel;
use crate::{Controller, NmpcConfig, OutputOffset, SignalMap, SolveInput};

/// One load: `Ts+ = 0.8 Ts + 0.2 T0s − loss · P`; outputs `[T0r, q0, Ts, Tc, qc]` with
/// `T0r = 0.5 Ts + 10 °C`, `q0 = 30 kg/s`, `Tc = 45 °C`, `qc = 5 kg/s`. At a steady state
/// T0s − Ts = loss · P / 0.2, so P0 = c_w q0 (T0s − T0r) grows with Ts and the economic
/// optimum rides the lower bound of Ts.
fn one_load(loss: f64) -> LinearModel {
    LinearModel {
        a: Mat::from_fn(1, 1, |_, _| 0.8),
        b: Mat::from_fn(1, 2, |_, j| [0.2, -loss][j]),
        c: Mat::from_fn(5, 1, |i, _| [0.5, 0.0, 1.0, 0.0, 0.0][i]),
        d: Mat::zeros(5, 2),
        e: vec![0.0],
        f: vec![10.0, 30.0, 0.0, 45.0, 5.0],
    }
}

/// Runs `samples` closed-loop samples at constant price and demand with the supply
/// temperature bounded below by 65 °C and returns the plant's supply temperatures.
fn closed_loop(offset_free: bool, samples: usize) -> (Vec<f64>, Vec<f64>) {
    let (model, plant) = (one_load(0.004), one_load(0.0045));
    let n = 24;
    // T* = 60 °C, below the bound: the terminal cost pulls Ts down too (with the default
    // 75 °C it would hold Ts above 65 °C).
    let cfg = NmpcConfig { horizon_steps: n, t_star_c: 60.0, ..NmpcConfig::default() };
    let mut ctl = Controller::new(&model, cfg, SignalMap::contract(1)).expect("valid setup");
    let scale = [1.0, 1.0, 1.0, 1.0, 1.0];
    let mut obs = if offset_free {
        Observer::offset_free(&model, &scale, 0.05, &DisturbanceConfig::default()).expect("valid")
    } else {
        Observer::open_loop(&model)
    };
    let (price, demand, ts_min) = (vec![60.0; n], vec![800.0; n], vec![65.0; n]);
    // Plant and model start from the same (zero) state, so that only the model error differs.
    let (mut xp, mut xn, mut y) = ([0.0], [0.0], [0.0; 5]);
    let (mut last, mut ts, mut d_ts) = (75.0, Vec::new(), Vec::new());
    for _ in 0..samples {
        let zero = [0.0; 5];
        let d = obs.disturbance().unwrap_or(&zero).to_vec();
        let input = SolveInput {
            x0: obs.state(),
            last_t0s_c: last,
            price_eur_mwh: &price,
            demand_kw: &demand,
            ts_min_c: &ts_min,
        };
        let pred = OutputOffset::new(&model, &d).expect("five offsets");
        let rep = ctl.solve(&pred, &input).expect("valid data");
        assert!(rep.status.is_usable(), "{:?}", rep.status);
        last = rep.applied_t0s_c;
        let u = [last, 800.0];
        plant.step(&xp, &u, &mut xn, &mut y, &mut []);
        xp = xn;
        ts.push(y[2]);
        obs.update(&model, &u, &y).expect("sizes");
        d_ts.push(d[2]);
    }
    (ts, d_ts)
}

#[test]
fn offset_free_nmpc_removes_the_steady_state_violation() {
    // The plant's steady state under T0s is T0s − 18 K, the model's T0s − 16 K.
    let (ts_open, _) = closed_loop(false, 80);
    let (ts_free, d_ts) = closed_loop(true, 80);
    let tail = |v: &[f64]| v[60..].iter().copied().fold(f64::INFINITY, f64::min);
    // Open loop: the model holds its Ts at 65 °C, the plant settles 2 K lower.
    assert!((tail(&ts_open) - 63.0).abs() < 0.05, "open loop: plant Ts {}", tail(&ts_open));
    // Offset-free: the bound holds on the plant, and the disturbance estimate is the
    // steady-state mismatch of Ts.
    assert!(tail(&ts_free) > 65.0 - 0.02, "offset-free: plant Ts {}", tail(&ts_free));
    assert!(tail(&ts_free) < 65.0 + 0.1, "and no more than needed: {}", tail(&ts_free));
    assert!((d_ts[79] + 2.0).abs() < 0.05, "estimated Ts disturbance {}", d_ts[79]);
}
