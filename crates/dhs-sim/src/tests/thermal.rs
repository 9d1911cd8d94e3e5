//! The thermal model against physics: the analytic steady pipe profile, the transport delay,
//! energy and mass balance with the discrete maximum principle, stagnant water, the steady state
//! as a fixed point, the supply term of the station power, and snapshot/restore.

use super::*;

/// Steady state of one pipe with constant flow q: c_w q dT/dx = -U pi D (T - T_g) gives
/// T(L) = T_g + (T_in - T_g) exp(-a), a = U pi D L / (q c_w). The implicit upwind scheme's
/// steady state is T_k - T_g = (T_{k-1} - T_g) / (1 + a/N), so the outlet is
/// (T_in - T_g)(1 + a/N)^-N = (T_in - T_g) exp(-a) (1 + a^2/(2N) + O(N^-2)): the discrete
/// error is below (T_in - T_g) a^2 / N. The return pipe (the load takes no heat, T_c = T_s)
/// applies the same factor once more.
#[test]
fn single_pipe_steady_outlet_matches_exponential_profile() {
    let (l, d, u, q) = (1000.0, 0.1, 1.0, 1.0);
    let net = single_pipe(l, d, u, q);
    for dx in [10.0, 1.0] {
        let mut sim = Simulator::new(&net, pinned(dx, 60.0)).unwrap();
        let out = sim.init_steady(80.0, &[0.0]).unwrap().clone();
        assert!(out.hydraulic_status.converged);
        assert_eq!(out.qc_kg_s[0], q);
        let a = u * std::f64::consts::PI * d * l / (q * 4186.0);
        let n = l / dx;
        let ts = 10.0 + 70.0 * (-a).exp();
        let t0r = 10.0 + 70.0 * (-2.0 * a).exp();
        let bound = 70.0 * a * a / n;
        assert!((out.ts_c[0] - ts).abs() <= bound, "dx {dx}: {} vs {ts}", out.ts_c[0]);
        assert!((out.t0r_c - t0r).abs() <= 2.0 * bound, "dx {dx}: {} vs {t0r}", out.t0r_c);
        if dx == 1.0 {
            assert!((out.ts_c[0] - ts).abs() < 2e-4);
        }
        // Station heat = ground losses when the load takes nothing.
        assert!((out.p0_kw - out.p_loss_kw).abs() <= 1e-9 * out.p0_kw);
    }
}

/// Transport delay: with U = 0 a step of the inlet temperature reaches the outlet after the
/// residence time rho A L / q. The implicit upwind scheme smears the front (numerical
/// diffusion ~ v dx / 2 + v^2 dt / 2); its 50 % crossing converges to the residence time as
/// dx and dt shrink together at a constant Courant number v dt / dx = 2 (at exactly 1 the
/// discrete front is symmetric and the crossing is exact, which would test nothing). The mean
/// delay of each cell is exactly C / (c_w q), the median lags it by O(dx / v), so the error is
/// first order: we check that it halves (ratio <= 0.6) over four cell sizes and is below
/// 0.5 % on the finest.
#[test]
fn transport_delay_converges_to_residence_time() {
    let (l, d, q) = (1000.0, 0.1, 2.0);
    let net = single_pipe(l, d, 0.0, q);
    let area = std::f64::consts::PI * d * d / 4.0;
    let delay = 983.0 * area * l / q;
    let v = q / (983.0 * area);
    let mut errors = Vec::new();
    for dx in [40.0, 20.0, 10.0, 5.0] {
        let dt = 2.0 * dx / v;
        let mut sim = Simulator::new(&net, pinned(dx, dt)).unwrap();
        sim.init_steady(60.0, &[0.0]).unwrap();
        let (mut t_prev, mut ts_prev) = (0.0, 60.0);
        let mut crossing = f64::NAN;
        for _ in 0..(3.0 * delay / dt) as usize {
            let out = sim.step(80.0, &[0.0]).unwrap();
            if out.ts_c[0] >= 70.0 {
                let w = (70.0 - ts_prev) / (out.ts_c[0] - ts_prev);
                crossing = t_prev + w * (out.time_s - t_prev);
                break;
            }
            (t_prev, ts_prev) = (out.time_s, out.ts_c[0]);
        }
        errors.push((crossing - delay).abs() / delay);
    }
    for w in errors.windows(2) {
        assert!(w[1] < 0.6 * w[0], "errors do not shrink at first order: {errors:?}");
    }
    assert!(errors[3] < 0.005, "finest error {errors:?}");
}

#[test]
fn aroma_energy_mass_balance_and_maximum_principle_over_mprbs_run() {
    let net = aroma();
    let ds = check_energy_and_mass(&net, 3000, 7);
    // No undeclared pipe reverses on the AROMA configuration.
    for (k, (&f, &bi)) in ds.reversed_fraction.iter().zip(&ds.declared_bidirectional).enumerate() {
        assert!(bi || f == 0.0, "pipe {k} reverses in {f} of the time");
    }
}

/// Snapshot and restore reproduce a run bit for bit.
#[test]
fn snapshot_restore_reproduces_run_exactly() {
    let net = aroma();
    let cfg = workload::bench_mprbs_config();
    let mut sim = Simulator::new(&net, cfg.sim).unwrap();
    let mut generator = MprbsGenerator::new(&cfg, &DESIGN, 5).unwrap();
    let mut demand = [0.0; 5];
    let inputs: Vec<(f64, [f64; 5])> =
        (0..60).map(|_| (generator.next_sample(&mut demand), demand)).collect();
    sim.init_steady(inputs[0].0, &inputs[0].1).unwrap();
    for (t, d) in &inputs[..30] {
        sim.step(*t, d).unwrap();
    }
    let snap = sim.snapshot();
    let first: Vec<Outputs> =
        inputs[30..].iter().map(|(t, d)| sim.step(*t, d).unwrap().clone()).collect();
    let mut other = Simulator::new(&net, cfg.sim).unwrap();
    for target in [&mut sim, &mut other] {
        target.restore(&snap).unwrap();
        let again: Vec<Outputs> =
            inputs[30..].iter().map(|(t, d)| target.step(*t, d).unwrap().clone()).collect();
        assert_eq!(first, again);
    }
    let mut buf = sim.snapshot();
    sim.snapshot_into(&mut buf);
    assert_eq!(buf, sim.snapshot());
    let small = Simulator::new(&single_pipe(100.0, 0.1, 0.3, 1.0), SimConfig::default()).unwrap();
    assert!(matches!(sim.restore(&small.snapshot()), Err(SimError::SnapshotMismatch { .. })));
}

/// Zero demand everywhere with no minimum flow: the flows decay to zero, the water stagnates
/// and every stagnant cell relaxes towards the ground as
/// T - T_g <- (T - T_g) / (1 + g dt / C) per step, g / C = 4 U / (rho c_w D) (the discrete
/// form of exp(-4 U t / (rho c_w D))). Nothing becomes NaN, and when the demand returns the
/// plant recovers the steady state of the new inputs.
#[test]
fn zero_demand_cools_towards_ground_and_recovers() {
    let net = aroma();
    let cfg = SimConfig { min_flow_fraction: 0.0, ..SimConfig::default() };
    let mut sim = Simulator::new(&net, cfg).unwrap();
    sim.init_steady(80.0, &DESIGN).unwrap();
    let zero = [0.0; 5];
    for _ in 0..288 {
        let out = sim.step(80.0, &zero).unwrap();
        assert!(out.ts_c.iter().chain(&out.tc_c).chain(&out.qc_kg_s).all(|v| v.is_finite()));
        assert!(out.t0r_c.is_finite() && out.p0_kw.is_finite());
    }
    assert!(sim.outputs().q0_kg_s < 1e-9);
    let before = sim.cell_temperatures().1.to_vec();
    for _ in 0..288 {
        sim.step(80.0, &zero).unwrap();
    }
    // Return pipe 7 -> 5 (pipe 6), middle cell: 288 samples of 20 internal steps of 15 s.
    let (k, g_over_c, expected) = stagnant_return_cell(&net, 288, &before, 10.0);
    let after = sim.cell_temperatures().1[k];
    assert!((after - expected).abs() <= 1e-9, "{after} vs {expected}");
    let continuous = 10.0 + (before[k] - 10.0) * (-g_over_c * 86400.0).exp();
    assert!((after - continuous).abs() <= 1e-3 * (before[k] - 10.0));
    assert!(after < before[k] && after > 10.0);
    // Demand returns: after two days the plant is back at the steady state.
    for _ in 0..576 {
        sim.step(80.0, &DESIGN).unwrap();
    }
    let dynamic = sim.outputs().clone();
    let steady = Simulator::new(&net, cfg).unwrap().init_steady(80.0, &DESIGN).unwrap().clone();
    assert!((dynamic.t0r_c - steady.t0r_c).abs() < 1e-3);
    for i in 0..5 {
        assert!(
            (dynamic.tc_c[i] - 45.0).abs() < 1e-3
                && (dynamic.ts_c[i] - steady.ts_c[i]).abs() < 1e-3
        );
    }
}

/// Fully stagnant water without ground contact (U = 0, no minimum flow, P = 0): the steady
/// state keeps the temperatures (0/0 is never formed) and the dynamics keep them exactly.
#[test]
fn stagnant_pipe_without_ground_contact_stays_finite() {
    let net = single_pipe(500.0, 0.1, 0.0, 1.0);
    let cfg = SimConfig { min_flow_fraction: 0.0, ..SimConfig::default() };
    let mut sim = Simulator::new(&net, cfg).unwrap();
    let out = sim.init_steady(80.0, &[0.0]).unwrap().clone();
    assert_eq!(out.q0_kg_s, 0.0);
    assert!(out.ts_c[0].is_finite() && out.t0r_c.is_finite() && out.p0_kw == 0.0);
    for _ in 0..10 {
        let out = sim.step(80.0, &[0.0]).unwrap();
        assert!(out.ts_c[0] == 10.0 && out.p_loss_kw == 0.0);
    }
    // The demand returns: the flow builds up and hot water arrives.
    for _ in 0..100 {
        sim.step(80.0, &[50.0]).unwrap();
    }
    assert!(sim.outputs().ts_c[0] > 79.9 && (sim.outputs().tc_c[0] - 45.0).abs() < 0.01);
}

/// A single load switched off with the default minimum flow: it takes no heat, T_c = T_s.
#[test]
fn switched_off_load_returns_supply_temperature() {
    let net = aroma();
    let mut sim = Simulator::new(&net, SimConfig::default()).unwrap();
    sim.init_steady(75.0, &DESIGN).unwrap();
    for _ in 0..100 {
        sim.step(75.0, &[100.0, 150.0, 0.0, 300.0, 300.0]).unwrap();
    }
    let out = sim.outputs();
    let (q_min, _) = sim.load_flow_limits(2);
    assert!((out.qc_kg_s[2] - q_min).abs() < 1e-9 && out.tc_c[2] == out.ts_c[2]);
    assert_eq!(out.delivered_kw[2], 0.0);
}

/// The steady state is a fixed point of the dynamics: stepping with the same inputs changes
/// no output by more than round-off.
#[test]
fn steady_state_is_a_fixed_point() {
    let net = aroma();
    let mut sim = Simulator::new(&net, SimConfig::default()).unwrap();
    let steady = sim.init_steady(70.0, &[60.0, 120.0, 90.0, 200.0, 250.0]).unwrap().clone();
    for _ in 0..20 {
        sim.step(70.0, &[60.0, 120.0, 90.0, 200.0, 250.0]).unwrap();
    }
    let out = sim.outputs();
    assert!((out.t0r_c - steady.t0r_c).abs() < 1e-9);
    for i in 0..5 {
        assert!((out.ts_c[i] - steady.ts_c[i]).abs() < 1e-9);
        assert!((out.tc_c[i] - steady.tc_c[i]).abs() < 1e-9);
        assert!((out.qc_kg_s[i] - steady.qc_kg_s[i]).abs() < 1e-12);
    }
}

/// The supply network's energy balance behind the NMPC's `p0_form = "supply_balance"`: in a
/// steady state the station flow is the sum of the load flows, c_w Σ_i qc_i (T0s − Ts_i) is
/// the supply pipes' heat loss (non-negative, growing with T0s), and the rest of the ground
/// loss, the return pipes', hardly moves with T0s, so the supply term carries the station
/// power's whole dependence on T0s at a fixed demand.
#[test]
fn supply_term_carries_the_station_powers_slope_in_the_supply_temperature() {
    let options = dhs_graph::import::ImportOptions { name: "balance".into(), ..Default::default() };
    let cfg = dhs_graph::generate::DistrictConfig { loads: 40, loops: 2, seed: 3, options };
    let net = dhs_graph::generate::district(&cfg).expect("valid district").network;
    let c_w = net.fluid().specific_heat_j_kgk * 1e-3;
    let demand: Vec<f64> = net.loads().map(|(_, s)| 0.5 * s.design_power_kw).collect();
    let mut sim = Simulator::new(&net, SimConfig::default()).unwrap();
    let mut rows = Vec::new();
    for t0s in [72.0, 76.0, 80.0] {
        let out = sim.init_steady(t0s, &demand).unwrap();
        let flow: f64 = out.qc_kg_s.iter().sum();
        assert!((out.q0_kg_s - flow).abs() <= 1e-9 * flow, "q0 {} vs Σ qc {flow}", out.q0_kg_s);
        assert!(out.mean_unmet_kw.abs() < 1e-9, "the demand is met");
        let supply: f64 =
            out.qc_kg_s.iter().zip(&out.ts_c).map(|(q, ts)| c_w * q * (t0s - ts)).sum();
        let delivered: f64 = demand.iter().sum();
        // The steady balance P0 = delivered + ground loss, and the supply share of the loss.
        assert!((out.p0_kw - delivered - out.p_loss_kw).abs() < 1e-6 * out.p0_kw);
        assert!(
            supply > 0.0 && supply < out.p_loss_kw,
            "supply loss {supply} of {}",
            out.p_loss_kw
        );
        rows.push((out.p0_kw, supply, out.p_loss_kw - supply));
    }
    let (p0_slope, supply_slope) = ((rows[2].0 - rows[0].0) / 8.0, (rows[2].1 - rows[0].1) / 8.0);
    assert!(supply_slope > 0.0 && rows[1].1 > rows[0].1, "hotter supply, more loss: {rows:?}");
    let return_change = (rows[2].2 - rows[0].2).abs();
    assert!(return_change < 0.1 * (rows[2].1 - rows[0].1), "return loss moved: {rows:?}");
    assert!((p0_slope - supply_slope).abs() < 0.1 * supply_slope, "{p0_slope} vs {supply_slope}");
}
