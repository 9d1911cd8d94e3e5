//! The library path end to end: read the AROMA network, simulate a short MPRBS identification
//! data set on the plant, identify a small PI-GRU, and run six hours of the paper's control day
//! with the economic NMPC on the plant, beside the rule-based policy.
//!
//!     cargo run --release -p dhs-control --example quickstart

// An example reads the repository's configs: the file I/O the library crates themselves never do.
#![allow(clippy::disallowed_methods, clippy::print_stdout)]

use dhs_control::{ControlModel, DayProfile, Policy, Scenario, run_day};
use pi_rnn::{HiddenSizes, IdentifyConfig, ModelConfig, ModelKind, SplitConfig, Table};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let read =
        |p: &str| std::fs::read_to_string(format!("{}/../../{p}", env!("CARGO_MANIFEST_DIR")));
    let network = dhs_graph::Network::from_toml_str(&read("configs/aroma.toml")?)?;
    // Two weeks of MPRBS data (seed 1), moved into a table without copying.
    let data = dhs_sim::generate_mprbs(&network, &dhs_sim::MprbsConfig::aroma(), 4032, 1)?;
    let table = Table::new(data.columns, data.values)?;
    // The 30-state PI-GRU of `configs/train/pi_gru_30.toml`, 300 epochs, split 70/15/15.
    let model = ModelConfig {
        kind: ModelKind::PiGru,
        hidden: HiddenSizes::List(vec![4, 4, 4, 5, 6, 7]),
        layers: None,
        total_power_input: true,
        clusters: None,
        substation_hidden: None,
    };
    let train = rnn_core::TrainConfig { epochs: 300, batch_size: 4, ..Default::default() };
    let cfg = IdentifyConfig { model, split: SplitConfig::default(), train };
    let id = pi_rnn::identify(&network, &table, &cfg, 1, &mut |_| {})?;
    println!("PI-GRU: test FIT {:.1} %, best epoch {}", id.test.fit_mean, id.report.best_epoch);
    // Six hours of the control day from midnight, after a day of rule-based operation.
    let mut sc = Scenario::from_toml_str(&read("configs/control/aroma_day.toml")?)?;
    sc.steps = 72;
    let day = DayProfile::from_csv_for_network(
        &read("configs/control/day.csv")?,
        &network,
        sc.steps_per_hour(),
    )?;
    let nmpc_model = ControlModel::from_identified(&id)?;
    for policy in [Policy::Nmpc(&nmpc_model), Policy::Rule] {
        let m = run_day(&network, &sc, &day, policy, &mut |_, _| {})?.metrics;
        println!(
            "{:>4}: cost {:.2} EUR (corrected for storage {:.2} EUR), violation {:.3} K h",
            policy.name(),
            m.cost_eur,
            m.cost_corrected_eur,
            m.violation_kh
        );
    }
    Ok(())
}
