//! Tests of the input CSV validation and the output format.

use super::*;

fn aroma() -> Network {
    Network::from_toml_str(dhs_graph::AROMA_TOML).unwrap()
}

const HEADER: &str = "time_s,T0s,P_1,P_2,P_3,P_4,P_5";

#[track_caller]
fn check_err(text: &str, needle: &str) {
    let err = parse_inputs(text, &aroma()).unwrap_err();
    let msg = format!("{err:#}");
    assert!(msg.contains(needle), "`{msg}` does not contain `{needle}`");
}

#[test]
fn valid_inputs_parse_in_any_column_order() {
    let text = "T0s,time_s,P_5,P_4,P_3,P_2,P_1\n70,0,5,4,3,2,1\n75,300,50,40,30,20,10\n";
    let t = parse_inputs(text, &aroma()).unwrap();
    assert_eq!(t.times_s, [0.0, 300.0]);
    assert_eq!(t.t0s_c, [70.0, 75.0]);
    assert_eq!(&t.demand_kw[..5], &[1.0, 2.0, 3.0, 4.0, 5.0]);
}

#[test]
fn bad_inputs_name_the_row_or_column() {
    check_err(&format!("{HEADER}\n0,70,1,2,3,4,NaN\n"), "row 1: column `P_5`");
    check_err(
        &format!("{HEADER}\n0,70,1,2,3,4,5\n300,70,1,-2,3,4,5\n"),
        "row 2: column `P_2`: negative",
    );
    check_err(&format!("{HEADER}\n0,70,1,2,3,4,5\n0,70,1,2,3,4,5\n"), "row 2: column `time_s`");
    check_err("time_s,T0s,P_1,P_2,P_3,P_4\n0,70,1,2,3,4\n", "missing column `P_5`");
    check_err(&format!("{HEADER},P_9\n0,70,1,2,3,4,5,6\n"), "column `P_9`: unknown load");
    check_err(&format!("{HEADER},foo\n0,70,1,2,3,4,5,6\n"), "unknown column `foo`");
    check_err(&format!("{HEADER}\n0,70,1,2,3,4,x\n"), "row 1: column `P_5`: `x` is not a number");
    check_err(&format!("{HEADER}\n0,70,1,2,3,4\n"), "row 1");
    check_err(&format!("{HEADER}\n"), "no data rows");
}

#[test]
fn format_is_deterministic_with_fixed_decimals() {
    let ds = Dataset {
        columns: vec!["time_s".into(), "T0s".into()],
        values: vec![0.0, 70.123456, 300.0, -1e-9],
        reversed_fraction: vec![],
        declared_bidirectional: vec![],
        saturated_fraction: vec![],
        at_min_flow_fraction: vec![],
        unmet_kwh: 0.0,
        unmet_kwh_by_load: vec![],
        demand_kwh: 0.0,
        internal_steps: 0,
        n_cells: 0,
        simulated_s: 0.0,
        hydraulics_converged: true,
        pipe_flow_range_kg_s: vec![],
        pipe_max_dp_pa: vec![],
        pump_head_pa: [0.0, 0.0],
    };
    assert_eq!(format_dataset(&ds), "time_s,T0s\n0,70.1235\n300,0.0000\n");
}

#[test]
fn toml_errors_are_one_line_with_the_line_number() {
    let text = "warmup_samples = 1\nfoo = 1\n";
    let err = parse_toml::<dhs_sim::MprbsConfig>(Path::new("c.toml"), text).unwrap_err();
    let msg = err.to_string();
    assert!(
        !msg.contains('\n') && msg.starts_with("c.toml (line 2): unknown field `foo`"),
        "{msg}"
    );
}

/// The same seed gives a byte-identical CSV; another seed a different one.
#[test]
fn generated_csv_is_byte_identical_for_a_seed() {
    let net = aroma();
    let cfg = dhs_sim::MprbsConfig { warmup_samples: 5, ..dhs_sim::MprbsConfig::aroma() };
    let text = |seed| format_dataset(&dhs_sim::generate_mprbs(&net, &cfg, 40, seed).unwrap());
    assert_eq!(text(3), text(3));
    assert_ne!(text(3), text(4));
}

/// An atomic write leaves no temporary file behind and replaces the target in one step.
#[test]
fn atomic_write_replaces_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sub").join("out.csv");
    write_atomic(&path, b"a\n").unwrap();
    write_atomic(&path, b"b\n").unwrap();
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "b\n");
    let entries: Vec<_> = std::fs::read_dir(path.parent().unwrap()).unwrap().collect();
    assert_eq!(entries.len(), 1);
}

/// Runs `cargo xtask simulate` with `args` (after the subcommand): its options parsed as the
/// command line parses them.
fn simulate_cli(args: &[&str]) -> anyhow::Result<()> {
    #[derive(clap::Parser)]
    struct Simulate {
        #[command(flatten)]
        args: crate::simulate::SimulateArgs,
    }
    let cli = <Simulate as clap::Parser>::try_parse_from(["simulate"].iter().chain(args))?;
    crate::simulate::run(cli.args)
}

/// `simulate` writes the library's standard table by default, the same table as the first
/// columns of `--outputs full`, and reads `[sim] input_interpolation` from `--config`.
#[test]
fn simulate_outputs_standard_by_default_and_full_on_request() {
    let dir = tempfile::tempdir().unwrap();
    let path = |name: &str| dir.path().join(name).display().to_string();
    let tiny = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/tiny/network.toml");
    let net_text = &std::fs::read_to_string(tiny).unwrap();
    std::fs::write(path("net.toml"), net_text).unwrap();
    let inputs = "time_s,T0s,P_1,P_2\n0,75,60,90\n300,70,100,150\n600,80,20,150\n900,72,50,40\n";
    std::fs::write(path("in.csv"), inputs).unwrap();
    let (net_p, in_p) = (path("net.toml"), path("in.csv"));
    let base = ["--network", &net_p, "--inputs", &in_p, "--out"];
    let (std_p, full_p, lin_p) = (path("std.csv"), path("full.csv"), path("lin.csv"));
    simulate_cli(&[&base[..], &[&std_p]].concat()).unwrap();
    simulate_cli(&[&base[..], &[&full_p, "--outputs", "full"]].concat()).unwrap();
    let net = Network::from_toml_str(net_text).unwrap();
    let table = parse_inputs(inputs, &net).unwrap();
    let ds = dhs_sim::simulate_table(
        &net,
        dhs_sim::SimConfig::default(),
        &table.times_s,
        &table.t0s_c,
        &table.demand_kw,
    )
    .unwrap();
    let standard = std::fs::read_to_string(&std_p).unwrap();
    assert_eq!(standard, format_dataset(&ds));
    let full = std::fs::read_to_string(&full_p).unwrap();
    assert_eq!(full.lines().count(), standard.lines().count());
    for (f, s) in full.lines().zip(standard.lines()) {
        assert!(f.starts_with(&format!("{s},")), "{f} does not extend {s}");
    }
    assert!(full.lines().next().unwrap().ends_with(
        ",pump_head_pa,ps_1,dp_1,Pdel_1,Punmet_1,ps_2,dp_2,Pdel_2,Punmet_2,Ploss_pipe0,Ploss_pipe1"
    ));
    assert!(simulate_cli(&[&base[..], &[&full_p, "--outputs", "all"]].concat()).is_err());
    std::fs::write(path("lin.toml"), "[sim]\ninput_interpolation = \"linear\"\n").unwrap();
    let lin_cfg = path("lin.toml");
    simulate_cli(&[&base[..], &[&lin_p, "--config", &lin_cfg]].concat()).unwrap();
    let linear = std::fs::read_to_string(&lin_p).unwrap();
    assert_ne!(linear, standard);
    // Every row keeps its own inputs.
    let inputs_of = |text: &str, k: usize| -> Vec<String> {
        text.lines().nth(k + 1).unwrap().split(',').take(4).map(str::to_string).collect()
    };
    for k in 0..4 {
        assert_eq!(inputs_of(&linear, k), inputs_of(&standard, k));
    }
}

/// The unmet-heat summary of `simulate` names the total and the worst load.
#[test]
fn unmet_summary_names_the_worst_load() {
    let net = aroma();
    let mut ds = dhs_sim::simulate_table(
        &net,
        dhs_sim::SimConfig::default(),
        &[0.0],
        &[75.0],
        &[10.0, 10.0, 10.0, 10.0, 10.0],
    )
    .unwrap();
    assert_eq!(unmet_summary(&net, &ds), "no unmet heat");
    ds.unmet_kwh_by_load = vec![0.0, 2.0, 0.5, 0.0, 0.0];
    ds.unmet_kwh = 2.5;
    assert_eq!(unmet_summary(&net, &ds), "2.500 kWh unmet (worst: load 2, 2.000 kWh)");
}

/// The fixed-point writer of the data CSV agrees with `format!("{:.4}")` byte for byte: on
/// ties of every kind (k/32 and its neighbours, half-way cases to even and odd), signed zeros,
/// subnormals, the edges of the fast range, non-finite values and random values over many
/// magnitudes.
#[test]
fn fixed4_matches_core_fmt() {
    use rand::{Rng, SeedableRng};
    let check = |v: f64| {
        let mut fast = String::new();
        super::push_fixed4(&mut fast, v);
        assert_eq!(fast, format!("{v:.4}"), "{v:e} ({:#x})", v.to_bits());
    };
    let edge = (1u64 << 49) as f64;
    for v in [
        0.0,
        -0.0,
        5e-5,
        -5e-5,
        4.9999e-5,
        0.00005000000000000001,
        0.03125,
        0.09375,
        1.00005,
        0.00015,
        2.5e-5,
        f64::MIN_POSITIVE,
        -f64::MIN_POSITIVE,
        5e-324,
        1e-300,
        9.99995,
        99999.99995,
        edge,
        -edge,
        edge - 1.0,
        edge * 0.999,
        1e15,
        f64::MAX,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ] {
        check(v);
    }
    // Exact ties: (2j + 1) / 20000 is a tie when representable, i.e. odd multiples of 1/32.
    for j in 0..20_000u32 {
        let tie = f64::from(2 * j + 1) / 32.0;
        for v in [tie, -tie, tie.next_up(), tie.next_down()] {
            check(v);
        }
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    for _ in 0..200_000 {
        let exp = rng.random_range(-20..52);
        let v = rng.random_range(-1.0..1.0) * 2f64.powi(exp);
        check(v);
        check(f64::from_bits(rng.random::<u64>()));
    }
}
