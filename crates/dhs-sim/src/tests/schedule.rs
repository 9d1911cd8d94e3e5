//! Inputs and outputs over time: the MPRBS, the interpolation of the input rows (hold and
//! linear ramps, the trapezoid integral), which instant a row's outputs describe, given demands,
//! the full output columns, a table simulation reproducing generated data, and the errors.

use super::*;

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
