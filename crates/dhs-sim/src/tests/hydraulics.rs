//! Hydraulics: loop equations in every flow regime, flow reversals (declared and undeclared),
//! valve saturation, per-pipe losses and pressures, a generated meshed network.

use super::*;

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

/// A generated 100-load meshed network: every loop solve converges, the mass and energy
/// balances hold and the maximum principle holds.
#[test]
fn generated_meshed_network_balances() {
    let net = workload::generated_network(100, 3);
    let sim = Simulator::new(&net, SimConfig::default()).unwrap();
    assert!(sim.n_loops() >= 3);
    check_energy_and_mass(&net, 40, 2);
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
