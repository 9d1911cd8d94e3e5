//! `cargo xtask generate-data`: the MPRBS identification data set (`docs/formats.md` §3, §4), its
//! summary and a metadata JSON beside the CSV; with `--operation`, the operating-data
//! experiments of `operation.rs` (a history CSV).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use dhs_control::DayProfile;
use dhs_graph::Network;
use dhs_sim::{Dataset, MprbsConfig, generate_mprbs_with, generate_mprbs_with_demand};
use serde_json::json;

use crate::csvio;

mod operation;

/// Options of `cargo xtask generate-data`.
#[derive(clap::Args)]
pub struct GenerateDataArgs {
    /// Network description (TOML, `docs/formats.md` §2).
    #[arg(long)]
    network: PathBuf,
    /// Number of recorded samples (after the warm-up).
    #[arg(long, default_value_t = 15690)]
    samples: usize,
    /// Seed of the MPRBS sequences.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output CSV; `<stem>.meta.json` is written beside it.
    #[arg(long)]
    out: PathBuf,
    /// MPRBS experiment (TOML). Default: configs/data/aroma_mprbs.toml of the workspace.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output columns: `standard` (the identification data set) or `full` (`docs/formats.md`
    /// §4).
    #[arg(long, value_enum, default_value_t = csvio::OutputsArg::Standard)]
    outputs: csvio::OutputsArg,
    /// Demand profile (`docs/formats.md` §10, e.g. written by `cargo xtask demand`): the
    /// loads' demands follow it (each hour held, row k of the data set at sample k of the
    /// profile, wrapping past its end) instead of the MPRBS demand levels; T0s stays the
    /// MPRBS sequence of the seed.
    #[arg(long)]
    demand: Option<PathBuf>,
    /// Operating-data experiments (heating curve, mild excitation).
    #[command(flatten)]
    operation: operation::OperationArgs,
}

fn default_config() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/data/aroma_mprbs.toml")
}

/// Reads and validates an MPRBS experiment TOML; errors name the file.
pub fn read_mprbs_config(path: &Path) -> anyhow::Result<MprbsConfig> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    let cfg: MprbsConfig = csvio::parse_toml(path, &text)?;
    cfg.validate().with_context(|| format!("{}", path.display()))?;
    Ok(cfg)
}

/// The per-sample demands (kW, samples × loads) of a demand profile at sample time `tau_s`.
fn read_demand(path: &Path, network: &Network, tau_s: f64) -> anyhow::Result<Vec<f64>> {
    let per_hour = 3600.0 / tau_s;
    if per_hour.fract() != 0.0 || per_hour < 1.0 {
        bail!(
            "{}: an hourly demand profile needs a sample time that divides 3600 s, not {tau_s} s",
            path.display()
        );
    }
    let text = crate::fsutil::read_text(path)?;
    let profile = DayProfile::from_csv_for_network(&text, network, per_hour as usize)
        .with_context(|| format!("{}", path.display()))?;
    Ok((0..profile.len()).flat_map(|k| profile.demand(k).to_vec()).collect())
}

fn meta_path(out: &Path) -> PathBuf {
    let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    out.with_file_name(format!("{stem}.meta.json"))
}

/// Runs `cargo xtask generate-data`.
pub fn run(args: GenerateDataArgs) -> anyhow::Result<()> {
    if args.operation.operation.is_some() {
        return operation::run(
            &args.network,
            args.seed,
            &args.out,
            &meta_path(&args.out),
            &args.operation,
        );
    }
    let config_path = args.config.clone().unwrap_or_else(default_config);
    let mut inputs: Vec<&Path> = vec![&args.network, &config_path];
    if let Some(d) = &args.demand {
        inputs.push(d);
    }
    crate::fsutil::check_outputs(&[args.out.clone(), meta_path(&args.out)], &inputs)?;
    let max = dhs_sim::limits::MAX_SAMPLES;
    if !(2..=max).contains(&args.samples) {
        bail!(
            "--samples {}: must be in [2, {max}] (a data set needs two rows for its sample time)",
            args.samples
        );
    }
    let network = csvio::read_network(&args.network)?;
    let config = read_mprbs_config(&config_path)?;
    let given = match &args.demand {
        Some(path) => Some(read_demand(path, &network, config.sim.tau_s)?),
        None => None,
    };
    let start = Instant::now();
    let selection = args.outputs.selection();
    let ds = match &given {
        None => generate_mprbs_with(&network, &config, args.samples, args.seed, selection),
        Some(series) => generate_mprbs_with_demand(
            &network,
            &config,
            args.samples,
            args.seed,
            selection,
            series,
        ),
    }
    .with_context(|| format!("{} with {}", args.network.display(), config_path.display()))?;
    let wall = start.elapsed().as_secs_f64();
    csvio::check_dataset_finite(&ds, &args.out)?;
    let stats = csvio::column_stats(&ds);

    println!(
        "generate-data: {} samples (+{} warm-up) of {} s, seed {}, network `{}`",
        ds.n_rows(),
        config.warmup_samples,
        config.sim.tau_s,
        args.seed,
        network.name()
    );
    println!("{:<8} {:>12} {:>12} {:>12} {:>12}", "column", "mean", "std", "min", "max");
    for (name, [mean, std, min, max]) in &stats {
        println!("{name:<8} {mean:>12.4} {std:>12.4} {min:>12.4} {max:>12.4}");
    }
    println!("reversed-flow fraction per pipe (supply flow against the declared direction):");
    for (k, pipe) in network.pipes().iter().enumerate() {
        let frac = ds.reversed_fraction[k];
        let bi = pipe.bidirectional;
        let [q_lo, q_hi] = ds.pipe_flow_range_kg_s[k];
        let dp_max = ds.pipe_max_dp_pa[k];
        println!(
            "  pipe {k} ({} -> {}){}: {frac:.4}   flow [{q_lo:.3}, {q_hi:.3}] kg/s, max |dp| {:.1} kPa",
            pipe.from,
            pipe.to,
            if bi { " [bidirectional]" } else { "" },
            dp_max * 1e-3
        );
        if !bi && frac > 0.0 {
            eprintln!(
                "warning: pipe {k} ({} -> {}) is not declared bidirectional but its flow reverses \
                 in {:.2} % of the time: the reduced graph misses a physical path",
                pipe.from,
                pipe.to,
                100.0 * frac
            );
        }
    }
    let load_ids = network.load_ids();
    println!(
        "valve at max flow (fraction of samples): {}",
        load_ids
            .iter()
            .zip(&ds.saturated_fraction)
            .map(|(id, f)| format!("load {id}: {f:.4}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!(
        "station pump head: mean {:.1} kPa, max {:.1} kPa",
        ds.pump_head_pa[0] * 1e-3,
        ds.pump_head_pa[1] * 1e-3
    );
    println!(
        "unmet heat: {:.1} kWh of {:.1} kWh demand ({:.3} %)",
        ds.unmet_kwh,
        ds.demand_kwh,
        100.0 * ds.unmet_kwh / ds.demand_kwh.max(f64::MIN_POSITIVE)
    );
    println!(
        "runtime: {wall:.3} s for {:.1} days simulated ({:.3e} x real time), {} cells, {} internal steps",
        ds.simulated_s / 86400.0,
        ds.simulated_s / wall.max(1e-12),
        ds.n_cells,
        ds.internal_steps
    );
    if !ds.hydraulics_converged {
        eprintln!("warning: some loop hydraulic solves did not reach their tolerance");
    }

    let config_file = args
        .config
        .as_ref()
        .map_or_else(|| "configs/data/aroma_mprbs.toml".to_string(), |p| p.display().to_string());
    let mut meta = meta_json(
        &network,
        &ds,
        &args.network.display().to_string(),
        &config_file,
        &config,
        args.seed,
    );
    if let (Some(path), Some(obj)) = (&args.demand, meta.as_object_mut()) {
        obj.insert("demand_file".into(), json!(path.display().to_string()));
    }
    let csv = csvio::format_dataset(&ds);
    let meta_text = serde_json::to_string_pretty(&meta)? + "\n";
    csvio::write_atomic(&args.out, csv.as_bytes())?;
    let meta_file = meta_path(&args.out);
    csvio::write_atomic(&meta_file, meta_text.as_bytes())?;
    println!("wrote {} and {}", args.out.display(), meta_file.display());
    Ok(())
}

/// The metadata JSON written beside a generated data set: seed, configs, column statistics,
/// per-pipe reversal fractions and flow ranges, valve saturation, pump head, unmet heat.
pub fn meta_json(
    network: &Network,
    ds: &Dataset,
    network_file: &str,
    config_file: &str,
    config: &MprbsConfig,
    seed: u64,
) -> serde_json::Value {
    let stats = csvio::column_stats(ds);
    let load_ids = network.load_ids();
    let pipes_json: Vec<serde_json::Value> = network
        .pipes()
        .iter()
        .enumerate()
        .map(|(k, pipe)| {
            let [q_lo, q_hi] = ds.pipe_flow_range_kg_s[k];
            json!({"pipe": k, "from": pipe.from.0, "to": pipe.to.0,
                "bidirectional": pipe.bidirectional, "reversed_fraction": ds.reversed_fraction[k],
                "flow_min_kg_s": q_lo, "flow_max_kg_s": q_hi, "max_abs_dp_pa": ds.pipe_max_dp_pa[k]})
        })
        .collect();
    let columns: serde_json::Map<String, serde_json::Value> = stats
        .iter()
        .map(|(name, [mean, std, min, max])| {
            (name.clone(), json!({"mean": mean, "std": std, "min": min, "max": max}))
        })
        .collect();
    json!({
        "format": "dhs-sim-mprbs/1",
        "network": network.name(),
        "network_file": network_file,
        "config_file": config_file,
        "seed": seed,
        "samples": ds.n_rows(),
        "config": config,
        "columns": columns,
        "pipes": pipes_json,
        "saturated_fraction": load_ids.iter().zip(&ds.saturated_fraction)
            .map(|(id, f)| (format!("{id}"), json!(f))).collect::<serde_json::Map<_, _>>(),
        "at_min_flow_fraction": load_ids.iter().zip(&ds.at_min_flow_fraction)
            .map(|(id, f)| (format!("{id}"), json!(f))).collect::<serde_json::Map<_, _>>(),
        "pump_head_pa": {"mean": ds.pump_head_pa[0], "max": ds.pump_head_pa[1]},
        "unmet_kwh": ds.unmet_kwh,
        "demand_kwh": ds.demand_kwh,
        "n_cells": ds.n_cells,
        "internal_steps": ds.internal_steps,
        "simulated_s": ds.simulated_s,
        "hydraulics_converged": ds.hydraulics_converged,
    })
}
