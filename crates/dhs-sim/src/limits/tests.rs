//! The size limits and input ranges: each refused before anything is allocated or run, with
//! the count it would need; values at the limits accepted.

use dhs_graph::{Fluid, Ground, Network, Node, Pipe};

use crate::{SimConfig, SimError, Simulator, generate_mprbs, simulate_table};

/// Station 0 -> load 1 through one pipe of `length_m`.
fn line(length_m: f64) -> Network {
    let nodes = vec![Node::station(0), Node::load(1, 100.0, 45.0)];
    let pipes = vec![Pipe::new(0, 1, length_m, 0.1)];
    Network::new("line", Fluid::default(), Ground::default(), nodes, pipes).unwrap()
}

#[track_caller]
fn too_large(r: Result<Simulator, SimError>, what: &str) {
    match r {
        Err(SimError::TooLarge { what: w, needed, limit, .. }) => {
            assert_eq!(w, what);
            assert!(needed > limit, "{needed} <= {limit}");
        }
        Err(e) => panic!("expected TooLarge {what}, got {e}"),
        Ok(_) => panic!("expected TooLarge {what}, got a simulator"),
    }
}

/// 100 km in 1 cm cells are 1e7 cells (above 5e6), refused before allocation; 1e-3 s steps
/// in a 300 s sample are 3e5 internal steps (above 1e5); 1 km in 1 cm cells with 0.01 s
/// steps are 1e5 cells x 3e4 steps = 3e9 cell updates (above 1e9). Each message says how
/// many would be needed.
#[test]
fn sizes_above_their_limits_are_refused_before_allocation() {
    let fine = SimConfig { cell_length_m: 0.01, ..SimConfig::default() };
    too_large(Simulator::new(&line(100_000.0), fine), "finite volumes");
    let tiny_step = SimConfig { internal_step_s: 1e-3, ..SimConfig::default() };
    too_large(Simulator::new(&line(100.0), tiny_step), "internal steps in one sample");
    let both = SimConfig { cell_length_m: 0.01, internal_step_s: 0.01, ..SimConfig::default() };
    too_large(Simulator::new(&line(1000.0), both), "cell updates in one sample");
    let msg = Simulator::new(&line(100_000.0), fine).err().unwrap().to_string();
    assert!(msg.starts_with("finite volumes: 1.0000e7 needed, the limit is 5.0000e6"), "{msg}");
    assert!(Simulator::new(&line(100_000.0), SimConfig::default()).is_ok());
}

/// A table row lasting 1e12 s would need 6.7e10 internal steps: refused at its row before
/// the run; a data set of 1e9 rows would need 2^28 values and more: refused before the
/// recorder allocates.
#[test]
fn table_and_data_set_sizes_are_bounded() {
    let net = line(100.0);
    let e = simulate_table(&net, SimConfig::default(), &[0.0, 1e12], &[75.0, 75.0], &[50.0, 50.0]);
    assert!(
        matches!(&e, Err(SimError::Row { row: 0, source }) if matches!(**source, SimError::TooLarge { .. })),
        "{e:?}"
    );
    let cfg = crate::MprbsConfig::aroma();
    let e = generate_mprbs(&net, &cfg, 1_000_000_000, 1).err().unwrap();
    assert!(matches!(e, SimError::TooLarge { .. }), "{e}");
}

/// Supply temperatures outside [0, 200] °C and demands outside [0, 1e7] kW are invalid
/// inputs; the bounds are valid.
#[test]
fn inputs_outside_their_physical_range_are_refused() {
    let net = line(100.0);
    let mut sim = Simulator::new(&net, SimConfig::default()).unwrap();
    for t in [-500.0, 1e300, 200.5, f64::NAN] {
        assert!(
            matches!(sim.init_steady(t, &[50.0]), Err(SimError::InvalidSupplyTemperature { .. })),
            "{t}"
        );
    }
    for p in [-1.0, 1e300, 1.1e7] {
        assert!(matches!(sim.step(75.0, &[p]), Err(SimError::InvalidDemand { .. })), "{p}");
    }
    assert!(sim.init_steady(75.0, &[0.0]).is_ok());
    assert!(sim.step(200.0, &[100.0]).is_ok());
}
