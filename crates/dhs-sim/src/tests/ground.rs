//! A ground temperature that changes between samples (a season's): stagnant water relaxes
//! towards the new value by the discrete law of the old one, the energy balance closes
//! across the change, a snapshot carries it, and values outside the range are refused.

use super::*;

#[test]
fn stagnant_water_relaxes_towards_the_new_ground_temperature() {
    let net = aroma();
    let cfg = SimConfig { min_flow_fraction: 0.0, ..SimConfig::default() };
    let mut sim = Simulator::new(&net, cfg).unwrap();
    sim.init_steady(80.0, &DESIGN).unwrap();
    let zero = [0.0; 5];
    for _ in 0..288 {
        sim.step(80.0, &zero).unwrap();
    }
    let t_g = 3.5;
    sim.set_ground_temperature_c(t_g).unwrap();
    assert_eq!(sim.ground_temperature_c(), t_g);
    let before = sim.cell_temperatures().1.to_vec();
    for _ in 0..144 {
        sim.step(80.0, &zero).unwrap();
    }
    // Return pipe 6, middle cell, 144 samples: the discrete law towards the new ground.
    let (k, _, expected) = stagnant_return_cell(&net, 144, &before, t_g);
    let after = sim.cell_temperatures().1[k];
    assert!((after - expected).abs() <= 1e-9, "{after} vs {expected}");
}

/// Heat in = delivered + ground loss + Δstored over samples with the ground changed every
/// hour, with and without pipe walls.
#[test]
fn the_energy_balance_closes_across_ground_changes() {
    // AROMA with steel pipe walls (the `[pipe_wall]` defaults).
    let with_walls = {
        let text = dhs_graph::AROMA_TOML.replacen("[ground]", "[pipe_wall]\n\n[ground]", 1);
        Network::from_toml_str(&text).unwrap()
    };
    assert!(with_walls.pipe_wall().is_some(), "the network has walls");
    for net in [aroma(), with_walls] {
        let mut sim = Simulator::new(&net, SimConfig::default()).unwrap();
        sim.init_steady(75.0, &DESIGN).unwrap();
        let start = sim.outputs().stored_heat_kj;
        let (mut heat, mut out_kj) = (0.0, 0.0);
        for k in 0..72 {
            if k % 12 == 0 {
                sim.set_ground_temperature_c(10.0 - k as f64 / 6.0).unwrap();
            }
            let o = sim.step(70.0 + (k % 7) as f64, &DESIGN).unwrap();
            heat += o.mean_p0_kw * 300.0;
            out_kj += (o.mean_load_kw + o.mean_p_loss_kw) * 300.0;
        }
        let stored = sim.outputs().stored_heat_kj - start;
        let residual = heat - out_kj - stored;
        assert!(residual.abs() <= 1e-9 * heat, "{} : residual {residual} kJ of {heat}", net.name());
    }
}

#[test]
fn snapshots_carry_the_ground_temperature_and_bad_values_are_refused() {
    let net = aroma();
    let mut sim = Simulator::new(&net, SimConfig::default()).unwrap();
    sim.init_steady(75.0, &DESIGN).unwrap();
    sim.set_ground_temperature_c(2.0).unwrap();
    let snap = sim.snapshot();
    let first = sim.step(75.0, &DESIGN).unwrap().clone();
    let mut other = Simulator::new(&net, SimConfig::default()).unwrap();
    other.restore(&snap).unwrap();
    assert_eq!(other.ground_temperature_c(), 2.0);
    assert_eq!(other.step(75.0, &DESIGN).unwrap(), &first);
    for bad in [f64::NAN, -80.0, 70.0, f64::INFINITY] {
        let e = sim.set_ground_temperature_c(bad).unwrap_err();
        assert!(matches!(e, SimError::InvalidGroundTemperature { .. }), "{bad}: {e}");
        assert_eq!(sim.ground_temperature_c(), 2.0);
    }
}
