//! `cargo xtask simulate`: the plant driven by an input CSV (`docs/formats.md` §3, §4).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use dhs_sim::{MprbsConfig, SimConfig, simulate_table_with};
use serde::Deserialize;

use crate::csvio;

/// Options of `cargo xtask simulate`.
#[derive(clap::Args)]
pub struct SimulateArgs {
    /// Network description (TOML, `docs/formats.md` §2).
    #[arg(long)]
    network: PathBuf,
    /// Input CSV: `time_s, T0s, P_<id>` for every load (`docs/formats.md` §4). Row k is applied
    /// from its time to the next row's (held, or ramped to the next row with `[sim]
    /// input_interpolation = "linear"`); the plant starts in the steady state of the first row.
    #[arg(long)]
    inputs: PathBuf,
    /// Output CSV: row k has row k's time and inputs, then `T0r, q0, P0, P_loss, Ts_<id>,
    /// Tc_<id>, qc_<id>` at the end of the row's interval (more with `--outputs full`).
    #[arg(long)]
    out: PathBuf,
    /// Output columns: `standard` or `full` (adds pump head, load pressures, delivered and
    /// unmet heat, pipe losses, junction temperatures; `docs/formats.md` §4).
    #[arg(long, value_enum, default_value_t = csvio::OutputsArg::Standard)]
    outputs: csvio::OutputsArg,
    /// TOML file whose `[sim]` table sets the simulator parameters (e.g. an MPRBS config);
    /// default: the simulator defaults.
    #[arg(long)]
    config: Option<PathBuf>,
}

/// Only the `[sim]` table of a config file; other tables are allowed and ignored here.
#[derive(Deserialize)]
struct SimTable {
    #[serde(default)]
    sim: SimConfig,
}

pub(crate) fn read_sim_config(path: &Path) -> anyhow::Result<SimConfig> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    // A full MPRBS config is validated strictly; any other file only for its [sim] table.
    if let Ok(cfg) = toml::from_str::<MprbsConfig>(&text) {
        return Ok(cfg.sim);
    }
    let table: SimTable = csvio::parse_toml(path, &text)?;
    table.sim.validate().with_context(|| format!("{}: [sim]", path.display()))?;
    Ok(table.sim)
}

/// Runs `cargo xtask simulate`.
pub fn run(args: SimulateArgs) -> anyhow::Result<()> {
    let mut inputs = vec![args.network.as_path(), args.inputs.as_path()];
    inputs.extend(args.config.as_deref());
    crate::fsutil::check_outputs(std::slice::from_ref(&args.out), &inputs)?;
    let network = csvio::read_network(&args.network)?;
    let config = match &args.config {
        Some(path) => read_sim_config(path)?,
        None => SimConfig::default(),
    };
    let text = std::fs::read_to_string(&args.inputs)
        .with_context(|| format!("{}", args.inputs.display()))?;
    let table = csvio::parse_inputs(&text, &network)
        .with_context(|| format!("{}", args.inputs.display()))?;
    let start = Instant::now();
    let ds = simulate_table_with(
        &network,
        config,
        args.outputs.selection(),
        &table.times_s,
        &table.t0s_c,
        &table.demand_kw,
    )
    .map_err(|e| match e {
        // The library counts data rows from 0, the CSV messages from 1.
        dhs_sim::SimError::Row { row, source } => {
            anyhow::anyhow!("{}: row {}: {source}", args.inputs.display(), row + 1)
        }
        // Sizes follow from the network and the simulator parameters.
        e @ dhs_sim::SimError::TooLarge { .. } => {
            let config = args.config.as_ref().map_or_else(
                || "the default [sim]".to_string(),
                |p| format!("[sim] of {}", p.display()),
            );
            anyhow::anyhow!("{} with {config}: {e}", args.network.display())
        }
        e => anyhow::anyhow!("{}: {e}", args.inputs.display()),
    })?;
    let wall = start.elapsed().as_secs_f64();
    csvio::check_dataset_finite(&ds, &args.out)?;
    csvio::write_atomic(&args.out, csvio::format_dataset(&ds).as_bytes())?;
    eprintln!(
        "simulated {} rows ({:.1} h) in {wall:.3} s: {} cells, {} internal steps, {} -> {}",
        ds.n_rows(),
        ds.simulated_s / 3600.0,
        ds.n_cells,
        ds.internal_steps,
        csvio::unmet_summary(&network, &ds),
        args.out.display()
    );
    Ok(())
}
