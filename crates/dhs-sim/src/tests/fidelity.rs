//! Tests of the optional plant physics against closed forms: the pipe wall's two-node step
//! response, its steady state, energy conservation with wall storage, the fixed-cooling
//! consumer's energy identity, the heat exchanger against an integration of its ODEs, and the
//! per-load minimum flow.

use dhs_graph::{Fluid, Ground, Network, Node, NodeId, Pipe, PipeWall, Substation};

use super::*;

fn one_pipe(pipe: Pipe, load: Node, wall: Option<PipeWall>) -> Network {
    Network::new(
        "one-pipe",
        Fluid::default(),
        Ground::default(),
        vec![Node::station(0), load],
        vec![pipe],
    )
    .unwrap()
    .with_pipe_wall(wall)
    .unwrap()
}

/// 2x2 matrix exponential by Sylvester's formula (distinct real eigenvalues).
fn expm2(a: [[f64; 2]; 2], t: f64) -> [[f64; 2]; 2] {
    let tr = a[0][0] + a[1][1];
    let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    let disc = (tr * tr / 4.0 - det).sqrt();
    let (l1, l2) = (tr / 2.0 + disc, tr / 2.0 - disc);
    let (e1, e2) = ((l1 * t).exp(), (l2 * t).exp());
    let mut m = [[0.0; 2]; 2];
    for i in 0..2 {
        for j in 0..2 {
            let id = if i == j { 1.0 } else { 0.0 };
            m[i][j] = (e1 * (a[i][j] - l2 * id) - e2 * (a[i][j] - l1 * id)) / (l1 - l2);
        }
    }
    m
}

/// One cell of water (capacity C) between an inflow b = c_w q at T_in and its steel wall
/// (capacity C_w, film conductance H), the wall losing to the ground through G_w:
/// `C T' = b (T_in - T) - H (T - W)`, `C_w W' = H (T - W) - G_w (W - T_g)`. After a step of
/// T_in the state relaxes as `x(t) = x_ss + exp(A t) (x(0) - x_ss)`. The simulator's
/// backward-Euler solution of one 10 m cell must converge to it at first order in the
/// internal step, and differ clearly from the wall-less pipe.
#[test]
fn wall_step_response_matches_the_two_node_closed_form() {
    let (length, d, u, q) = (10.0, 0.0825, 0.5, 0.5);
    let pipe = {
        let mut p = Pipe::new(0, 1, length, d);
        p.u_w_m2k = u;
        p
    };
    let wall = PipeWall::default();
    let rc = Substation::ReturnControl { setpoint_c: 45.0 };
    let net = one_pipe(pipe, load_with(1, 100.0, q, rc), Some(wall));
    let fluid = Fluid::default();
    let c_w = fluid.specific_heat_j_kgk;
    let tg = Ground::default().temperature_c;
    // The closed form's coefficients, from the pipe's data.
    let s = pipe.wall_thickness_or_default_m();
    let cap = fluid.density_kg_m3 * c_w * pipe.area_m2() * length;
    let cap_w =
        wall.density_kg_m3 * wall.specific_heat_j_kgk * std::f64::consts::PI * s * (d + s) * length;
    let h = wall.film_coefficient_w_m2k * std::f64::consts::PI * d * length;
    let g = u * std::f64::consts::PI * d * length;
    let g_w = 1.0 / (1.0 / g - 1.0 / h);
    let b = c_w * q;
    let a = [[-(b + h) / cap, h / cap], [h / cap_w, -(h + g_w) / cap_w]];
    let (t_old, t_new) = (70.0, 80.0);
    let steady = |t_in: f64| {
        // b (T_in - T) = H (T - W) = G_w (W - T_g): the series conductance G carries the flux.
        let t = (b * t_in + g * tg) / (b + g);
        [t, (h * t + g_w * tg) / (h + g_w)]
    };
    let (x0, xs) = (steady(t_old), steady(t_new));
    let exact = |t: f64| {
        let e = expm2(a, t);
        let dx = [x0[0] - xs[0], x0[1] - xs[1]];
        xs[0] + e[0][0] * dx[0] + e[0][1] * dx[1]
    };
    let times = [20.0, 60.0, 120.0, 240.0];
    let run = |step: f64, net: &Network| -> Vec<f64> {
        let cfg = SimConfig {
            min_flow_fraction: 1.0,
            cell_length_m: length,
            internal_step_s: step,
            ..SimConfig::default()
        };
        let mut sim = Simulator::new(net, cfg).unwrap();
        let out = sim.init_steady(t_old, &[50.0]).unwrap();
        assert!((out.ts_c[0] - x0[0]).abs() < 1e-9, "steady {} vs {}", out.ts_c[0], x0[0]);
        if let Some(w) = sim.wall_temperatures().0.first() {
            assert!((w - x0[1]).abs() < 1e-9);
        }
        let mut last = 0.0;
        times
            .iter()
            .map(|&t| {
                let ts = sim.step_for(t_new, &[50.0], t - last).unwrap().ts_c[0];
                last = t;
                ts
            })
            .collect()
    };
    let err = |step: f64| -> f64 {
        run(step, &net).iter().zip(times).map(|(ts, t)| (ts - exact(t)).abs()).fold(0.0, f64::max)
    };
    let (e1, e2) = (err(1.0), err(0.5));
    assert!(e1 < 0.05, "error {e1} K at dt = 1 s");
    let order = (e1 / e2).log2();
    assert!((0.8..1.3).contains(&order), "order {order} ({e1}, {e2})");
    // Without the wall the water alone responds measurably faster.
    let bare = run(0.5, &one_pipe(pipe, load_with(1, 100.0, q, rc), None));
    let gap = (bare[0] - exact(times[0])).abs();
    assert!(gap > 20.0 * e2, "wall effect {gap} K vs error {e2} K");
}

/// At steady state the wall only passes the heat on: film and wall-to-ground conductances in
/// series give back the pipe's overall U, so the steady profile is the wall-less one.
#[test]
fn wall_steady_state_is_the_series_resistance_profile() {
    let net = dhs_graph::aroma();
    let walled = net.clone().with_pipe_wall(Some(PipeWall::default())).unwrap();
    let demand = [80.0, 120.0, 100.0, 250.0, 200.0];
    let mut a = Simulator::new(&net, SimConfig::default()).unwrap();
    let mut b = Simulator::new(&walled, SimConfig::default()).unwrap();
    let oa = a.init_steady(78.0, &demand).unwrap().clone();
    let ob = b.init_steady(78.0, &demand).unwrap().clone();
    for (x, y) in oa.ts_c.iter().chain(&oa.tc_c).zip(ob.ts_c.iter().chain(&ob.tc_c)) {
        assert!((x - y).abs() < 1e-9, "{x} vs {y}");
    }
    assert!((oa.p_loss_kw - ob.p_loss_kw).abs() < 1e-9 * oa.p_loss_kw);
    // The walls sit between the water and the ground.
    let (cells, _) = b.cell_temperatures();
    let (walls, _) = b.wall_temperatures();
    let tg = b.ground_temperature_c();
    for (t, w) in cells.iter().zip(walls) {
        assert!(*w <= *t + 1e-12 && *w >= tg, "wall {w} outside [{tg}, {t}]");
    }
}

/// With walls the station's energy still balances exactly: P0 = deliveries + ground loss +
/// change of the heat stored in water and steel, over an MPRBS run; wall temperatures obey the
/// maximum principle too.
#[test]
fn walls_conserve_energy_over_an_mprbs_run() {
    let net = dhs_graph::aroma().with_pipe_wall(Some(PipeWall::default())).unwrap();
    let ds = super::check_energy_and_mass(&net, 400, 3);
    assert_eq!(ds.n_rows(), 400);
    let cfg = workload::bench_mprbs_config();
    let mut sim = Simulator::new(&net, cfg.sim).unwrap();
    let design: Vec<f64> = net.loads().map(|(_, s)| s.design_power_kw).collect();
    let mut generator = MprbsGenerator::new(&cfg, &design, 3).unwrap();
    let mut demand = vec![0.0; design.len()];
    let t0s = generator.next_sample(&mut demand);
    sim.init_steady(t0s, &demand).unwrap();
    let tg = sim.ground_temperature_c();
    let (mut hot, mut cold) = (t0s, tg);
    for _ in 0..200 {
        let t0s = generator.next_sample(&mut demand);
        hot = hot.max(t0s);
        let out = sim.step(t0s, &demand).unwrap();
        cold = out.tc_c.iter().copied().fold(cold, f64::min);
        let (s, r) = sim.wall_temperatures();
        for &w in s.iter().chain(r) {
            assert!(w <= hot + 1e-9 && w >= cold - 1e-9, "wall {w} outside [{cold}, {hot}]");
        }
    }
}

fn fixed_dt_network(delta_t: f64) -> Network {
    let toml = format!(
        r#"
        name = "fixed-dt"
        [[node]]
        id = 0
        kind = "station"
        [[node]]
        id = 1
        kind = "junction"
        [[node]]
        id = 2
        kind = "load"
        design_power_kw = 200.0
        substation = "fixed_delta_t"
        delta_t_k = {delta_t}
        max_flow_kg_s = 3.0
        [[node]]
        id = 3
        kind = "load"
        design_power_kw = 100.0
        substation = "fixed_delta_t"
        delta_t_k = {delta_t}
        max_flow_kg_s = 3.0
        min_flow_kg_s = 0.05
        [[pipe]]
        from = 0
        to = 1
        length_m = 400.0
        diameter_m = 0.1
        [[pipe]]
        from = 1
        to = 2
        length_m = 150.0
        diameter_m = 0.08
        [[pipe]]
        from = 1
        to = 3
        length_m = 200.0
        diameter_m = 0.065
        "#
    );
    Network::from_toml_str(&toml).unwrap()
}

/// The fixed-cooling consumer: flow P / (c_w dT) without lag, outlet T_s - dT, delivered heat
/// equal to the demand, in every sample of a varying run; below the minimum flow the bypass
/// mixes in and the outlet rises to T_s - P / (c_w q_min); energy balances at the station.
#[test]
fn fixed_delta_t_consumer_meets_its_energy_identity() {
    let net = fixed_dt_network(25.0);
    let c_w = net.fluid().specific_heat_j_kgk;
    let mut sim = Simulator::new(&net, SimConfig::default()).unwrap();
    assert_eq!(sim.load_flow_limits(1), (0.05, 3.0));
    let e0 = sim.init_steady(75.0, &[150.0, 60.0]).unwrap().stored_heat_kj;
    let (mut balance, mut station) = (0.0, 0.0);
    let mut e1 = e0;
    for k in 0..60 {
        let t0s = 70.0 + 10.0 * ((k as f64) * 0.3).sin();
        let demand =
            [150.0 + 40.0 * ((k as f64) * 0.2).cos(), 60.0 + 30.0 * ((k as f64) * 0.5).sin()];
        let out = sim.step(t0s, &demand).unwrap();
        for (i, &p) in demand.iter().enumerate() {
            let q = p * 1e3 / (c_w * 25.0);
            assert!((out.qc_kg_s[i] - q).abs() < 1e-12 * q, "flow {} vs {q}", out.qc_kg_s[i]);
            assert!((out.tc_c[i] - (out.ts_c[i] - 25.0)).abs() < 1e-9);
            assert!((out.delivered_kw[i] - p).abs() < 1e-9 * p);
            assert!(out.unmet_kw[i] < 1e-9);
        }
        // No lag: the demand is met from the sample's first internal step on.
        let total: f64 = demand.iter().sum();
        assert!((out.mean_load_kw - total).abs() < 1e-9 * total, "{}", out.mean_load_kw);
        station += out.mean_p0_kw * 300.0;
        balance += (out.mean_p0_kw - out.mean_load_kw - out.mean_p_loss_kw) * 300.0;
        e1 = out.stored_heat_kj;
    }
    let err = (balance - (e1 - e0)).abs();
    assert!(err <= 1e-8 * station, "energy error {err} kJ of {station} kJ");
    // 2 kW need 0.019 kg/s at 25 K, below load 3's 0.05 kg/s bypass.
    let out = sim.step(75.0, &[150.0, 2.0]).unwrap();
    assert!((out.qc_kg_s[1] - 0.05).abs() < 1e-15);
    assert!((out.tc_c[1] - (out.ts_c[1] - 2e3 / (c_w * 0.05))).abs() < 1e-9);
    assert!((out.delivered_kw[1] - 2.0).abs() < 1e-9);
    // 400 kW would need 3.8 kg/s: the valve holds 3 kg/s, the outlet stays at T_s - dT and
    // the rest is unmet.
    let out = sim.step(75.0, &[400.0, 60.0]).unwrap();
    assert!((out.qc_kg_s[0] - 3.0).abs() < 1e-12);
    assert!((out.delivered_kw[0] - c_w * 3.0 * 25.0 * 1e-3).abs() < 1e-9);
    assert!((out.unmet_kw[0] - (400.0 - c_w * 3.0 * 25.0 * 1e-3)).abs() < 1e-9);
}

/// Counter-flow exchanger integrated along its length: primary (capacity C_p) entering at
/// x = 0 at `t_in`, secondary (C_s) entering at x = 1 at `t_sr`, `C_p T_p' = -UA (T_p - T_s)`,
/// `C_s T_s' = -UA (T_p - T_s)` (both in x, the secondary flowing towards x = 0). Shooting on
/// the secondary outlet with RK4 (2000 steps) and secant iterations. Returns the heat (W).
fn counterflow_by_integration(ua: f64, c_p: f64, c_s: f64, t_in: f64, t_sr: f64) -> f64 {
    let shoot = |t_s0: f64| {
        let f = |tp: f64, ts: f64| {
            let flux = ua * (tp - ts);
            (-flux / c_p, -flux / c_s)
        };
        let n = 2000;
        let hstep = 1.0 / n as f64;
        let (mut tp, mut ts) = (t_in, t_s0);
        for _ in 0..n {
            let (a1, b1) = f(tp, ts);
            let (a2, b2) = f(tp + 0.5 * hstep * a1, ts + 0.5 * hstep * b1);
            let (a3, b3) = f(tp + 0.5 * hstep * a2, ts + 0.5 * hstep * b2);
            let (a4, b4) = f(tp + hstep * a3, ts + hstep * b3);
            tp += hstep / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
            ts += hstep / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4);
        }
        (tp, ts - t_sr)
    };
    let (mut x0, mut x1) = (t_sr, t_in);
    let (mut f0, mut f1) = (shoot(x0).1, shoot(x1).1);
    for _ in 0..60 {
        if f1.abs() < 1e-12 {
            break;
        }
        let x2 = x1 - f1 * (x1 - x0) / (f1 - f0);
        (x0, f0) = (x1, f1);
        x1 = x2;
        f1 = shoot(x1).1;
    }
    c_p * (t_in - shoot(x1).0)
}

/// The heat-exchanger substation at steady state: its primary flow is the one at which the
/// integrated counter-flow exchanger passes exactly the demand, and its outlet is that
/// exchanger's primary outlet; with the valve too small it passes what the integration gives
/// at the valve limit and reports the rest as unmet. The UA of a sized exchanger passes the
/// design power at the design flow.
#[test]
fn heat_exchanger_matches_the_integrated_counterflow_exchanger() {
    let (ts_sec, tr_sec, ua_kw) = (60.0, 40.0, 12.0);
    let hx = Substation::HeatExchanger {
        secondary_supply_c: ts_sec,
        secondary_return_c: tr_sec,
        ua_kw_k: Some(ua_kw),
    };
    let pipe = Pipe::new(0, 1, 100.0, 0.08);
    let fluid = Fluid::default();
    let c_w = fluid.specific_heat_j_kgk;
    for (q_max, demand, saturated) in [(4.0, 120.0, false), (4.0, 40.0, false), (0.6, 150.0, true)]
    {
        let net = one_pipe(pipe, load_with(1, 150.0, q_max, hx), None);
        let mut sim = Simulator::new(&net, SimConfig::default()).unwrap();
        let out = sim.init_steady(78.0, &[demand]).unwrap();
        let (ts, q) = (out.ts_c[0], out.qc_kg_s[0]);
        let c_s = demand * 1e3 / (ts_sec - tr_sec);
        let heat = counterflow_by_integration(ua_kw * 1e3, c_w * q, c_s, ts, tr_sec);
        if saturated {
            assert!((q - q_max).abs() < 1e-12);
            assert!(
                (out.delivered_kw[0] - heat * 1e-3).abs() < 1e-6 * demand,
                "{} vs {}",
                out.delivered_kw[0],
                heat * 1e-3
            );
            assert!(out.unmet_kw[0] > 1.0);
        } else {
            assert!(q < q_max);
            assert!(
                (heat * 1e-3 - demand).abs() < 1e-6 * demand,
                "integrated {} kW vs demand {demand}",
                heat * 1e-3
            );
            assert!((out.delivered_kw[0] - demand).abs() < 1e-9 * demand);
        }
        let tc = ts - heat / (c_w * q);
        assert!((out.tc_c[0] - tc).abs() < 1e-5, "outlet {} vs {tc}", out.tc_c[0]);
    }
    // Sized at the design point: 150 kW at 150 kW / (c_w 30 K) entering at 40 + 5 + 30 C.
    let sized = Substation::HeatExchanger {
        secondary_supply_c: ts_sec,
        secondary_return_c: tr_sec,
        ua_kw_k: None,
    };
    let net = one_pipe(pipe, load_with(1, 150.0, 4.0, sized), None);
    let sim = Simulator::new(&net, SimConfig::default()).unwrap();
    let ua_w_k = sim.exchanger_ua_kw_k(0).unwrap() * 1e3;
    let q_design = 150e3 / (c_w * 30.0);
    let heat = counterflow_by_integration(ua_w_k, c_w * q_design, 150e3 / 20.0, 75.0, tr_sec);
    assert!((heat - 150e3).abs() < 1e-6 * 150e3, "sized exchanger passes {heat} W");
}

/// A per-load minimum flow replaces the global fraction: at zero demand that load keeps its
/// bypass flow, the others the default fraction of their valve limit.
#[test]
fn per_load_minimum_flow_is_the_bypass_flow() {
    let net = fixed_dt_network(30.0);
    let mut sim = Simulator::new(&net, SimConfig::default()).unwrap();
    let out = sim.init_steady(75.0, &[0.0, 0.0]).unwrap();
    assert!((out.qc_kg_s[0] - 0.02 * 3.0).abs() < 1e-15);
    assert!((out.qc_kg_s[1] - 0.05).abs() < 1e-15);
    assert_eq!(out.tc_c[1], out.ts_c[1]);
    // A minimum above the valve limit that the simulator derives is an error naming the load.
    let text = r#"
        name = "bad-min"
        [[node]]
        id = 0
        kind = "station"
        [[node]]
        id = 1
        kind = "load"
        design_power_kw = 10.0
        return_setpoint_c = 45.0
        min_flow_kg_s = 5.0
        [[pipe]]
        from = 0
        to = 1
        length_m = 50.0
        diameter_m = 0.05
    "#;
    let net = Network::from_toml_str(text).unwrap();
    let err = Simulator::new(&net, SimConfig::default()).unwrap_err();
    assert!(matches!(err, SimError::InvalidLoad { load: NodeId(1), .. }), "{err}");
}
