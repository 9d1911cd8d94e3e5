//! `cargo xtask reproduce-paper [--quick] [--out DIR] [--force]`: the paper's experiments from
//! one command, with `docs/results.md` and `docs/figures/*.svg`.
//!
//! The run is a sequence of stages (paper order): 1. the AROMA network and its reduced graph,
//! 2. the identification data sets, and the stages of the layers still to land
//! (identification grid, control day, speed). Each stage is a unit of the artefact store
//! ([`store`]): keyed by a hash of its inputs (config texts, profile, upstream keys), built in
//! a temporary directory and moved into place when complete. A re-run skips done units,
//! `--force` redoes them, an interrupt loses at most the running unit. The manifest
//! (`OUT/manifest.json`) records git revision, host, config hashes, seeds and timings.

mod manifest;
mod store;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use dhs_graph::{Network, OrientedGraph, ReducedGraph};
use serde_json::json;

use crate::fsutil::{read_text, write_atomic};
use manifest::{Host, Manifest, UnitRecord, git_state};
use store::{KeyHasher, Unit, hash_hex, run_unit};

/// Options of `cargo xtask reproduce-paper`.
#[derive(clap::Args)]
pub(crate) struct ReproduceArgs {
    /// Reduced budgets (same stages), minutes on 2 cores.
    #[arg(long)]
    quick: bool,
    /// Where results go (default `results/<profile>`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Where `results.md` and `figures/` go (default `docs`).
    #[arg(long, default_value = "docs")]
    docs: PathBuf,
    /// Redo every stage even when its artefacts are up to date.
    #[arg(long)]
    force: bool,
}

/// The budgets of one profile.
struct Profile {
    name: &'static str,
}

impl Profile {
    fn new(quick: bool) -> Profile {
        Profile { name: if quick { "quick" } else { "full" } }
    }

    fn key(&self) -> KeyHasher {
        let mut h = KeyHasher::new("reproduce-paper/1");
        h.str(self.name);
        h
    }
}

/// The inputs every stage reads, loaded once.
struct Inputs {
    network_path: &'static str,
    network_text: String,
    network: Network,
}

const NETWORK_PATH: &str = "configs/aroma.toml";

/// What one run collects for the manifest and the results document.
struct Run {
    out: PathBuf,
    force: bool,
    units: Vec<UnitRecord>,
}

impl Run {
    fn unit(
        &mut self,
        stage: &str,
        key: u64,
        work: impl FnOnce(&Path) -> anyhow::Result<serde_json::Value>,
    ) -> anyhow::Result<Unit> {
        let unit = run_unit(&self.out, stage, key, self.force, work)?;
        eprintln!(
            "[{stage}] {} in {:.1} s -> {}",
            if unit.cached { "up to date" } else { "done" },
            unit.seconds,
            unit.dir.display()
        );
        self.units.push(UnitRecord {
            stage: stage.to_string(),
            unit: unit
                .dir
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            dir: unit.dir.display().to_string(),
            cached: unit.cached,
            seconds: unit.seconds,
        });
        Ok(unit)
    }
}

pub(crate) fn run(args: ReproduceArgs) -> anyhow::Result<()> {
    let started = Instant::now();
    let profile = Profile::new(args.quick);
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("results").join(profile.name));
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    eprintln!("reproduce-paper: profile {}, results in {}", profile.name, out.display());

    let network_text = read_text(Path::new(NETWORK_PATH))?;
    let network = Network::from_toml_str(&network_text).with_context(|| NETWORK_PATH)?;
    let inputs = Inputs { network_path: NETWORK_PATH, network_text, network };
    let mut run = Run { out: out.clone(), force: args.force, units: Vec::new() };

    let network_unit = stage_network(&mut run, &profile, &inputs, &args.docs)?;

    let mut config_hashes = BTreeMap::new();
    config_hashes.insert(inputs.network_path.to_string(), hash_hex(inputs.network_text.as_bytes()));
    let (git_revision, git_dirty) = git_state();
    let manifest = Manifest {
        format: "dhs-reproduce/1",
        profile: profile.name.to_string(),
        git_revision,
        git_dirty,
        host: Host::current(),
        config_hashes,
        seeds: Vec::new(),
        units: run.units,
        total_seconds: started.elapsed().as_secs_f64(),
    };
    let manifest_json = serde_json::to_string_pretty(&manifest)?;
    write_atomic(&out.join("manifest.json"), manifest_json.as_bytes())?;

    let doc = results_md(&profile, &out, &manifest, &network_unit.summary);
    write_atomic(&args.docs.join("results.md"), doc.as_bytes())?;
    eprintln!(
        "reproduce-paper: wrote {} and {} in {:.1} s",
        args.docs.join("results.md").display(),
        out.join("manifest.json").display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Stage 1: the network, its oriented and reduced graphs as text, JSON, DOT and SVG.
fn stage_network(
    run: &mut Run,
    profile: &Profile,
    inputs: &Inputs,
    docs: &Path,
) -> anyhow::Result<Unit> {
    let key = profile.key().str("network/1").str(&inputs.network_text).finish();
    let net = &inputs.network;
    let unit = run.unit("network", key, |dir| {
        let oriented = OrientedGraph::new(net);
        let reduced = ReducedGraph::from_oriented(net, &oriented);
        write_atomic(
            &dir.join("graph.txt"),
            crate::graph::to_text(net, &oriented, &reduced).as_bytes(),
        )?;
        let graph_json = crate::graph::to_json(net, &oriented, &reduced);
        write_atomic(&dir.join("graph.json"), graph_json.as_bytes())?;
        write_atomic(&dir.join("graph.dot"), crate::graph::to_dot(net, &reduced).as_bytes())?;
        let svg = crate::figures::graphs_svg(net, &reduced)?;
        write_atomic(&dir.join("graphs.svg"), svg.as_bytes())?;
        let edges: Vec<[u32; 2]> = reduced.edges().iter().map(|&(i, j)| [i.0, j.0]).collect();
        let delayed: Vec<[u32; 2]> =
            reduced.delayed_edges().iter().map(|&(i, j)| [i.0, j.0]).collect();
        let distances: BTreeMap<String, Option<f64>> =
            reduced.distances_m().map(|(id, d)| (id.to_string(), d)).collect();
        Ok(json!({
            "network": inputs.network_path,
            "nodes": net.nodes().len(),
            "loads": net.load_ids().len(),
            "pipes": net.pipes().len(),
            "supply_length_m": net.pipes().iter().map(|p| p.length_m).sum::<f64>(),
            "reduced_edges": edges,
            "delayed_edges": delayed,
            "order": reduced.order().iter().map(|id| id.0).collect::<Vec<_>>(),
            "distances_m": distances,
        }))
    })?;
    let svg = read_text(&unit.dir.join("graphs.svg"))?;
    write_atomic(&docs.join("figures").join("aroma_graphs.svg"), svg.as_bytes())?;
    Ok(unit)
}

/// The paper's reduced graph of AROMA (Figure `fig:pbrnntot`(a)).
const PAPER_REDUCED_EDGES: [[u32; 2]; 7] = [[0, 1], [0, 2], [1, 3], [2, 4], [2, 5], [3, 4], [3, 5]];

fn results_md(
    profile: &Profile,
    out: &Path,
    manifest: &Manifest,
    network: &serde_json::Value,
) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Results: the paper's experiments reproduced\n");
    let _ = writeln!(
        s,
        "Generated by `cargo xtask reproduce-paper{}` (profile `{}`, git {}{}); never edit by \
         hand. Machine: {} ({} CPUs). Artefacts and the manifest: `{}/`.\n",
        if profile.name == "quick" { " --quick" } else { "" },
        profile.name,
        &manifest.git_revision[..manifest.git_revision.len().min(12)],
        if manifest.git_dirty { ", dirty work tree" } else { "" },
        manifest.host.hostname,
        manifest.host.cpus,
        out.display()
    );
    let _ = writeln!(s, "## 1. The AROMA network and its reduced graph\n");
    let ours: Vec<[u32; 2]> =
        serde_json::from_value(network["reduced_edges"].clone()).unwrap_or_default();
    let fmt_edges =
        |e: &[[u32; 2]]| e.iter().map(|[i, j]| format!("({i},{j})")).collect::<Vec<_>>().join(" ");
    let _ = writeln!(s, "| | paper | ours |\n|---|---|---|");
    let _ = writeln!(
        s,
        "| total pipe length (supply + return) | 7262.4 m | {:.1} m |",
        2.0 * network["supply_length_m"].as_f64().unwrap_or(f64::NAN)
    );
    let _ = writeln!(s, "| loads | 5 | {} |", network["loads"]);
    let _ = writeln!(
        s,
        "| reduced edges | {} | {} |",
        fmt_edges(&PAPER_REDUCED_EDGES),
        fmt_edges(&ours)
    );
    let _ = writeln!(
        s,
        "| delayed edges | none | {} |\n",
        if network["delayed_edges"].as_array().is_some_and(|a| a.is_empty()) {
            "none".to_string()
        } else {
            network["delayed_edges"].to_string()
        }
    );
    let same = ours == PAPER_REDUCED_EDGES;
    let _ = writeln!(
        s,
        "{}\n\n![network and reduced graph](figures/aroma_graphs.svg)\n",
        if same {
            "The reduced graph is the paper's (Figure `fig:pbrnntot`(a))."
        } else {
            "The reduced graph differs from the paper's: check `configs/aroma.toml`."
        }
    );
    let _ = writeln!(s, "## Stages not yet reproduced\n");
    let _ = writeln!(
        s,
        "The identification data sets (stage 2), the identification grid (stage 3), the control \
         day (stage 4) and the speed figures (stage 5) are added to this command as their \
         layers land; until then this document shows only what was actually computed.\n"
    );
    let _ = writeln!(s, "## Timings\n\n| unit | cached | seconds |\n|---|---|---|");
    for unit in &manifest.units {
        let _ = writeln!(s, "| {} | {} | {:.2} |", unit.unit, unit.cached, unit.seconds);
    }
    s
}
