//! `cargo xtask generate-network --loads N [--loops K] [--seed S] --out FILE.toml`: a synthetic
//! district (`dhs_graph::generate::district`: trunk, streets, service pipes, rings; pipes sized
//! on the EN 253 series by design flow), written as the network TOML of `docs/formats.md` §2
//! with planar node positions (so `export --geojson` draws it).

use std::path::PathBuf;

use anyhow::Context;
use dhs_graph::generate::{DistrictConfig, district};
use dhs_graph::import::ImportOptions;

use crate::fsutil::write_atomic;

/// Options of `cargo xtask generate-network`.
#[derive(clap::Args)]
pub struct GenerateNetworkArgs {
    /// Number of buildings (loads).
    #[arg(long)]
    pub(crate) loads: usize,
    /// Rings closing neighbouring street branches.
    #[arg(long, default_value_t = 0)]
    pub(crate) loops: usize,
    /// Seed of the layout and of the design powers.
    #[arg(long, default_value_t = 1)]
    pub(crate) seed: u64,
    /// The network TOML to write.
    #[arg(long)]
    pub(crate) out: PathBuf,
}

/// Runs `cargo xtask generate-network`.
pub fn run(args: GenerateNetworkArgs) -> anyhow::Result<()> {
    crate::fsutil::check_outputs(std::slice::from_ref(&args.out), &[])?;
    let options = ImportOptions {
        name: format!("district-{}-loads-seed{}", args.loads, args.seed),
        ..ImportOptions::default()
    };
    let cfg = DistrictConfig { loads: args.loads, loops: args.loops, seed: args.seed, options };
    let d = district(&cfg).context("generate-network")?;
    write_atomic(&args.out, d.toml().as_bytes())?;
    let net = &d.network;
    println!(
        "{}: {} loads ({:.0} kW design), {} nodes, {} pipes ({} bidirectional), {:.0} m, seed {} -> {}",
        net.name(),
        net.load_ids().len(),
        net.loads().map(|(_, s)| s.design_power_kw).sum::<f64>(),
        net.nodes().len(),
        net.pipes().len(),
        net.pipes().iter().filter(|p| p.bidirectional).count(),
        net.pipes().iter().map(|p| p.length_m).sum::<f64>(),
        args.seed,
        args.out.display()
    );
    Ok(())
}
