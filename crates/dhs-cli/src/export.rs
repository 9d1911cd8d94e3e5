//! `cargo xtask export --network N.toml --geojson OUT.geojson [--steady T0S_C]
//! [--demand-fraction F] [--config C.toml]`: the network as GeoJSON for a GIS viewer
//! (`dhs_graph::export`), optionally with the plant's steady state at supply temperature
//! T0S_C and every load at F times its design power (`docs/formats.md` §3): per load `ts_c`,
//! `tc_c`, `qc_kg_s`, `delivered_kw`, `unmet_kw`; at the station `t0s_c`, `t0r_c`, `q0_kg_s`,
//! `p0_kw`, `pump_head_pa`; per pipe `flow_kg_s` (in its `from -> to` direction) and `dp_pa`.

use std::path::PathBuf;

use anyhow::Context;
use dhs_graph::export::{State, to_geojson};

use crate::fsutil::write_atomic;

/// Options of `cargo xtask export`.
#[derive(clap::Args)]
pub struct ExportArgs {
    /// Network description (TOML, `docs/formats.md` §2) whose nodes have positions.
    #[arg(long)]
    pub(crate) network: PathBuf,
    /// The GeoJSON file to write.
    #[arg(long)]
    pub(crate) geojson: PathBuf,
    /// Attach the plant's steady state at this station supply temperature, °C.
    #[arg(long)]
    pub(crate) steady: Option<f64>,
    /// With `--steady`: every load's demand as a fraction of its design power.
    #[arg(long, default_value_t = 1.0, requires = "steady")]
    pub(crate) demand_fraction: f64,
    /// Simulator parameters (TOML, `docs/formats.md` §8) for `--steady`.
    #[arg(long, requires = "steady")]
    pub(crate) config: Option<PathBuf>,
}

/// Runs `cargo xtask export`.
pub fn run(args: ExportArgs) -> anyhow::Result<()> {
    let mut inputs = vec![args.network.as_path()];
    inputs.extend(args.config.as_deref());
    crate::fsutil::check_outputs(std::slice::from_ref(&args.geojson), &inputs)?;
    let net = crate::csvio::read_network(&args.network)?;
    let mut state = State::default();
    if let Some(t0s) = args.steady {
        let cfg = match &args.config {
            Some(p) => crate::simulate::read_sim_config(p)?,
            None => dhs_sim::SimConfig::default(),
        };
        let loads: Vec<_> = net.loads().collect();
        let demand: Vec<f64> =
            loads.iter().map(|(_, s)| s.design_power_kw * args.demand_fraction).collect();
        let mut sim = dhs_sim::Simulator::new(&net, cfg)
            .with_context(|| args.network.display().to_string())?;
        let o = sim.init_steady(t0s, &demand).context("steady state")?;
        for (i, (id, _)) in loads.iter().enumerate() {
            state.nodes.insert(
                id.0,
                vec![
                    ("ts_c".into(), o.ts_c[i]),
                    ("tc_c".into(), o.tc_c[i]),
                    ("qc_kg_s".into(), o.qc_kg_s[i]),
                    ("delivered_kw".into(), o.delivered_kw[i]),
                    ("unmet_kw".into(), o.unmet_kw[i]),
                ],
            );
        }
        state.nodes.insert(
            net.station().0,
            vec![
                ("t0s_c".into(), o.t0s_c),
                ("t0r_c".into(), o.t0r_c),
                ("q0_kg_s".into(), o.q0_kg_s),
                ("p0_kw".into(), o.p0_kw),
                ("pump_head_pa".into(), o.pump_head_pa),
            ],
        );
        for (i, (q, dp)) in o.pipe_flow_kg_s.iter().zip(&o.pipe_dp_pa).enumerate() {
            state.pipes.insert(i, vec![("flow_kg_s".into(), *q), ("dp_pa".into(), *dp)]);
        }
    }
    let text = to_geojson(&net, &state).with_context(|| args.network.display().to_string())?;
    write_atomic(&args.geojson, text.as_bytes())?;
    println!(
        "{}: {} nodes, {} pipes{} -> {}",
        args.network.display(),
        net.nodes().len(),
        net.pipes().len(),
        args.steady.map_or(String::new(), |t| format!(", steady state at {t} °C")),
        args.geojson.display()
    );
    Ok(())
}
