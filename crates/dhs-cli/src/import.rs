//! `cargo xtask import SRC --out FILE.toml`: a network from the formats utilities and planning
//! tools already have (`docs/formats.md` §3): a DHNx-style CSV folder (`producers.csv`,
//! `consumers.csv`, `forks.csv`, `pipes.csv`) or a GeoJSON FeatureCollection (`*.geojson`,
//! `*.json`), through `dhs_graph::import`. The TOML written states every assumed value in a
//! comment; it is validated before it is written (atomically).

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use dhs_graph::import::{Coordinates, DhnxTables, ImportOptions, from_dhnx, from_geojson};

use crate::fsutil::{read_text, write_atomic};

/// How GeoJSON coordinates are read.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub(crate) enum CoordinatesArg {
    /// Longitude/latitude if every coordinate is within ±180/±90, else projected metres.
    Auto,
    /// Longitude, latitude in degrees.
    Lonlat,
    /// Projected metres.
    Planar,
}

/// Options of `cargo xtask import`.
#[derive(clap::Args)]
pub struct ImportArgs {
    /// A DHNx CSV folder or a GeoJSON file.
    pub(crate) src: PathBuf,
    /// The network TOML to write (`docs/formats.md` §2).
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// The network's name (default: the source's file name).
    #[arg(long)]
    pub(crate) name: Option<String>,
    /// Return set-point of every load, °C.
    #[arg(long, default_value_t = 45.0)]
    pub(crate) return_setpoint_c: f64,
    /// Design supply − return temperature difference for sizing pipes, K.
    #[arg(long, default_value_t = 30.0)]
    pub(crate) design_delta_t_k: f64,
    /// Velocity limit at the design flow for sizing pipes, m/s.
    #[arg(long, default_value_t = 2.5)]
    pub(crate) max_velocity_m_s: f64,
    /// Friction-gradient limit at the design flow for sizing pipes, Pa/m.
    #[arg(long, default_value_t = 150.0)]
    pub(crate) max_pressure_gradient_pa_m: f64,
    /// GeoJSON: largest distance at which a line's end snaps to a Point, m.
    #[arg(long, default_value_t = 1.0)]
    pub(crate) snap_tolerance_m: f64,
    /// GeoJSON: how the coordinates are read.
    #[arg(long, value_enum, default_value_t = CoordinatesArg::Auto)]
    pub(crate) coordinates: CoordinatesArg,
}

/// Runs `cargo xtask import`.
pub fn run(args: ImportArgs) -> anyhow::Result<()> {
    let src = &args.src;
    crate::fsutil::check_outputs(std::slice::from_ref(&args.out), &[src])?;
    let stem = src.file_stem().map(|s| s.to_string_lossy().into_owned());
    let opts = ImportOptions {
        name: args.name.clone().or(stem).unwrap_or_else(|| "imported".into()),
        return_setpoint_c: args.return_setpoint_c,
        design_delta_t_k: args.design_delta_t_k,
        max_velocity_m_s: args.max_velocity_m_s,
        max_pressure_gradient_pa_m: args.max_pressure_gradient_pa_m,
        snap_tolerance_m: args.snap_tolerance_m,
        coordinates: match args.coordinates {
            CoordinatesArg::Auto => Coordinates::Auto,
            CoordinatesArg::Lonlat => Coordinates::LonLat,
            CoordinatesArg::Planar => Coordinates::Planar,
        },
    };
    let imported = if src.is_dir() {
        let read = |name: &str, optional: bool| -> anyhow::Result<String> {
            let path = src.join(name);
            if optional && !path.exists() {
                return Ok(String::new());
            }
            read_text(&path)
        };
        let (producers, consumers) = (read("producers.csv", false)?, read("consumers.csv", false)?);
        let (forks, pipes) = (read("forks.csv", true)?, read("pipes.csv", false)?);
        let tables = DhnxTables {
            producers: &producers,
            consumers: &consumers,
            forks: &forks,
            pipes: &pipes,
        };
        from_dhnx(&tables, &opts).with_context(|| src.display().to_string())?
    } else if matches!(extension(src).as_deref(), Some("geojson" | "json")) {
        let text = read_text(src)?;
        from_geojson(&text, &opts).with_context(|| src.display().to_string())?
    } else {
        bail!("{}: expected a DHNx CSV folder or a *.geojson file", src.display());
    };
    write_atomic(&args.out, imported.toml().as_bytes())?;
    for note in &imported.notes {
        println!("{}: {note}", src.display());
    }
    let net = &imported.network;
    println!(
        "{}: {} nodes ({} loads), {} pipes ({} bidirectional), {:.0} m of pipe -> {}",
        src.display(),
        net.nodes().len(),
        net.load_ids().len(),
        net.pipes().len(),
        net.pipes().iter().filter(|p| p.bidirectional).count(),
        net.pipes().iter().map(|p| p.length_m).sum::<f64>(),
        args.out.display()
    );
    Ok(())
}

fn extension(p: &Path) -> Option<String> {
    p.extension().map(|e| e.to_string_lossy().to_ascii_lowercase())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(src: PathBuf, out: PathBuf) -> ImportArgs {
        ImportArgs {
            src,
            out,
            name: None,
            return_setpoint_c: 45.0,
            design_delta_t_k: 30.0,
            max_velocity_m_s: 2.5,
            max_pressure_gradient_pa_m: 150.0,
            snap_tolerance_m: 1.0,
            coordinates: CoordinatesArg::Auto,
        }
    }

    /// A DHNx folder imports to a TOML that the other commands read, and the plant runs on it
    /// with its energy balance closed; errors name the file.
    #[test]
    fn dhnx_folder_to_a_network_the_plant_runs() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("district");
        std::fs::create_dir(&dir).unwrap();
        let files = [
            ("producers.csv", "id,lat,lon\n0,51.3430,12.3700\n"),
            (
                "consumers.csv",
                "id,lat,lon,P_heat_max\n0,51.3470,12.3894,150\n1,51.3390,12.3880,250\n",
            ),
            ("forks.csv", "id,lat,lon\n0,51.3430,12.3764\n1,51.3445,12.3800\n2,51.3415,12.3800\n"),
            (
                "pipes.csv",
                "id,from_node,to_node,length\n0,producers-0,forks-0,200\n1,forks-0,forks-1,\n\
                 2,forks-2,forks-0,\n3,forks-1,forks-2,\n4,forks-1,consumers-0,\n\
                 5,forks-2,consumers-1,\n",
            ),
        ];
        for (name, text) in files {
            std::fs::write(dir.join(name), text).unwrap();
        }
        let out = tmp.path().join("district.toml");
        run(args(dir.clone(), out.clone())).expect("import");
        let net = dhs_graph::Network::from_toml_str(&std::fs::read_to_string(&out).unwrap())
            .expect("valid network");
        assert_eq!(net.name(), "district");
        let mut sim = dhs_sim::Simulator::new(&net, dhs_sim::SimConfig::default()).expect("plant");
        let demand = [120.0, 200.0];
        sim.init_steady(75.0, &demand).expect("steady state");
        let mut delivered = 0.0;
        for _ in 0..12 {
            let o = sim.step(75.0, &demand).expect("step");
            assert!(o.t0r_c.is_finite() && o.t0r_c < 75.0 && o.t0r_c > 30.0, "{}", o.t0r_c);
            delivered = o.delivered_kw.iter().sum::<f64>();
        }
        assert!((delivered - 320.0).abs() < 1.0, "{delivered}");
        std::fs::remove_file(dir.join("pipes.csv")).unwrap();
        let msg = format!("{:#}", run(args(dir.clone(), out)).unwrap_err());
        assert!(msg.contains("pipes.csv"), "{msg}");
    }
}
