//! Tests of the simulator against physics: analytic pipe solutions, conservation laws, loop
//! hydraulics, the discrete maximum principle, determinism.

use dhs_graph::{Fluid, Ground, LoadSpec, Network, Node, NodeId, NodeKind, Pipe, Substation};
use proptest::prelude::*;

use super::*;

fn aroma() -> Network {
    dhs_graph::aroma()
}

/// AROMA with the load shares of the public source (0.11/0.38/0.34/0.08/0.08 of 1 MW),
/// valves at the design flow for 30 K: the pipe 3 -> 7 (pipe 4) then reverses
/// (as the AROMA notes in `configs/aroma.toml` say) although it is not declared bidirectional.
fn aroma_public_shares() -> Network {
    let net = aroma();
    let shares = [0.11, 0.38, 0.34, 0.08, 0.08];
    let mut nodes = net.nodes().to_vec();
    let mut k = 0;
    for node in &mut nodes {
        if let NodeKind::Load(spec) = &mut node.kind {
            spec.design_power_kw = 1000.0 * shares[k];
            spec.max_flow_kg_s = Some(spec.design_power_kw * 1e3 / (4186.0 * 30.0));
            k += 1;
        }
    }
    Network::new("aroma-public", *net.fluid(), *net.ground(), nodes, net.pipes().to_vec()).unwrap()
}

fn load(id: u32, power: f64, max_flow: f64) -> Node {
    load_with(id, power, max_flow, Substation::ReturnControl { setpoint_c: 45.0 })
}

/// A load with a valve limit and the given substation.
fn load_with(id: u32, power: f64, max_flow: f64, substation: Substation) -> Node {
    Node {
        id: NodeId(id),
        kind: NodeKind::Load(LoadSpec {
            design_power_kw: power,
            max_flow_kg_s: Some(max_flow),
            min_flow_kg_s: None,
            substation,
            building: None,
        }),
        name: None,
        position: None,
    }
}

/// Station 0 -> load 1 through one pipe; the load flow is pinned at `q` (min = max flow).
fn single_pipe(length: f64, diameter: f64, u: f64, q: f64) -> Network {
    let mut pipe = Pipe::new(0, 1, length, diameter);
    pipe.u_w_m2k = u;
    Network::new(
        "single",
        Fluid::default(),
        Ground::default(),
        vec![Node::station(0), load(1, 100.0, q)],
        vec![pipe],
    )
    .unwrap()
}

fn pinned(cell_length_m: f64, step_s: f64) -> SimConfig {
    SimConfig {
        min_flow_fraction: 1.0,
        cell_length_m,
        internal_step_s: step_s,
        tau_s: step_s,
        ..SimConfig::default()
    }
}

const DESIGN: [f64; 5] = [100.0, 150.0, 150.0, 300.0, 300.0];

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

/// Energy balance of a run: the stored heat changes by station heat minus load heat minus
/// ground losses, sum_k (P0_k - P_load_k - P_loss_k) tau = E_end - E_start. The scheme
/// conserves it exactly per internal step (telescoping fluxes, conservative mixing), so we
/// demand 1e-3 of the station heat (a 0.1 % tolerance) and in fact get round-off.
#[track_caller]
fn check_energy_and_mass(net: &Network, n_samples: usize, seed: u64) -> Dataset {
    let cfg = workload::bench_mprbs_config();
    let mut sim = Simulator::new(net, cfg.sim).unwrap();
    let design: Vec<f64> = net.loads().map(|(_, s)| s.design_power_kw).collect();
    let mut generator = MprbsGenerator::new(&cfg, &design, seed).unwrap();
    let mut demand = vec![0.0; design.len()];
    let t0s = generator.next_sample(&mut demand);
    let e0 = sim.init_steady(t0s, &demand).unwrap().stored_heat_kj;
    let (mut station, mut balance) = (0.0, 0.0);
    let (_, sup, ret) = bounds_check_init(&sim);
    let (mut hot, mut cold) = (sup.max(ret), sup.min(ret).min(sim.ground_temperature_c()));
    let mut e1 = e0;
    for _ in 0..n_samples {
        let t0s = generator.next_sample(&mut demand);
        hot = hot.max(t0s);
        let out = sim.step(t0s, &demand).unwrap();
        assert!(out.hydraulic_status.converged);
        let scale = out.q0_kg_s.max(1.0);
        assert!(
            out.max_mass_imbalance_kg_s <= 1e-12 * scale,
            "mass {}",
            out.max_mass_imbalance_kg_s
        );
        station += out.mean_p0_kw * 300.0;
        balance += (out.mean_p0_kw - out.mean_load_kw - out.mean_p_loss_kw) * 300.0;
        e1 = out.stored_heat_kj;
        for &tc in &out.tc_c {
            cold = cold.min(tc);
        }
        check_maximum_principle(&sim, cold, hot);
    }
    let err = (balance - (e1 - e0)).abs();
    assert!(err <= 1e-3 * station, "energy error {err} kJ of {station} kJ");
    assert!(err <= 1e-8 * station, "energy error {err} kJ of {station} kJ (round-off expected)");
    generate_mprbs(net, &cfg, n_samples, seed).unwrap()
}

fn bounds_check_init(sim: &Simulator) -> ((), f64, f64) {
    let (s, r) = sim.cell_temperatures();
    let max = |v: &[f64]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    ((), max(s).max(max(r)), min(s).min(min(r)))
}

/// Discrete maximum principle: every new cell temperature is a convex combination of its old
/// value, its upwind neighbour (or the mixed node temperature, itself a convex combination of
/// inflows) and T_g, so no temperature leaves [min(T_g, coldest inlet, initial), max(hottest
/// inlet, initial)]. Inlets are T0s (supply) and the load outlets T_c (return).
#[track_caller]
fn check_maximum_principle(sim: &Simulator, cold: f64, hot: f64) {
    let (s, r) = sim.cell_temperatures();
    for &t in s.iter().chain(r) {
        assert!(
            t.is_finite() && t <= hot + 1e-9 && t >= cold - 1e-9,
            "{t} outside [{cold}, {hot}]"
        );
    }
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

/// Two parallel paths 1 -> 2 (direct pipe) and 1 -> 4 -> 2 between the same nodes: at the
/// solution both have the same head loss (the loop equation). Checked in the turbulent,
/// transitional and laminar regimes (pinned load flows 4, 0.2 and 0.002 kg/s). Node 4 is a
/// junction. The pump head is twice the supply drop to the critical load plus its minimum
/// differential pressure.
#[test]
fn two_path_loop_head_losses_agree() {
    for q in [4.0, 0.2, 0.002] {
        let net = Network::new(
            "loop",
            Fluid::default(),
            Ground::default(),
            vec![Node::station(0), Node::junction(1), load(2, 100.0, q), Node::junction(4)],
            vec![
                Pipe::new(0, 1, 100.0, 0.1),
                Pipe::new(1, 2, 300.0, 0.08),
                Pipe::new(1, 4, 200.0, 0.06),
                Pipe::new(4, 2, 250.0, 0.07),
            ],
        )
        .unwrap();
        let mut sim = Simulator::new(&net, pinned(10.0, 60.0)).unwrap();
        assert_eq!(sim.n_loops(), 1);
        let out = sim.init_steady(80.0, &[50.0]).unwrap();
        assert!(out.hydraulic_status.converged);
        let dp = &out.pipe_dp_pa;
        let (a, b) = (dp[1], dp[2] + dp[3]);
        assert!((a - b).abs() <= 1e-6 * a.abs(), "q {q}: {a} vs {b}");
        let f = &out.pipe_flow_kg_s;
        assert!((f[1] + f[3] - q).abs() <= 1e-12 * q && (f[2] - f[3]).abs() <= 1e-15);
        assert!(f[1] > 0.0 && f[2] > 0.0);
        let head = 2.0 * (dp[0] + dp[1]) + SimConfig::default().min_substation_dp_pa;
        assert!((out.pump_head_pa - head).abs() <= 1e-9 * head);
    }
}

/// On AROMA the bidirectional pipe 7-8 (pipe 8) flows 8 -> 7 at the design demand and
/// 7 -> 8 when load 4 and its neighbour 2 draw much more than loads 3 and 5 (found by
/// trying patterns; kept as a regression test of the direction logic).
#[test]
fn aroma_pipe_7_8_flows_both_ways() {
    let net = aroma();
    let mut sim = Simulator::new(&net, SimConfig::default()).unwrap();
    let a = sim.init_steady(75.0, &DESIGN).unwrap().pipe_flow_kg_s[8];
    assert!(a < -0.1, "design demand: q_78 = {a}");
    let b = sim.init_steady(75.0, &[30.0, 150.0, 45.0, 300.0, 90.0]).unwrap().pipe_flow_kg_s[8];
    assert!(b > 0.1, "second pattern: q_78 = {b}");
    // The thermal model follows: dynamic steps with the second pattern stay consistent.
    let mut sim2 = Simulator::new(&net, SimConfig::default()).unwrap();
    sim2.init_steady(75.0, &DESIGN).unwrap();
    for _ in 0..100 {
        let out = sim2.step(75.0, &[30.0, 150.0, 45.0, 300.0, 90.0]).unwrap();
        assert!(out.tc_c.iter().chain(&out.ts_c).all(|t| t.is_finite()));
    }
    assert!(sim2.outputs().pipe_flow_kg_s[8] > 0.1);
}

/// A network where an undeclared pipe reverses: AROMA with the public load shares. The pipe
/// 3 -> 7 carries load 3's water from junction 7, the simulation stays conservative and
/// bounded, and the data set reports the reversal.
#[test]
fn undeclared_reversal_is_simulated_and_reported() {
    let net = aroma_public_shares();
    let mut sim = Simulator::new(&net, SimConfig::default()).unwrap();
    let design: Vec<f64> = net.loads().map(|(_, s)| s.design_power_kw).collect();
    let out = sim.init_steady(75.0, &design).unwrap();
    assert!(out.pipe_flow_kg_s[4] < 0.0, "pipe 3 -> 7 flows {}", out.pipe_flow_kg_s[4]);
    let ds = check_energy_and_mass(&net, 600, 3);
    assert!(
        !ds.declared_bidirectional[4] && ds.reversed_fraction[4] > 0.2,
        "{:?}",
        ds.reversed_fraction
    );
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

/// The middle cell of AROMA's return pipe 7 -> 5 (pipe 6) after `samples` samples of 20
/// internal steps of 15 s of stagnant water, from `before` (the return cells) towards the
/// ground at `t_g`: its index, g / C = 4 U / (rho c_w D), and the discrete law
/// T_g + (T - T_g) (1 + g dt / C)^-n.
fn stagnant_return_cell(
    net: &Network,
    samples: i32,
    before: &[f64],
    t_g: f64,
) -> (usize, f64, f64) {
    let pipe = &net.pipes()[6];
    let g_over_c = 4.0 * pipe.u_w_m2k / (983.0 * 4186.0 * pipe.diameter_m);
    let factor = (1.0 + g_over_c * 15.0_f64).powi(-(samples * 20));
    let offset: usize = net.pipes()[..6].iter().map(|p| (p.length_m / 10.0).round() as usize).sum();
    let k = offset + 20;
    (k, g_over_c, t_g + (before[k] - t_g) * factor)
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

/// Valve saturation: at T0s = 65 C and full demand the load needs more than its valve
/// allows, so q = q_max and T_c = T_s - P / (q_max c_w) < T_c*; when even the heat exchanger
/// limit T_min binds, the rest of the demand is unmet.
#[test]
fn saturated_valve_lowers_return_temperature_and_reports_unmet_heat() {
    let net = aroma();
    let mut sim = Simulator::new(&net, SimConfig::default()).unwrap();
    let out = sim.init_steady(65.0, &DESIGN).unwrap().clone();
    for (i, p) in DESIGN.iter().enumerate() {
        let (_, q_max) = sim.load_flow_limits(i);
        assert_eq!(out.qc_kg_s[i], q_max);
        let tc = out.ts_c[i] - p * 1e3 / (q_max * 4186.0);
        assert!((out.tc_c[i] - tc.max(25.0)).abs() < 1e-9 && out.tc_c[i] < 45.0);
    }
    let out = sim.init_steady(50.0, &DESIGN).unwrap();
    assert!(out.tc_c.iter().all(|&t| (t - 25.0).abs() < 1e-12));
    assert!(out.unmet_kw.iter().all(|&u| u > 0.0));
}

#[test]
fn mprbs_is_deterministic_and_respects_levels_and_holds() {
    let cfg = workload::bench_mprbs_config();
    let mut a = MprbsGenerator::new(&cfg, &DESIGN, 11).unwrap();
    let mut b = MprbsGenerator::new(&cfg, &DESIGN, 11).unwrap();
    let mut c = MprbsGenerator::new(&cfg, &DESIGN, 12).unwrap();
    let (mut da, mut db, mut dc) = ([0.0; 5], [0.0; 5], [0.0; 5]);
    let mut differs = false;
    let mut runs = vec![0usize];
    let mut prev = f64::NAN;
    let mut hold = 0;
    for _ in 0..5000 {
        let (ta, tb, tc) = (a.next_sample(&mut da), b.next_sample(&mut db), c.next_sample(&mut dc));
        assert_eq!((ta, da), (tb, db));
        differs |= ta != tc || da != dc;
        assert!((65.0..=85.0).contains(&ta) && ((ta - 65.0) / 2.5).fract().abs() < 1e-9);
        for (d, p) in da.iter().zip(DESIGN) {
            assert!(*d >= 0.3 * p - 1e-9 && *d <= p + 1e-9);
        }
        if ta == prev {
            hold += 1;
        } else {
            runs.push(hold);
            hold = 1;
        }
        prev = ta;
    }
    assert!(differs);
    // Inner runs (a level change at both ends) last between 6 and 36 samples.
    for &r in &runs[2..] {
        assert!((6..=36).contains(&r), "hold {r}");
    }
}

#[test]
fn invalid_inputs_and_configs_are_errors() {
    let net = aroma();
    let mut sim = Simulator::new(&net, SimConfig::default()).unwrap();
    assert!(matches!(sim.step(f64::NAN, &DESIGN), Err(SimError::InvalidSupplyTemperature { .. })));
    assert!(matches!(
        sim.step(70.0, &DESIGN[..4]),
        Err(SimError::DemandCount { expected: 5, got: 4 })
    ));
    let bad = [100.0, -1.0, 150.0, 300.0, 300.0];
    assert!(matches!(sim.step(70.0, &bad), Err(SimError::InvalidDemand { load: NodeId(2), .. })));
    assert!(matches!(sim.step_for(70.0, &DESIGN, 0.0), Err(SimError::InvalidDuration { .. })));
    for cfg in [
        SimConfig { tau_s: 0.0, ..SimConfig::default() },
        SimConfig { min_flow_fraction: 1.5, ..SimConfig::default() },
        SimConfig { cell_length_m: f64::NAN, ..SimConfig::default() },
    ] {
        assert!(matches!(Simulator::new(&net, cfg), Err(SimError::InvalidConfig { .. })));
    }
    let times = [0.0, 300.0, 300.0];
    let err = simulate_table(&net, SimConfig::default(), &times, &[70.0; 3], &[100.0; 15]);
    assert_eq!(err, Err(SimError::NonIncreasingTime { row: 2 }));
}

/// A generated 100-load meshed network: every loop solve converges, the mass and energy
/// balances hold and the maximum principle holds.
#[test]
fn generated_meshed_network_balances() {
    let net = workload::generated_network(100, 3);
    let sim = Simulator::new(&net, SimConfig::default()).unwrap();
    assert!(sim.n_loops() >= 3);
    check_energy_and_mass(&net, 40, 2);
}

/// The benchmark bodies at their smallest size.
#[test]
fn bench_bodies_run() {
    assert!(workload::simulate_samples(&aroma(), 2).is_finite());
    assert!(workload::simulate_samples(&workload::generated_network(100, 1), 2).is_finite());
    // The dhs-graph generator's networks (the `graph_generator_network` bench group).
    let scale = dhs_graph::generate::scale_network(334);
    assert!(workload::simulate_samples(&scale, 2).is_finite());
}

/// simulate_table on the inputs of a generated data set reproduces its outputs (same
/// initialisation, same held inputs).
#[test]
fn simulate_table_reproduces_generated_data() {
    let net = aroma();
    let cfg = MprbsConfig { warmup_samples: 0, ..workload::bench_mprbs_config() };
    let ds = generate_mprbs(&net, &cfg, 50, 4).unwrap();
    let n = ds.columns.len();
    let times: Vec<f64> = ds.column(0).collect();
    let t0s: Vec<f64> = ds.column(1).collect();
    let demand: Vec<f64> = (0..ds.n_rows()).flat_map(|k| ds.row(k)[2..7].to_vec()).collect();
    let again = simulate_table(&net, cfg.sim, &times, &t0s, &demand).unwrap();
    assert_eq!(again.columns.len(), n);
    assert_eq!(again.values, ds.values);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]
    /// Random held inputs (zero demands included) on a small looped network: energy is
    /// conserved, the maximum principle holds, nothing becomes NaN.
    #[test]
    fn random_inputs_conserve_energy_and_stay_bounded(
        inputs in proptest::collection::vec((60.0..90.0f64, proptest::collection::vec(prop_oneof![Just(0.0), 0.0..200.0f64], 2)), 5..25),
        min_flow in prop_oneof![Just(0.0), Just(0.02)],
    ) {
        let net = loop2();
        let cfg = SimConfig { min_flow_fraction: min_flow, ..SimConfig::default() };
        let mut sim = Simulator::new(&net, cfg).unwrap();
        let e0 = sim.init_steady(inputs[0].0, &inputs[0].1).unwrap().stored_heat_kj;
        let (_, hi, lo) = bounds_check_init(&sim);
        let (mut hot, mut cold) = (hi, lo.min(10.0));
        let (mut station, mut balance, mut e1) = (0.0, 0.0, e0);
        for (t0s, demand) in &inputs {
            hot = hot.max(*t0s);
            let out = sim.step(*t0s, demand).unwrap();
            station += out.mean_p0_kw.abs() * 300.0;
            balance += (out.mean_p0_kw - out.mean_load_kw - out.mean_p_loss_kw) * 300.0;
            e1 = out.stored_heat_kj;
            for &tc in &out.tc_c { cold = cold.min(tc); }
            check_maximum_principle(&sim, cold, hot);
        }
        prop_assert!((balance - (e1 - e0)).abs() <= 1e-8 * station.max(1.0));
    }
}

/// The two-load looped network of the property test, with a junction.
fn loop2() -> Network {
    Network::new(
        "loop2",
        Fluid::default(),
        Ground::default(),
        vec![Node::station(0), Node::junction(1), load(2, 150.0, 1.5), load(3, 150.0, 1.5)],
        vec![
            Pipe::new(0, 1, 200.0, 0.08),
            Pipe::new(1, 2, 300.0, 0.06),
            Pipe::new(1, 3, 250.0, 0.06),
            Pipe::new(2, 3, 150.0, 0.05),
        ],
    )
    .unwrap()
}

/// The per-pipe heat losses use the bookkeeping of the total: they sum to `p_loss_kw`, with
/// and without the pipe-wall model; the per-load unmet means sum to the total; the pressures
/// are those of the station's pump: 0 drop at the station, the minimum differential pressure
/// at the critical load and at least that everywhere; node temperatures agree with the load
/// and station values.
#[test]
fn per_pipe_losses_sum_to_the_total_and_pressures_follow_the_pump_head() {
    let cfg = SimConfig::default();
    for net in
        [aroma(), loop2(), aroma().with_pipe_wall(Some(dhs_graph::PipeWall::default())).unwrap()]
    {
        let n_loads = net.load_ids().len();
        let mut sim = Simulator::new(&net, cfg).unwrap();
        let demand: Vec<f64> = (0..n_loads).map(|i| 80.0 + 30.0 * i as f64).collect();
        sim.init_steady(75.0, &demand).unwrap();
        for k in 0..6 {
            let t0s = if k % 2 == 0 { 65.0 } else { 80.0 };
            // Large demands in some samples so that some heat is unmet.
            let d: Vec<f64> = demand.iter().map(|p| p * (1.0 + 3.0 * (k % 3) as f64)).collect();
            let out = sim.step(t0s, &d).unwrap();
            let sum: f64 = out.pipe_loss_kw.iter().sum();
            assert!(out.p_loss_kw > 0.0);
            assert!(
                (sum - out.p_loss_kw).abs() <= 1e-12 * out.p_loss_kw,
                "{sum} vs {}",
                out.p_loss_kw
            );
            assert!(out.pipe_loss_kw.iter().all(|&l| l > 0.0));
            let unmet: f64 = out.mean_unmet_load_kw.iter().sum();
            assert!((unmet - out.mean_unmet_kw).abs() <= 1e-9 * out.mean_unmet_kw.max(1.0));
            for i in 0..n_loads {
                assert!(out.load_supply_pressure_pa[i] <= 0.0);
                let dp = out.pump_head_pa + 2.0 * out.load_supply_pressure_pa[i];
                assert_eq!(out.load_dp_pa[i], dp);
                assert!(out.load_dp_pa[i] >= cfg.min_substation_dp_pa - 1e-6);
                let node = net.node_index(net.load_ids()[i]).unwrap();
                assert_eq!(out.node_ts_c[node], out.ts_c[i]);
                assert!(out.delivered_kw[i] <= out.demand_kw[i] * (1.0 + 1e-12));
                assert_eq!(out.unmet_kw[i], (out.demand_kw[i] - out.delivered_kw[i]).max(0.0));
            }
            let critical = out.load_dp_pa.iter().copied().fold(f64::INFINITY, f64::min);
            assert!((critical - cfg.min_substation_dp_pa).abs() <= 1e-6, "{critical}");
            let station = net.node_index(net.station()).unwrap();
            assert_eq!(out.node_tr_c[station], out.t0r_c);
            assert_eq!(out.node_ts_c[station], t0s);
        }
    }
}

/// `Full` records the standard columns first, bit for bit, then the documented extra
/// columns; the per-pipe losses of a row sum to its `P_loss`, delivered plus unmet heat is
/// the demand, and the per-load unmet energies sum to the total.
#[test]
fn full_outputs_extend_the_standard_columns() {
    let net = loop2();
    let cfg = MprbsConfig { warmup_samples: 2, ..workload::bench_mprbs_config() };
    let std_ds = generate_mprbs(&net, &cfg, 30, 5).unwrap();
    let full = generate_mprbs_with(&net, &cfg, 30, 5, OutputSelection::Full).unwrap();
    let n = std_ds.columns.len();
    assert_eq!(full.columns[..n], std_ds.columns[..]);
    let extra: Vec<&str> = full.columns[n..].iter().map(String::as_str).collect();
    assert_eq!(
        extra,
        [
            "pump_head_pa",
            "ps_2",
            "dp_2",
            "Pdel_2",
            "Punmet_2",
            "ps_3",
            "dp_3",
            "Pdel_3",
            "Punmet_3",
            "Ploss_pipe0",
            "Ploss_pipe1",
            "Ploss_pipe2",
            "Ploss_pipe3",
            "Ts_node1",
            "Tr_node1",
        ]
    );
    assert_eq!(full.columns, full_output_columns(&net));
    for name in &extra {
        assert_eq!(dhs_signals::Signal::parse(name), None, "{name} is not a model signal");
    }
    for k in 0..full.n_rows() {
        assert_eq!(full.row(k)[..n], *std_ds.row(k));
        let col = |name: &str| full.row(k)[full.column_index(name).unwrap()];
        let losses: f64 = (0..4).map(|p| col(&format!("Ploss_pipe{p}"))).sum();
        assert!((losses - col("P_loss")).abs() <= 1e-12 * col("P_loss"));
        for id in [2, 3] {
            let p = col(&format!("P_{id}"));
            let (del, unmet) = (col(&format!("Pdel_{id}")), col(&format!("Punmet_{id}")));
            assert!((del + unmet - p).abs() <= 1e-9 * p.max(1.0), "{del} + {unmet} vs {p}");
            assert!(col(&format!("dp_{id}")) >= cfg.sim.min_substation_dp_pa - 1e-6);
        }
    }
    assert_eq!(full.unmet_kwh_by_load, std_ds.unmet_kwh_by_load);
    let by_load: f64 = std_ds.unmet_kwh_by_load.iter().sum();
    assert!((by_load - std_ds.unmet_kwh).abs() <= 1e-9 * std_ds.unmet_kwh.max(1.0));
}

/// The `[sim]` table without `input_interpolation` is valid and holds; `"linear"` parses, an
/// unknown value is an error; the serialised default has no such key (old metadata and hashes
/// unchanged); the MPRBS data set rejects `linear`.
#[test]
fn input_interpolation_defaults_to_hold_and_parses() {
    let old: SimConfig = toml::from_str("tau_s = 300.0\n").unwrap();
    assert_eq!(old, SimConfig::default());
    assert_eq!(old.input_interpolation, InputInterpolation::Hold);
    let lin: SimConfig = toml::from_str("input_interpolation = \"linear\"\n").unwrap();
    assert_eq!(lin.input_interpolation, InputInterpolation::Linear);
    assert!(toml::from_str::<SimConfig>("input_interpolation = \"cubic\"\n").is_err());
    assert!(!toml::to_string(&SimConfig::default()).unwrap().contains("input_interpolation"));
    assert!(toml::to_string(&lin).unwrap().contains("input_interpolation = \"linear\""));
    let cfg = MprbsConfig { sim: lin, ..MprbsConfig::aroma() };
    assert_eq!(cfg.validate(), Err(SimError::HeldInputsOnly { context: "the MPRBS data set" }));
}

/// Four 300 s rows of an AROMA input table with a flat first interval (so that a table of
/// its midpoint values starts in the same steady state) and ramps after it.
fn ramp_table() -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let times = vec![0.0, 300.0, 600.0, 900.0, 1200.0];
    let t0s = vec![75.0, 75.0, 85.0, 68.0, 70.0];
    let demand: Vec<f64> =
        [1.0, 1.0, 1.6, 0.4, 0.9].iter().flat_map(|f| DESIGN.iter().map(move |p| p * f)).collect();
    (times, t0s, demand)
}

/// Linear interpolation evaluates internal step j of n at its midpoint: a ramped row gives
/// exactly the outputs of n held rows of tau/n with the ramp's midpoint values (the limit of
/// many short held rows, reached here at the internal step), both for one simulator step and
/// for a whole table; the output row of a ramped interval keeps the row's own inputs.
#[test]
fn linear_ramp_equals_held_rows_at_the_internal_step_midpoints() {
    let net = aroma();
    let cfg = SimConfig { input_interpolation: InputInterpolation::Linear, ..SimConfig::default() };
    let n_sub = cfg.substeps(cfg.tau_s);
    assert_eq!(n_sub, 20);
    let (times, t0s, demand) = ramp_table();
    let row = |k: usize| &demand[k * 5..(k + 1) * 5];
    let mid = |k: usize, j: usize| {
        let s = (j as f64 + 0.5) / n_sub as f64;
        let t = t0s[k] + (t0s[k + 1] - t0s[k]) * s;
        let d: Vec<f64> = row(k).iter().zip(row(k + 1)).map(|(a, b)| a + (b - a) * s).collect();
        (t, d)
    };
    // One step.
    let mut a = Simulator::new(&net, cfg).unwrap();
    let mut b = Simulator::new(&net, cfg).unwrap();
    a.init_steady(75.0, row(1)).unwrap();
    b.init_steady(75.0, row(1)).unwrap();
    let ramp = a.step_linear_for(t0s[1], row(1), t0s[2], row(2), 300.0).unwrap().clone();
    for j in 0..n_sub {
        let (t, d) = mid(1, j);
        b.step_for(t, &d, 15.0).unwrap();
    }
    let held = b.outputs();
    assert_eq!((ramp.ts_c.clone(), ramp.tc_c.clone()), (held.ts_c.clone(), held.tc_c.clone()));
    assert_eq!((ramp.qc_kg_s.clone(), ramp.t0r_c), (held.qc_kg_s.clone(), held.t0r_c));
    assert_eq!((ramp.t0s_c, ramp.demand_kw.clone()), (held.t0s_c, held.demand_kw.clone()));
    // A table.
    let lin = simulate_table(&net, cfg, &times, &t0s, &demand).unwrap();
    let (mut dense_t, mut dense_t0s, mut dense_d) = (Vec::new(), Vec::new(), Vec::new());
    for (k, &start) in times[..times.len() - 1].iter().enumerate() {
        for j in 0..n_sub {
            let (t, d) = mid(k, j);
            dense_t.push(start + 15.0 * j as f64);
            dense_t0s.push(t);
            dense_d.extend(d);
        }
    }
    let hold = SimConfig::default();
    let dense = simulate_table(&net, hold, &dense_t, &dense_t0s, &dense_d).unwrap();
    let first_output = 2 + 5;
    for k in 0..times.len() - 1 {
        // Linear row k ends at times[k + 1], as does the last dense row of its interval.
        let d = dense.row(k * n_sub + n_sub - 1);
        assert_eq!(lin.row(k)[first_output..], d[first_output..], "row {k}");
        assert_eq!(lin.row(k)[..first_output], [&[times[k], t0s[k]], row(k)].concat()[..]);
    }
    // Held, the same table differs after the first ramp.
    let held = simulate_table(&net, hold, &times, &t0s, &demand).unwrap();
    assert_eq!(held.row(0), lin.row(0));
    assert_ne!(held.row(1)[first_output..], lin.row(1)[first_output..]);
    // Invalid end values are errors, in a table naming the row that holds them.
    let mut sim = Simulator::new(&net, hold).unwrap();
    sim.init_steady(t0s[0], row(0)).unwrap();
    assert!(sim.step_linear_for(70.0, row(0), f64::NAN, row(0), 300.0).is_err());
    let mut bad = demand.clone();
    bad[3 * 5] = -1.0;
    let err = simulate_table(&net, cfg, &times, &t0s, &bad).unwrap_err();
    assert!(matches!(err, SimError::Row { row: 3, .. }), "{err:?}");
}

/// A linear demand ramp that is met delivers its trapezoid integral (the midpoint rule is
/// exact for linear functions); held rows deliver the rectangles instead. `demand_kwh` of the
/// data set is the trapezoid too.
#[test]
fn linear_demand_ramps_deliver_the_trapezoid_integral() {
    // Flow pinned at 3 kg/s: 150 kW cool the water by 12 K, never to the outlet limit.
    let net = single_pipe(300.0, 0.08, 0.3, 3.0);
    let base = SimConfig { min_flow_fraction: 1.0, ..SimConfig::default() };
    let lin = SimConfig { input_interpolation: InputInterpolation::Linear, ..base };
    let times = [0.0, 300.0, 600.0, 1200.0, 1500.0];
    let demand = [20.0, 150.0, 60.0, 100.0, 100.0];
    let t0s = [80.0; 5];
    let trapezoid: f64 =
        (0..4).map(|k| 0.5 * (demand[k] + demand[k + 1]) * (times[k + 1] - times[k])).sum::<f64>()
            + demand[4] * 300.0;
    let rectangles: f64 =
        (0..4).map(|k| demand[k] * (times[k + 1] - times[k])).sum::<f64>() + demand[4] * 300.0;
    for (cfg, want) in [(lin, trapezoid), (base, rectangles)] {
        let mut sim = Simulator::new(&net, cfg).unwrap();
        sim.init_steady(80.0, &demand[..1]).unwrap();
        let mut delivered = 0.0;
        for k in 0..5 {
            let dur = if k < 4 { times[k + 1] - times[k] } else { 300.0 };
            let out = if cfg.input_interpolation == InputInterpolation::Linear && k < 4 {
                sim.step_linear_for(80.0, &demand[k..k + 1], 80.0, &demand[k + 1..k + 2], dur)
            } else {
                sim.step_for(80.0, &demand[k..k + 1], dur)
            }
            .unwrap();
            assert!(out.mean_unmet_kw <= 1e-9 * out.mean_load_kw, "{}", out.mean_unmet_kw);
            delivered += out.mean_load_kw * dur;
        }
        assert!((delivered - want).abs() <= 1e-9 * want, "{delivered} vs {want}");
        let ds = simulate_table(&net, cfg, &times, &t0s, &demand).unwrap();
        assert!((ds.demand_kwh * 3600.0 - want).abs() <= 1e-9 * want);
        assert!(ds.unmet_kwh <= 1e-9 * ds.demand_kwh);
    }
    assert!((trapezoid - rectangles).abs() > 1e4);
}

/// The time stamp convention: the row at `time_s = t` holds the inputs applied from t to the
/// next row's time and the plant outputs at the end of that interval. A supply temperature
/// step in row m leaves row m - 1 untouched (the steady state of the first row) and shows
/// in row m, whose outputs are the simulator's after m + 1 samples. The MPRBS data set has
/// the same layout with `time_s = k tau_s`. Shifting a row by one sample fails both.
#[test]
fn a_row_holds_its_inputs_and_the_outputs_at_the_end_of_its_interval() {
    let net = aroma();
    let cfg = SimConfig::default();
    let m = 3;
    let times: Vec<f64> = (0..6).map(|k| 1000.0 + 300.0 * k as f64).collect();
    let t0s: Vec<f64> = (0..6).map(|k| if k < m { 70.0 } else { 85.0 }).collect();
    let demand: Vec<f64> = (0..6).flat_map(|_| DESIGN).collect();
    let ds = simulate_table(&net, cfg, &times, &t0s, &demand).unwrap();
    let mut sim = Simulator::new(&net, cfg).unwrap();
    let steady = sim.init_steady(70.0, &DESIGN).unwrap().clone();
    let y = |out: &Outputs| {
        let mut v = vec![out.t0r_c, out.q0_kg_s, out.p0_kw, out.p_loss_kw];
        for i in 0..5 {
            v.extend([out.ts_c[i], out.tc_c[i], out.qc_kg_s[i]]);
        }
        v
    };
    for k in 0..6 {
        let out = sim.step(t0s[k], &DESIGN).unwrap();
        assert_eq!(ds.row(k)[0], times[k]);
        assert_eq!(ds.row(k)[1], t0s[k]);
        assert_eq!(ds.row(k)[7..], y(out)[..], "row {k}");
        if k < m {
            // Before the step: the steady state, to the last bit of the mixing round-off.
            for (a, b) in ds.row(k)[7..].iter().zip(y(&steady)) {
                assert!((a - b).abs() <= 1e-9 * b.abs().max(1.0), "row {k}: {a} vs {b}");
            }
        }
    }
    // The station power of row m is already that of the new supply temperature.
    let p0 = ds.column_index("P0").unwrap();
    assert!(ds.row(m)[p0] > ds.row(m - 1)[p0] + 100.0, "the step shows in row m");
    // MPRBS: row k = sample warmup + k, time_s = k tau_s.
    let mcfg = MprbsConfig { warmup_samples: 3, ..workload::bench_mprbs_config() };
    let data = generate_mprbs(&net, &mcfg, 8, 2).unwrap();
    let design: Vec<f64> = net.loads().map(|(_, s)| s.design_power_kw).collect();
    let mut generator = MprbsGenerator::new(&mcfg, &design, 2).unwrap();
    let mut d = vec![0.0; 5];
    let mut sim = Simulator::new(&net, mcfg.sim).unwrap();
    let first = generator.next_sample(&mut d);
    sim.init_steady(first, &d).unwrap();
    let mut t = first;
    for k in 0..3 + 8 {
        if k > 0 {
            t = generator.next_sample(&mut d);
        }
        let out = sim.step(t, &d).unwrap();
        if k >= 3 {
            let row = data.row(k - 3);
            assert_eq!(row[0], (k - 3) as f64 * mcfg.sim.tau_s);
            assert_eq!((row[1], &row[2..7]), (t, &d[..]));
            assert_eq!(row[7..], y(out)[..], "row {}", k - 3);
        }
    }
}

mod fidelity;
mod ground;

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

/// Given demands replace the drawn ones and wrap past their end, T0s stays the MPRBS sequence
/// of the seed bit for bit, and bad series are refused.
#[test]
fn given_demands_replace_the_drawn_ones() {
    let net = loop2();
    let cfg = MprbsConfig { warmup_samples: 2, ..workload::bench_mprbs_config() };
    let drawn = generate_mprbs(&net, &cfg, 12, 5).unwrap();
    // two loads (ids 2, 3), five samples
    let series = [10.0, 20.0, 11.0, 21.0, 12.0, 22.0, 13.0, 23.0, 14.0, 24.0];
    let given =
        generate_mprbs_with_demand(&net, &cfg, 12, 5, OutputSelection::Standard, &series).unwrap();
    assert_eq!(given.columns, drawn.columns);
    let col = |ds: &crate::Dataset, name: &str| -> Vec<f64> {
        ds.column(ds.column_index(name).unwrap()).collect()
    };
    assert_eq!(col(&given, "T0s"), col(&drawn, "T0s"), "the same T0s sequence");
    let p2 = col(&given, "P_2");
    let p3 = col(&given, "P_3");
    for r in 0..12 {
        assert_eq!(p2[r], series[2 * (r % 5)], "row {r}");
        assert_eq!(p3[r], series[2 * (r % 5) + 1], "row {r}");
    }
    assert_ne!(col(&given, "P_2"), col(&drawn, "P_2"));
    let sel = OutputSelection::Standard;
    assert!(matches!(
        generate_mprbs_with_demand(&net, &cfg, 12, 5, sel, &series[..3]),
        Err(SimError::DemandCount { .. })
    ));
    assert!(matches!(
        generate_mprbs_with_demand(&net, &cfg, 12, 5, sel, &[1.0, f64::NAN]),
        Err(SimError::InvalidDemand { .. })
    ));
}
