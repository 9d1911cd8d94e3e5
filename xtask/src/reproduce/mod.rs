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

mod grid;
mod manifest;
pub(crate) mod merge;
mod store;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use dhs_graph::{Network, OrientedGraph, ReducedGraph};
use serde_json::json;

use crate::figures::{Panel, Series, timeseries_svg};
use crate::fsutil::{read_text, write_atomic};
use crate::generate_data::{meta_json, read_mprbs_config};
use dhs_sim::{Dataset, MprbsConfig, generate_mprbs};
use grid::{GRID, GridBudget, GridResult, run_grid};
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
    /// Train only the share `i/n` of the identification grid (for a job array), then stop;
    /// `cargo xtask merge` combines the shards' results.
    #[arg(long)]
    shard: Option<grid::Shard>,
}

/// The budgets of one profile.
struct Profile {
    name: &'static str,
    /// Samples of the full identification data set (the paper: 15690).
    data_samples: usize,
    /// Seed of the MPRBS data set.
    data_seed: u64,
    /// Seeds, epochs and patience of every training of the grid.
    grid: GridBudget,
}

impl Profile {
    fn new(quick: bool) -> Profile {
        // Simulating the data costs seconds, so both profiles use the paper's data set.
        let grid = if quick {
            GridBudget { seeds: vec![1], epochs: 150, patience: None }
        } else {
            // The paper trains up to 1500 epochs; its PI-GRUs peak by epoch ~400 and overfit
            // after, so 1000 epochs with a patience of 200 keep the grid under an hour.
            GridBudget { seeds: vec![1, 2, 3, 4, 5], epochs: 1000, patience: Some(200) }
        };
        Profile {
            name: if quick { "quick" } else { "full" },
            data_samples: 15690,
            data_seed: 1,
            grid,
        }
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
    mprbs_path: &'static str,
    mprbs_text: String,
    mprbs: MprbsConfig,
}

const NETWORK_PATH: &str = "configs/aroma.toml";
const MPRBS_PATH: &str = "configs/data/aroma_mprbs.toml";
const SCENARIO_PATH: &str = "configs/control/aroma_day.toml";
/// The committed data set of `cargo xtask generate-data --samples 15690 --seed 1`.
const COMMITTED_DATA: &str = "datasets/aroma/mprbs.csv";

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
    // Before any stage writes into docs/: the state of the sources this run used.
    let (git_revision, git_dirty) = git_state();
    let profile = Profile::new(args.quick);
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("results").join(profile.name));
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    eprintln!("reproduce-paper: profile {}, results in {}", profile.name, out.display());

    let network_text = read_text(Path::new(NETWORK_PATH))?;
    let network = Network::from_toml_str(&network_text).with_context(|| NETWORK_PATH)?;
    let mprbs_text = read_text(Path::new(MPRBS_PATH))?;
    let mprbs = read_mprbs_config(Path::new(MPRBS_PATH))?;
    let inputs = Inputs {
        network_path: NETWORK_PATH,
        network_text,
        network,
        mprbs_path: MPRBS_PATH,
        mprbs_text,
        mprbs,
    };
    let mut run = Run { out: out.clone(), force: args.force, units: Vec::new() };

    let network_unit = stage_network(&mut run, &profile, &inputs, &args.docs)?;
    let (data_unit, data_key) = stage_data(&mut run, &profile, &inputs, &args.docs)?;
    let grid_results = run_grid(
        &out,
        args.force,
        data_key,
        &data_unit.dir.join("mprbs.csv"),
        &profile.grid,
        args.shard,
    )?;
    for r in &grid_results {
        eprintln!(
            "[grid] {} seed {}: {} in {:.1} s, test FIT {:.2} %",
            GRID[r.model].name,
            r.seed,
            if r.unit.cached { "up to date" } else { "done" },
            r.unit.seconds,
            r.unit.summary["fit"].as_f64().unwrap_or(f64::NAN)
        );
        run.units.push(UnitRecord {
            stage: "grid".to_string(),
            unit: r
                .unit
                .dir
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            dir: r.unit.dir.display().to_string(),
            cached: r.unit.cached,
            seconds: r.unit.seconds,
        });
    }
    let grid_figures =
        if args.shard.is_none() { grid_figures(&grid_results, &args.docs)? } else { Vec::new() };
    let control = if args.shard.is_none() {
        stage_control(&mut run, &profile, &inputs, &grid_results, &args.docs)?
    } else {
        Vec::new()
    };

    let mut config_hashes = BTreeMap::new();
    config_hashes.insert(inputs.network_path.to_string(), hash_hex(inputs.network_text.as_bytes()));
    config_hashes.insert(inputs.mprbs_path.to_string(), hash_hex(inputs.mprbs_text.as_bytes()));
    let manifest = Manifest {
        format: "dhs-reproduce/1",
        profile: profile.name.to_string(),
        git_revision,
        git_dirty,
        host: Host::current(),
        config_hashes,
        seeds: std::iter::once(profile.data_seed)
            .chain(profile.grid.seeds.iter().copied())
            .collect(),
        units: run.units,
        total_seconds: started.elapsed().as_secs_f64(),
    };
    let manifest_json = serde_json::to_string_pretty(&manifest)?;
    if let Some(shard) = args.shard {
        let name = format!("manifest-shard{}of{}.json", shard.index, shard.count);
        write_atomic(&out.join(&name), manifest_json.as_bytes())?;
        eprintln!(
            "reproduce-paper: shard {}/{} done; combine shards with `cargo xtask merge`",
            shard.index, shard.count
        );
        return Ok(());
    }
    write_atomic(&out.join("manifest.json"), manifest_json.as_bytes())?;

    let results = Results {
        network: &network_unit.summary,
        data: &data_unit.summary,
        grid: &grid_results,
        grid_figures: &grid_figures,
        control: &control,
    };
    let doc = results_md(&profile, &out, &manifest, &results);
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

/// Stage 2: the MPRBS identification data set (paper `sec:results`, data collection), its
/// first half, their metadata and a figure of the inputs and outputs.
fn stage_data(
    run: &mut Run,
    profile: &Profile,
    inputs: &Inputs,
    docs: &Path,
) -> anyhow::Result<(Unit, u64)> {
    let key = profile
        .key()
        .str("data/2")
        .str(&inputs.network_text)
        .str(&inputs.mprbs_text)
        .str(&profile.data_samples.to_string())
        .str(&profile.data_seed.to_string())
        .finish();
    let net = &inputs.network;
    let unit = run.unit("data", key, |dir| {
        let ds = generate_mprbs(net, &inputs.mprbs, profile.data_samples, profile.data_seed)?;
        let csv = crate::csvio::format_dataset(&ds);
        write_atomic(&dir.join("mprbs.csv"), csv.as_bytes())?;
        let half_rows = ds.n_rows() / 2;
        let half: String = csv.lines().take(half_rows + 1).flat_map(|l| [l, "\n"]).collect();
        write_atomic(&dir.join("mprbs_half.csv"), half.as_bytes())?;
        let meta = meta_json(
            net,
            &ds,
            inputs.network_path,
            inputs.mprbs_path,
            &inputs.mprbs,
            profile.data_seed,
        );
        write_atomic(
            &dir.join("mprbs.meta.json"),
            serde_json::to_string_pretty(&meta)?.as_bytes(),
        )?;
        write_atomic(&dir.join("mprbs.svg"), data_figure(&ds, 7.0)?.as_bytes())?;
        // The committed data set must be this one (same network, config, samples, seed).
        let committed = std::fs::read_to_string(COMMITTED_DATA).ok();
        let matches_committed = committed.as_deref().map(|c| c == csv);
        Ok(json!({
            "samples": ds.n_rows(),
            "half_samples": half_rows,
            "seed": profile.data_seed,
            "tau_s": inputs.mprbs.sim.tau_s,
            "columns": meta["columns"],
            "column_order": ds.columns,
            "pipes": meta["pipes"],
            "unmet_kwh": ds.unmet_kwh,
            "demand_kwh": ds.demand_kwh,
            "simulated_s": ds.simulated_s,
            "matches_committed": matches_committed,
        }))
    })?;
    let svg = read_text(&unit.dir.join("mprbs.svg"))?;
    write_atomic(&docs.join("figures").join("aroma_mprbs.svg"), svg.as_bytes())?;
    Ok((unit, key))
}

/// Inputs and outputs of the first `days` of a data set, one panel per signal family.
fn data_figure(ds: &Dataset, days: f64) -> anyhow::Result<String> {
    let col = |name: &str| ds.columns.iter().position(|c| c == name);
    let width = ds.columns.len();
    let t_idx = col("time_s").context("data set has no time_s column")?;
    let rows = (0..ds.n_rows())
        .take_while(|&r| ds.values[r * width + t_idx] - ds.values[t_idx] <= days * 86400.0);
    let rows: Vec<usize> = rows.collect();
    let series = |prefix: &str, exact: bool| -> Vec<Series> {
        ds.columns
            .iter()
            .enumerate()
            .filter(|(_, c)| if exact { c.as_str() == prefix } else { c.starts_with(prefix) })
            .map(|(j, c)| Series {
                name: c.clone(),
                points: rows
                    .iter()
                    .map(|&r| {
                        let t = (ds.values[r * width + t_idx] - ds.values[t_idx]) / 3600.0;
                        (t, ds.values[r * width + j])
                    })
                    .collect(),
                bound: false,
            })
            .collect()
    };
    let panel = |title: &str, y: &str, series: Vec<Series>| Panel {
        title: title.to_string(),
        x_label: "time [h]".to_string(),
        y_label: y.to_string(),
        series,
    };
    let mut temps = series("T0s", true);
    temps.extend(series("Ts_", false));
    let mut ret = series("T0r", true);
    ret.extend(series("Tc_", false));
    let mut flows = series("q0", true);
    flows.extend(series("qc_", false));
    timeseries_svg(&[
        panel(
            "inputs: demands P_i",
            "kW",
            series("P_", false)
                .into_iter()
                .filter(|s| s.name != "P0" && s.name != "P_loss")
                .collect(),
        ),
        panel("input T0s and load supply temperatures Ts_i", "°C", temps),
        panel("return T0r and load outlet temperatures Tc_i", "°C", ret),
        panel("station flow q0 and load flows qc_i", "kg/s", flows),
    ])
}

/// The paper's reduced graph of AROMA (Figure `fig:pbrnntot`(a)).
const PAPER_REDUCED_EDGES: [[u32; 2]; 7] = [[0, 1], [0, 2], [1, 3], [2, 4], [2, 5], [3, 4], [3, 5]];

/// Everything the results document shows.
struct Results<'a> {
    network: &'a serde_json::Value,
    data: &'a serde_json::Value,
    grid: &'a [GridResult],
    grid_figures: &'a [(String, String)],
    control: &'a [ControlRun],
}

fn results_md(profile: &Profile, out: &Path, manifest: &Manifest, r: &Results<'_>) -> String {
    let (network, data, grid, grid_figures, control) =
        (r.network, r.data, r.grid, r.grid_figures, r.control);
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
    data_section(&mut s, data);
    grid_section(&mut s, profile, grid, grid_figures);
    control_section(&mut s, control);
    let _ = writeln!(s, "## Stages not yet reproduced\n");
    let _ = writeln!(
        s,
        "The speed figures (stage 5: criterion benchmarks of the simulator, the training epoch \
         and the NMPC solve) are not yet collected by this command; run `cargo bench` in each \
         crate. This document shows only what was actually computed.\n"
    );
    let _ = writeln!(s, "## Timings\n\n| unit | cached | seconds |\n|---|---|---|");
    for unit in &manifest.units {
        let _ = writeln!(s, "| {} | {} | {:.2} |", unit.unit, unit.cached, unit.seconds);
    }
    s
}

fn data_section(s: &mut String, data: &serde_json::Value) {
    let _ = writeln!(s, "## 2. The identification data sets\n");
    let _ = writeln!(
        s,
        "MPRBS on T0s and on every load demand, simulated by `dhs-sim` on `configs/aroma.toml` \
         with `configs/data/aroma_mprbs.toml` (seed {}): {} samples of {} s (paper: 15690 of \
         5 min), and the first half ({} samples, paper: 7845). The paper's data came from a \
         Modelica simulator; ours from our own finite-volume plant, so values differ while the \
         experiment is the same.{}\n",
        data["seed"],
        data["samples"],
        data["tau_s"],
        data["half_samples"],
        match data["matches_committed"].as_bool() {
            Some(true) => " It is byte-identical to the committed `datasets/aroma/mprbs.csv`.",
            Some(false) =>
                " It differs from the committed `datasets/aroma/mprbs.csv`: regenerate it.",
            None => "",
        }
    );
    let _ = writeln!(s, "| column | mean | std | min | max |\n|---|---|---|---|---|");
    let order = data["column_order"].as_array().into_iter().flatten().filter_map(|n| n.as_str());
    for name in order.filter(|&n| n != "time_s") {
        {
            let c = &data["columns"][name];
            let f = |k: &str| c[k].as_f64().unwrap_or(f64::NAN);
            let _ = writeln!(
                s,
                "| {name} | {:.3} | {:.3} | {:.3} | {:.3} |",
                f("mean"),
                f("std"),
                f("min"),
                f("max")
            );
        }
    }
    let _ = writeln!(s, "\n| pipe | bidirectional | reversed fraction |\n|---|---|---|");
    for pipe in data["pipes"].as_array().into_iter().flatten() {
        let _ = writeln!(
            s,
            "| {} -> {} | {} | {:.4} |",
            pipe["from"],
            pipe["to"],
            pipe["bidirectional"],
            pipe["reversed_fraction"].as_f64().unwrap_or(f64::NAN)
        );
    }
    let unmet = data["unmet_kwh"].as_f64().unwrap_or(f64::NAN);
    let demand = data["demand_kwh"].as_f64().unwrap_or(f64::NAN);
    let _ = writeln!(
        s,
        "\nUnmet heat (valve saturation): {:.3} % of the demand.\n\n\
         ![MPRBS inputs and outputs, first week](figures/aroma_mprbs.svg)\n",
        100.0 * unmet / demand
    );
}

/// (mean, sample std) of one summary field over the seeds of grid model `m`.
fn grid_stat(grid: &[GridResult], m: usize, field: &str) -> Option<(f64, f64)> {
    let v: Vec<f64> = grid
        .iter()
        .filter(|r| r.model == m)
        .filter_map(|r| r.unit.summary[field].as_f64())
        .collect();
    (!v.is_empty()).then(|| crate::train::mean_std(&v))
}

fn grid_section(
    s: &mut String,
    profile: &Profile,
    grid: &[GridResult],
    figures: &[(String, String)],
) {
    let b = &profile.grid;
    let _ = writeln!(s, "## 3. Identification: PI-GRU against the standard GRU\n");
    let _ = writeln!(
        s,
        "Each model is trained with `configs/train/<name>.toml` (Adam, lr 0.003, TBPTT windows \
         of 300, washout 36, batches of 4, contiguous 70/15/15 split) for at most {} epochs{} \
         (the paper: 1500), on {} seed(s) {:?}; the best validation epoch is kept and \
         evaluated in free run on the test split. Values: mean ± std over seeds, %; paper values \
         in brackets.\n",
        b.epochs,
        b.patience
            .map_or(String::new(), |p| format!(" (early stop after {p} epochs without progress)")),
        b.seeds.len(),
        b.seeds
    );
    let _ = writeln!(
        s,
        "| model | n_x^[i] | n_v | FIT | R² min | R² max | best epoch | time to best [s] |\n|---|---|---|---|---|---|---|---|"
    );
    for (m, model) in GRID.iter().enumerate() {
        let pm = |k: usize| format!("[{:.1} ± {:.1}]", model.paper[k].0, model.paper[k].1);
        let ours = |f: &str| {
            grid_stat(grid, m, f)
                .map_or("not run".to_string(), |(a, sd)| format!("{a:.1} ± {sd:.1}"))
        };
        let n_v = grid.iter().find(|r| r.model == m).and_then(|r| r.unit.summary["n_v"].as_u64());
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} {} | {} {} | {} {} | {} | {} |",
            model.label,
            model.sizes,
            n_v.map_or("-".to_string(), |n| n.to_string()),
            ours("fit"),
            pm(0),
            ours("r2_min"),
            pm(1),
            ours("r2_max"),
            pm(2),
            ours("best_epoch"),
            ours("time_to_best_s"),
        );
    }
    let fit = |name: &str| {
        GRID.iter()
            .position(|g| g.name == name)
            .and_then(|m| grid_stat(grid, m, "fit"))
            .map(|x| x.0)
    };
    let mut verdicts = Vec::new();
    for (pi, std) in [
        ("pi_gru_30", "gru_30"),
        ("pi_gru_54", "gru_54"),
        ("pi_gru_90", "gru_90"),
        ("pi_gru_54_half", "gru_54_half"),
    ] {
        if let (Some(a), Some(b)) = (fit(pi), fit(std)) {
            verdicts.push(format!("{pi} {a:.1} % vs {std} {b:.1} % ({:+.1} points)", a - b));
        }
    }
    let _ = writeln!(
        s,
        "\nPI-GRU against GRU of the same size (test FIT): {}. The paper finds the PI-GRU 20-40 \
         points higher at every size and on half the data.{}\n",
        verdicts.join("; "),
        if profile.name == "quick" {
            " The quick profile trains far fewer epochs than the paper, so every FIT here is \
             below its converged value; run the full profile for the paper's budgets."
        } else {
            ""
        }
    );
    for (file, caption) in figures {
        let _ = writeln!(s, "![{caption}](figures/{file})\n");
    }
}

/// Validation FIT against epoch for the first seed of each model (paper figures
/// `fig:fit54neuroni` and `fig:sensitivityneur`).
fn grid_figures(grid: &[GridResult], docs: &Path) -> anyhow::Result<Vec<(String, String)>> {
    let curve = |name: &str| -> anyhow::Result<Option<Series>> {
        let Some(m) = GRID.iter().position(|g| g.name == name) else { return Ok(None) };
        let Some(r) = grid.iter().filter(|r| r.model == m).min_by_key(|r| r.seed) else {
            return Ok(None);
        };
        let text = read_text(&r.unit.dir.join("history.csv"))?;
        let points = text
            .lines()
            .skip(1)
            .filter_map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                Some((f.first()?.parse().ok()?, f.get(3)?.parse().ok()?))
            })
            .collect();
        Ok(Some(Series {
            name: format!("{} (seed {})", GRID[m].label, r.seed),
            points,
            bound: false,
        }))
    };
    let specs: [(&str, &str, &[&str]); 4] = [
        (
            "fit_54.svg",
            "validation FIT against epoch: GRU 54 and PI-GRU 54, full data",
            &["gru_54", "pi_gru_54"],
        ),
        (
            "fit_gru_sizes.svg",
            "validation FIT against epoch: standard GRU at 30, 54, 90 states",
            &["gru_30", "gru_54", "gru_90"],
        ),
        (
            "fit_pigru_sizes.svg",
            "validation FIT against epoch: PI-GRU at 30 (two size lists), 54, 90 states",
            &["pi_gru_30", "pi_gru_30_paper", "pi_gru_54", "pi_gru_90"],
        ),
        (
            "fit_54_half.svg",
            "validation FIT against epoch: GRU 54 and PI-GRU 54, half data",
            &["gru_54_half", "pi_gru_54_half"],
        ),
    ];
    let mut out = Vec::new();
    for (file, title, names) in specs {
        let mut series = Vec::new();
        for name in names {
            series.extend(curve(name)?);
        }
        if series.is_empty() {
            continue;
        }
        let panel = Panel {
            title: title.to_string(),
            x_label: "epoch".to_string(),
            y_label: "validation FIT [%]".to_string(),
            series,
        };
        let svg = timeseries_svg(&[panel])?;
        write_atomic(&docs.join("figures").join(file), svg.as_bytes())?;
        out.push((file.to_string(), title.to_string()));
    }
    Ok(out)
}

/// One controller of the control day and its summary.
struct ControlRun {
    label: &'static str,
    summary: serde_json::Value,
}

/// Stage 4: the control day (paper `table:MPCcomp`): NMPC with PI-GRU30, NMPC with GRU54 and
/// the rule-based policy on the plant, with the first seed's models of the grid.
fn stage_control(
    run: &mut Run,
    profile: &Profile,
    inputs: &Inputs,
    grid: &[GridResult],
    docs: &Path,
) -> anyhow::Result<Vec<ControlRun>> {
    let scenario_text = read_text(Path::new(SCENARIO_PATH))?;
    let day_text = read_text(Path::new("configs/control/day.csv"))?;
    let model_unit = |name: &str| {
        let m = GRID.iter().position(|g| g.name == name)?;
        grid.iter().filter(|r| r.model == m).min_by_key(|r| r.seed)
    };
    let cases: [(&'static str, Option<&str>); 3] = [
        ("NMPC (30-state PI-GRU)", Some("pi_gru_30")),
        ("NMPC (54-state GRU)", Some("gru_54")),
        ("rule-based (T0s = 75 °C)", None),
    ];
    let mut runs = Vec::new();
    for (label, model) in cases {
        let unit_dir = match model {
            Some(name) => match model_unit(name) {
                Some(u) => Some(u.unit.dir.clone()),
                None => continue,
            },
            None => None,
        };
        let mut key = profile.key();
        key.str("control/1")
            .str(&inputs.network_text)
            .str(&scenario_text)
            .str(&day_text)
            .str(label);
        if let Some(dir) = &unit_dir {
            key.str(&dir.display().to_string());
        }
        let stage = format!("control-{}", model.unwrap_or("rule"));
        let controller = if model.is_some() {
            crate::control::ControllerKind::Nmpc
        } else {
            crate::control::ControllerKind::Rule
        };
        let unit = run.unit(&stage, key.finish(), |dir| {
            crate::control::control_day(
                Path::new(inputs.network_path),
                Path::new(SCENARIO_PATH),
                controller,
                unit_dir.as_deref(),
                dir,
            )
        })?;
        runs.push((label, unit));
    }
    control_figures(&runs, &inputs.network, docs)?;
    Ok(runs.into_iter().map(|(label, unit)| ControlRun { label, summary: unit.summary }).collect())
}

/// Columns of a trajectory CSV by name.
fn trajectory_columns(text: &str, names: &[String]) -> Vec<Vec<(f64, f64)>> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let idx: Vec<Option<usize>> =
        names.iter().map(|n| header.iter().position(|h| h == n)).collect();
    let mut cols = vec![Vec::new(); names.len()];
    for (k, line) in lines.enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        let t = k as f64 * 300.0 / 3600.0;
        for (c, i) in idx.iter().enumerate() {
            if let Some(v) = i.and_then(|i| f.get(i)).and_then(|v| v.parse::<f64>().ok()) {
                cols[c].push((t, v));
            }
        }
    }
    cols
}

fn control_figures(runs: &[(&str, Unit)], net: &Network, docs: &Path) -> anyhow::Result<()> {
    let day_bound = |lo: bool| -> Vec<(f64, f64)> {
        (0..=288)
            .map(|k| {
                let v = if lo { if (84..=228).contains(&k) { 70.0 } else { 65.0 } } else { 85.0 };
                (k as f64 / 12.0, v)
            })
            .collect()
    };
    let mut t0s = Vec::new();
    for (label, unit) in runs {
        let text = read_text(&unit.dir.join("trajectory.csv"))?;
        let col = trajectory_columns(&text, &["T0s".to_string()]).remove(0);
        t0s.push(Series { name: label.to_string(), points: col, bound: false });
    }
    t0s.push(Series {
        name: "bounds 65 / 85 °C".into(),
        points: (0..=288).map(|k| (k as f64 / 12.0, 65.0)).collect(),
        bound: true,
    });
    t0s.push(Series { name: String::new(), points: day_bound(false), bound: true });
    let mut panels = vec![Panel {
        title: "station supply temperature T0s over the control day".into(),
        x_label: "hour of the day".into(),
        y_label: "°C".into(),
        series: t0s,
    }];
    if let Some((label, unit)) = runs.first() {
        let names: Vec<String> = net.load_ids().iter().map(|id| format!("Ts_{id}")).collect();
        let text = read_text(&unit.dir.join("trajectory.csv"))?;
        let mut series: Vec<Series> = trajectory_columns(&text, &names)
            .into_iter()
            .zip(&names)
            .map(|(points, name)| Series { name: name.clone(), points, bound: false })
            .collect();
        series.push(Series {
            name: "lower bound 65 / 70 °C".into(),
            points: day_bound(true),
            bound: true,
        });
        series.push(Series {
            name: "upper bound 85 °C".into(),
            points: day_bound(false),
            bound: true,
        });
        panels.push(Panel {
            title: format!("load supply temperatures Ts_i, {label}"),
            x_label: "hour of the day".into(),
            y_label: "°C".into(),
            series,
        });
    }
    let svg = timeseries_svg(&panels)?;
    write_atomic(&docs.join("figures").join("control_day.svg"), svg.as_bytes())
}

fn control_section(s: &mut String, runs: &[ControlRun]) {
    if runs.is_empty() {
        return;
    }
    let _ = writeln!(s, "## 4. The control day\n");
    let _ = writeln!(
        s,
        "288 steps of 5 min on the `dhs-sim` AROMA plant (`configs/control/aroma_day.toml`, the \
         fixed day `configs/control/day.csv`), after a day of rule-based operation; NMPC with \
         N = 72, N_b = 6, open-loop observer, perfect demand forecast, models of the grid's first \
         seed. Metrics are computed on the plant. The paper's numbers in brackets come from its \
         own plant and day, so compare orderings and relative savings, not euros.\n"
    );
    let _ = writeln!(
        s,
        "| controller | C_p [€] | t_avg [s] | max solve [s] | P_loss [kW] | ground loss [kW] | stored heat change [MWh] | C_p corrected for storage [€] | violation [K·h] |\n|---|---|---|---|---|---|---|---|---|"
    );
    let paper = |label: &str| match label {
        l if l.contains("PI-GRU") => "[881.4 € / 17 s / 10.4 kW]",
        l if l.contains("GRU") => "[907.2 € / 40 s / 16.0 kW]",
        _ => "[936.8 € / - / 32.0 kW]",
    };
    for r in runs {
        let f = |k: &str| r.summary[k].as_f64().unwrap_or(f64::NAN);
        let _ = writeln!(
            s,
            "| {} {} | {:.2} | {:.3} | {:.3} | {:.1} | {:.1} | {:+.3} | {:.2} | {:.3} |",
            r.label,
            paper(r.label),
            f("cost_eur"),
            f("mean_solve_s"),
            f("max_solve_s"),
            f("mean_loss_kw"),
            f("mean_ground_loss_kw"),
            f("stored_heat_change_mwh"),
            f("cost_corrected_eur"),
            f("violation_kh"),
        );
    }
    let rule = runs.iter().find(|r| r.label.starts_with("rule"));
    if let Some(rule) = rule {
        let base = rule.summary["cost_eur"].as_f64().unwrap_or(f64::NAN);
        let base_c = rule.summary["cost_corrected_eur"].as_f64().unwrap_or(base);
        let lines: Vec<String> = runs
            .iter()
            .filter(|r| !r.label.starts_with("rule"))
            .map(|r| {
                let c = r.summary["cost_eur"].as_f64().unwrap_or(f64::NAN);
                let cc = r.summary["cost_corrected_eur"].as_f64().unwrap_or(c);
                format!(
                    "{}: {:+.2} % ({:+.2} % after correcting for the heat drawn from storage; the \
                     perfect-model bound on this kind of day is about -1.5 %)",
                    r.label,
                    100.0 * (c / base - 1.0),
                    100.0 * (cc / base_c - 1.0)
                )
            })
            .collect();
        let _ = writeln!(
            s,
            "\nCost against the rule-based policy: {}. The paper reports -5.9 % (PI-GRU30) and \
             -3.2 % (GRU54) on its plant; part of such a saving is heat drawn from the network's \
             storage by the end of the day, which the corrected column removes.\n",
            lines.join("; ")
        );
    }
    let _ = writeln!(s, "![control day](figures/control_day.svg)\n");
}
