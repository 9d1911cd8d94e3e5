//! Tests of the simulator against physics, with the networks and checks they share (energy and
//! mass balance, the discrete maximum principle, the stagnant-cell law) and the property test
//! of both on generated networks. By subject: `tests/thermal.rs`, `tests/hydraulics.rs`,
//! `tests/schedule.rs` (inputs and outputs over time), `tests/ground.rs`, `tests/fidelity.rs`.

use dhs_graph::{Fluid, Ground, LoadSpec, Network, Node, NodeId, NodeKind, Pipe, Substation};
use proptest::prelude::*;

use super::*;

mod fidelity;
mod ground;
mod hydraulics;
mod schedule;
mod thermal;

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
