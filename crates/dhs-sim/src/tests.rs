//! Tests of the simulator against physics: analytic pipe solutions, conservation laws, loop
//! hydraulics, the discrete maximum principle, determinism.

use dhs_graph::{Fluid, Ground, LoadSpec, Network, Node, NodeId, NodeKind, Pipe, Substation};
use proptest::prelude::*;

use super::*;

fn aroma() -> Network {
    Network::from_toml_str(include_str!("../../../configs/aroma.toml")).unwrap()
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
    Node {
        id: NodeId(id),
        kind: NodeKind::Load(LoadSpec {
            design_power_kw: power,
            max_flow_kg_s: Some(max_flow),
            min_flow_kg_s: None,
            substation: Substation::ReturnControl { setpoint_c: 45.0 },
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
    let pipe = &net.pipes()[6];
    let g_over_c = 4.0 * pipe.u_w_m2k / (983.0 * 4186.0 * pipe.diameter_m);
    let factor = (1.0 + g_over_c * 15.0_f64).powi(-(288 * 20));
    let offset: usize = net.pipes()[..6].iter().map(|p| (p.length_m / 10.0).round() as usize).sum();
    let k = offset + 20;
    let after = sim.cell_temperatures().1[k];
    let expected = 10.0 + (before[k] - 10.0) * factor;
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
        let net = Network::new(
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
        ).unwrap();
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

#[test]
fn the_aroma_mprbs_preset_is_the_committed_config() {
    let file: crate::MprbsConfig =
        toml::from_str(include_str!("../../../configs/data/aroma_mprbs.toml")).unwrap();
    assert_eq!(crate::MprbsConfig::aroma(), file);
    crate::MprbsConfig::aroma().validate().unwrap();
}

mod fidelity;
