//! `cargo xtask reproduce-paper [--quick] [--study FILE] [--out DIR] [--force]`: the paper's
//! experiments from one command, with `docs/results.md` and `docs/figures/*.svg`.
//!
//! What runs is a study (`configs/reproduce/aroma.toml` by default, [`study`]): the network,
//! the MPRBS experiment, the identification grid, the control scenario and the budgets of the
//! quick and full profiles. The run is a sequence of stages (paper order): 1. the network and
//! its reduced graph, 2. the identification data sets, 3. the identification grid ([`grid`]),
//! 4. the control day, 5. speed (the criterion benchmarks found on disk and the run's own
//! timings, [`speed`]). Each stage is a unit of the artefact store ([`store`]): keyed by a hash
//! of its inputs (config texts, profile, upstream keys), built in a temporary directory and
//! moved into place when complete. A re-run skips done units, `--force` redoes them, an
//! interrupt loses at most the running unit. The manifest (`OUT/manifest.json`) records git
//! revision, host, config hashes, seeds and timings.

mod grid;
mod manifest;
pub(crate) mod merge;
mod speed;
mod store;
mod study;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use dhs_graph::{Network, OrientedGraph, ReducedGraph};
use serde_json::json;

use crate::control::Scenario;
use crate::figures::{Panel, Series, timeseries_svg};
use crate::fsutil::{read_text, write_atomic};
use crate::generate_data::{meta_json, read_mprbs_config};
use dhs_sim::{Dataset, MprbsConfig, generate_mprbs};
pub use grid::Shard;
use grid::{GridResult, paper_model, run_grid};
use manifest::{Host, Manifest, UnitRecord, git_state};
use store::{Unit, hash_hex, run_unit};
use study::{Profile, Study};

/// Options of `cargo xtask reproduce-paper`.
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct ReproduceArgs {
    /// Reduced budgets (same stages), minutes on 2 cores.
    #[arg(long)]
    pub quick: bool,
    /// The study to run (network, data, grid, control day, budgets).
    #[arg(long, default_value = study::DEFAULT_STUDY)]
    pub study: PathBuf,
    /// Where results go (default `results/<profile>`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Where `results.md` and `figures/` go (default `docs`).
    #[arg(long, default_value = "docs")]
    pub docs: PathBuf,
    /// Criterion's output directory read by the speed stage (default: `$CARGO_TARGET_DIR/criterion`,
    /// else `target/criterion`).
    #[arg(long)]
    pub criterion: Option<PathBuf>,
    /// Redo every stage even when its artefacts are up to date.
    #[arg(long)]
    pub force: bool,
    /// Train only the share `i/n` of the identification grid (for a job array), then stop;
    /// `cargo xtask merge` combines the shards' results.
    #[arg(long)]
    pub shard: Option<Shard>,
}

impl ReproduceArgs {
    /// The defaults of the command line: the quick or full profile of the default study,
    /// results in `results/<profile>`, documents in `docs`.
    pub fn new(quick: bool) -> ReproduceArgs {
        ReproduceArgs {
            quick,
            study: PathBuf::from(study::DEFAULT_STUDY),
            out: None,
            docs: PathBuf::from("docs"),
            criterion: None,
            force: false,
            shard: None,
        }
    }
}

/// The inputs every stage reads, loaded once.
struct Inputs {
    network: Network,
    mprbs: MprbsConfig,
}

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

/// Runs `cargo xtask reproduce-paper` with these options: every stage of the study, the
/// manifest and the results document (or, with a shard, that share of the grid only).
pub fn reproduce_paper(args: ReproduceArgs) -> anyhow::Result<()> {
    let started = Instant::now();
    // Before any stage writes into docs/: the state of the sources this run used.
    let (git_revision, git_dirty) = git_state();
    let study = Study::read(&args.study, args.quick)?;
    let profile = &study.profile;
    let network = Network::from_toml_str(&study.network_text)
        .with_context(|| study.network_path.display().to_string())?;
    let mprbs = read_mprbs_config(&study.mprbs_path)?;
    // Fail in seconds, not after hours of training: every train config against the study (the
    // data stage yields `data_samples` rows), the control day against the network.
    for entry in &study.grid {
        grid::check_entry(entry, &study, profile.data_samples)?;
    }
    if args.shard.is_none() {
        check_scenario(&study, &network)?;
    }
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("results").join(profile.name));
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    eprintln!(
        "reproduce-paper: study {} ({}), profile {}, results in {}{}",
        study.name,
        study.path.display(),
        profile.name,
        out.display(),
        profile
            .expected_minutes
            .map_or(String::new(), |m| format!(", expected about {m:.0} min on 2 cores"))
    );

    let b = &profile.grid;
    eprintln!(
        "reproduce-paper: grid of {} entries x {} seed(s), up to {} epochs each{}",
        study.grid.len(),
        b.seeds.len(),
        b.epochs,
        b.patience.map_or(String::new(), |p| format!(" (patience {p})"))
    );
    let inputs = Inputs { network, mprbs };
    let mut run = Run { out: out.clone(), force: args.force, units: Vec::new() };

    let network_unit = stage_network(&mut run, &study, &inputs, &args.docs)?;
    let (data_unit, data_key) = stage_data(&mut run, &study, &inputs, &args.docs)?;
    let data_rows = data_unit.summary["samples"]
        .as_u64()
        .context("data stage summary has no `samples`")? as usize;
    let grid_results = run_grid(
        &out,
        args.force,
        &study,
        data_key,
        &data_unit.dir.join("mprbs.csv"),
        data_rows,
        args.shard,
    )?;
    for r in &grid_results {
        eprintln!(
            "[grid] {} seed {}: {} in {:.1} s, test FIT {:.2} %",
            study.grid[r.model].name,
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
    let grid_figures = if args.shard.is_none() {
        grid_figures(&study, &grid_results, &args.docs)?
    } else {
        Vec::new()
    };
    let control = if args.shard.is_none() {
        stage_control(&mut run, &study, &inputs, &grid_results, &args.docs)?
    } else {
        Vec::new()
    };
    let speed = if args.shard.is_none() {
        let criterion = args.criterion.clone().unwrap_or_else(speed::default_criterion_dir);
        let measured = speed::measured(&study, &data_unit, &grid_results, &control)?;
        let report = speed::stage_speed(&criterion, measured, &args.docs, &study.slug())?;
        write_atomic(
            &out.join("speed.json"),
            (serde_json::to_string_pretty(&report.to_json())? + "\n").as_bytes(),
        )?;
        Some(report)
    } else {
        None
    };

    let mut config_hashes = BTreeMap::new();
    let mut hash_file = |path: &Path, text: &str| {
        config_hashes.insert(path.display().to_string(), hash_hex(text.as_bytes()));
    };
    hash_file(&study.path, &read_text(&study.path)?);
    hash_file(&study.network_path, &study.network_text);
    hash_file(&study.mprbs_path, &study.mprbs_text);
    for e in &study.grid {
        hash_file(&e.config, &e.config_text);
    }
    if args.shard.is_none() {
        let (sc_text, _, day_path, day_text) = read_scenario(&study)?;
        hash_file(&study.scenario_path, &sc_text);
        hash_file(&day_path, &day_text);
    }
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
        speed: speed.as_ref(),
    };
    let doc = results_md(&study, &out, &manifest, &results);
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
    study: &Study,
    inputs: &Inputs,
    docs: &Path,
) -> anyhow::Result<Unit> {
    let key = network_key(&study.profile, &study.network_text);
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
            "network": study.network_path.display().to_string(),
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
    write_atomic(
        &docs.join("figures").join(format!("{}_graphs.svg", study.slug())),
        svg.as_bytes(),
    )?;
    Ok(unit)
}

/// The key of the network stage.
fn network_key(profile: &Profile, network_text: &str) -> u64 {
    profile.key().str("network/1").str(network_text).finish()
}

/// The key of the data stage (pinned by a test, like [`grid::grid_key`]).
fn data_key(profile: &Profile, network_text: &str, mprbs_text: &str) -> u64 {
    profile
        .key()
        .str("data/2")
        .str(network_text)
        .str(mprbs_text)
        .str(&profile.data_samples.to_string())
        .str(&profile.data_seed.to_string())
        .finish()
}

/// Stage 2: the MPRBS identification data set (paper `sec:results`, data collection), its
/// first half, their metadata and a figure of the inputs and outputs.
fn stage_data(
    run: &mut Run,
    study: &Study,
    inputs: &Inputs,
    docs: &Path,
) -> anyhow::Result<(Unit, u64)> {
    let profile = &study.profile;
    let key = data_key(profile, &study.network_text, &study.mprbs_text);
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
            &study.network_path.display().to_string(),
            &study.mprbs_path.display().to_string(),
            &inputs.mprbs,
            profile.data_seed,
        );
        write_atomic(
            &dir.join("mprbs.meta.json"),
            serde_json::to_string_pretty(&meta)?.as_bytes(),
        )?;
        write_atomic(&dir.join("mprbs.svg"), data_figure(&ds, 7.0)?.as_bytes())?;
        // The committed data set must be this one (same network, config, samples, seed).
        let committed = study.committed_data.as_ref().and_then(|p| std::fs::read_to_string(p).ok());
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
    write_atomic(
        &docs.join("figures").join(format!("{}_mprbs.svg", study.slug())),
        svg.as_bytes(),
    )?;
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
    speed: Option<&'a speed::SpeedReport>,
}

fn results_md(study: &Study, out: &Path, manifest: &Manifest, r: &Results<'_>) -> String {
    let (network, data, grid, grid_figures, control) =
        (r.network, r.data, r.grid, r.grid_figures, r.control);
    let profile = &study.profile;
    let mut s = String::new();
    let _ = writeln!(s, "# Results: the paper's experiments reproduced\n");
    let study_flag = if study.path == Path::new(study::DEFAULT_STUDY) {
        String::new()
    } else {
        format!(" --study {}", study.path.display())
    };
    let _ = writeln!(
        s,
        "Generated by `cargo xtask reproduce-paper{}{}` (study {}, profile `{}`, git {}{}); \
         never edit by hand. Machine: {} ({} CPUs). Artefacts and the manifest: `{}/`.\n",
        if profile.name == "quick" { " --quick" } else { "" },
        study_flag,
        study.name,
        profile.name,
        &manifest.git_revision[..manifest.git_revision.len().min(12)],
        if manifest.git_dirty { ", dirty work tree" } else { "" },
        manifest.host.hostname,
        manifest.host.cpus,
        out.display()
    );
    let _ = writeln!(s, "## 1. The {} network and its reduced graph\n", study.name);
    let ours: Vec<[u32; 2]> =
        serde_json::from_value(network["reduced_edges"].clone()).unwrap_or_default();
    let fmt_edges =
        |e: &[[u32; 2]]| e.iter().map(|[i, j]| format!("({i},{j})")).collect::<Vec<_>>().join(" ");
    let delayed = if network["delayed_edges"].as_array().is_some_and(|a| a.is_empty()) {
        "none".to_string()
    } else {
        network["delayed_edges"].to_string()
    };
    let length = 2.0 * network["supply_length_m"].as_f64().unwrap_or(f64::NAN);
    if study.paper {
        let _ = writeln!(s, "| | paper | ours |\n|---|---|---|");
        let _ = writeln!(s, "| total pipe length (supply + return) | 7262.4 m | {length:.1} m |");
        let _ = writeln!(s, "| loads | 5 | {} |", network["loads"]);
        let _ = writeln!(
            s,
            "| reduced edges | {} | {} |",
            fmt_edges(&PAPER_REDUCED_EDGES),
            fmt_edges(&ours)
        );
        let _ = writeln!(s, "| delayed edges | none | {delayed} |\n");
        let _ = writeln!(
            s,
            "{}\n",
            if ours == PAPER_REDUCED_EDGES {
                "The reduced graph is the paper's (Figure `fig:pbrnntot`(a))."
            } else {
                "The reduced graph differs from the paper's: check the network file."
            }
        );
    } else {
        let _ = writeln!(s, "| | ours |\n|---|---|");
        let _ = writeln!(s, "| total pipe length (supply + return) | {length:.1} m |");
        let _ = writeln!(s, "| loads | {} |", network["loads"]);
        let _ = writeln!(s, "| reduced edges | {} |", fmt_edges(&ours));
        let _ = writeln!(s, "| delayed edges | {delayed} |\n");
    }
    let _ = writeln!(
        s,
        "Network: `{}`.\n\n![network and reduced graph](figures/{}_graphs.svg)\n",
        study.network_path.display(),
        study.slug()
    );
    data_section(&mut s, study, data);
    grid_section(&mut s, study, grid, grid_figures);
    control_section(&mut s, study, control);
    if let Some(speed) = r.speed {
        speed.section(&mut s, study);
    }
    let _ = writeln!(s, "## Timings\n\n| unit | cached | seconds |\n|---|---|---|");
    for unit in &manifest.units {
        let _ = writeln!(s, "| {} | {} | {:.2} |", unit.unit, unit.cached, unit.seconds);
    }
    s
}

fn data_section(s: &mut String, study: &Study, data: &serde_json::Value) {
    let _ = writeln!(s, "## 2. The identification data sets\n");
    let committed = study.committed_data.as_ref().map(|p| p.display().to_string());
    let _ = writeln!(
        s,
        "MPRBS on T0s and on every load demand, simulated by `dhs-sim` on `{}` with `{}` \
         (seed {}): {} samples of {} s{}, and the first half ({} samples{}).{}{}\n",
        study.network_path.display(),
        study.mprbs_path.display(),
        data["seed"],
        data["samples"],
        data["tau_s"],
        if study.paper { " (paper: 15690 of 5 min)" } else { "" },
        data["half_samples"],
        if study.paper { ", paper: 7845" } else { "" },
        if study.paper {
            " The paper's data came from a Modelica simulator; ours from our own finite-volume \
             plant, so values differ while the experiment is the same."
        } else {
            ""
        },
        match (data["matches_committed"].as_bool(), committed) {
            (Some(true), Some(c)) => format!(" It is byte-identical to the committed `{c}`."),
            (Some(false), Some(c)) =>
                format!(" It differs from the committed `{c}`: regenerate it."),
            _ => String::new(),
        }
    );
    let _ = writeln!(s, "| column | mean | std | min | max |\n|---|---|---|---|---|");
    let order = data["column_order"].as_array().into_iter().flatten().filter_map(|n| n.as_str());
    for name in order.filter(|&n| n != "time_s") {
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
         ![MPRBS inputs and outputs, first week](figures/{}_mprbs.svg)\n",
        100.0 * unmet / demand,
        study.slug()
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

/// The first seed's unit of grid model `m`.
fn first_seed(grid: &[GridResult], m: usize) -> Option<&GridResult> {
    grid.iter().filter(|r| r.model == m).min_by_key(|r| r.seed)
}

/// State sizes of a trained model, from its `model.json`: one per sub-network (PI models, in
/// evaluation order) or one per layer (standard models).
fn model_sizes(dir: &Path) -> Option<String> {
    let text = std::fs::read_to_string(dir.join("model.json")).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    let sizes: Vec<u64> = match v["subnets"].as_array() {
        Some(subnets) if !subnets.is_empty() => {
            subnets.iter().map(|n| n["hidden"].as_u64()).collect::<Option<_>>()?
        }
        _ => vec![v["hidden"].as_u64()?; v["layers"].as_u64()? as usize],
    };
    let list: Vec<String> = sizes.iter().map(u64::to_string).collect();
    Some(format!("[{}]", list.join(",")))
}

/// The trainer settings shared by every entry of the grid, as a phrase (or a pointer to the
/// configs when they differ).
fn trainer_phrase(study: &Study) -> String {
    let phrases: Vec<String> = study
        .grid
        .iter()
        .map(|e| match crate::train::read_config(&e.config) {
            Ok(cfg) => {
                let t = &cfg.train;
                format!(
                    "TBPTT windows of {}, washout {}, batches of {}, {:?}",
                    t.window_len, t.washout, t.batch_size, t.optimizer
                )
            }
            Err(_) => String::new(),
        })
        .collect();
    if phrases.iter().all(|p| !p.is_empty() && *p == phrases[0]) {
        phrases[0].clone()
    } else {
        "settings differ between entries, see the configs".to_string()
    }
}

fn grid_section(s: &mut String, study: &Study, grid: &[GridResult], figures: &[(String, String)]) {
    let b = &study.profile.grid;
    let _ = writeln!(s, "## 3. Identification: PI-GRU against the standard GRU\n");
    let _ = writeln!(
        s,
        "Each model is trained with its config ({}; contiguous train/validation/test split) for \
         at most {} epochs{}{}, on {} seed(s) {:?}; the best validation epoch is kept and \
         evaluated in free run on the test split. Values: mean ± std over seeds, %{}.\n",
        trainer_phrase(study),
        b.epochs,
        b.patience
            .map_or(String::new(), |p| format!(" (early stop after {p} epochs without progress)")),
        if study.paper { " (the paper: 1500)" } else { "" },
        b.seeds.len(),
        b.seeds,
        if study.paper { "; paper values in brackets" } else { "" },
    );
    let _ = writeln!(
        s,
        "| model | config | sub-network states | n_v | FIT | R² min | R² max | best epoch | time to best [s] |\n|---|---|---|---|---|---|---|---|---|"
    );
    for (m, entry) in study.grid.iter().enumerate() {
        let paper = if study.paper { paper_model(&entry.name) } else { None };
        let pm = |k: usize| {
            paper.map_or(String::new(), |p| {
                format!(" [{:.1} ± {:.1}]", p.values[k].0, p.values[k].1)
            })
        };
        let ours = |f: &str| {
            grid_stat(grid, m, f)
                .map_or("not run".to_string(), |(a, sd)| format!("{a:.1} ± {sd:.1}"))
        };
        let first = first_seed(grid, m);
        let n_v = first.and_then(|r| r.unit.summary["n_v"].as_u64());
        let sizes = first.and_then(|r| model_sizes(&r.unit.dir));
        let _ = writeln!(
            s,
            "| {} | `{}` | {}{} | {} | {}{} | {}{} | {}{} | {} | {} |",
            entry.label,
            entry.config.display(),
            sizes.unwrap_or_else(|| "-".to_string()),
            paper.map_or(String::new(), |p| format!(" [{}]", p.sizes)),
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
    let fit = |name: &str| study.entry(name).and_then(|m| grid_stat(grid, m, "fit")).map(|x| x.0);
    let verdicts: Vec<String> = study
        .compare
        .iter()
        .filter_map(|[pi, std]| {
            let (a, b) = (fit(pi)?, fit(std)?);
            Some(format!("{pi} {a:.1} % vs {std} {b:.1} % ({:+.1} points)", a - b))
        })
        .collect();
    // Pairs where the PI-GRU is not clearly ahead: the paper's finding does not hold there,
    // and the document says so instead of leaving it to the reader.
    let close: Vec<String> = study
        .compare
        .iter()
        .filter_map(|[pi, std]| {
            let (a, b) = (fit(pi)?, fit(std)?);
            (a - b < 10.0).then(|| format!("{std} ({:+.1} points)", a - b))
        })
        .collect();
    if !verdicts.is_empty() {
        let _ = writeln!(
            s,
            "\nPI-GRU against GRU of the same size (test FIT): {}.{}{}{}\n",
            verdicts.join("; "),
            if study.paper {
                " The paper finds the PI-GRU 20-40 points higher at every size and on half the \
                 data."
            } else {
                ""
            },
            if close.is_empty() {
                String::new()
            } else {
                format!(
                    " Less than 10 points apart: {}; a standard GRU that wide learns this plant \
                     nearly as well as the PI-GRU{}.",
                    close.join(", "),
                    if study.paper { " (docs/training.md records what we checked)" } else { "" }
                )
            },
            if study.profile.name == "quick" {
                " The quick profile trains far fewer epochs than the full one, so every FIT here \
                 is below its converged value; run the full profile for the paper's budgets."
            } else {
                ""
            }
        );
    }
    for (file, caption) in figures {
        let _ = writeln!(s, "![{caption}](figures/{file})\n");
    }
}

/// Validation FIT against epoch for the first seed of each model of every figure of the study
/// (the paper's figures `fig:fit54neuroni` and `fig:sensitivityneur`).
fn grid_figures(
    study: &Study,
    grid: &[GridResult],
    docs: &Path,
) -> anyhow::Result<Vec<(String, String)>> {
    let curve = |name: &str| -> anyhow::Result<Option<Series>> {
        let Some(m) = study.entry(name) else { return Ok(None) };
        let Some(r) = first_seed(grid, m) else { return Ok(None) };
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
            name: format!("{} (seed {})", study.grid[m].label, r.seed),
            points,
            bound: false,
        }))
    };
    let mut out = Vec::new();
    for spec in &study.figures {
        let mut series = Vec::new();
        for name in &spec.entries {
            series.extend(curve(name)?);
        }
        if series.is_empty() {
            continue;
        }
        let panel = Panel {
            title: spec.title.clone(),
            x_label: "epoch".to_string(),
            y_label: "validation FIT [%]".to_string(),
            series,
        };
        let svg = timeseries_svg(&[panel])?;
        write_atomic(&docs.join("figures").join(&spec.file), svg.as_bytes())?;
        out.push((spec.file.clone(), spec.title.clone()));
    }
    Ok(out)
}

/// One controller of the control day and its summary.
struct ControlRun {
    label: String,
    /// Grid entry of the NMPC's model; `None` for the rule-based policy.
    model: Option<String>,
    summary: serde_json::Value,
}

/// The study's scenario: its text, parsed form, day file path and day text.
fn read_scenario(study: &Study) -> anyhow::Result<(String, Scenario, PathBuf, String)> {
    let text = read_text(&study.scenario_path)?;
    let sc = Scenario::parse(&study.scenario_path, &text)?;
    let day_path =
        study::normalise(&study.scenario_path.parent().unwrap_or(Path::new(".")).join(&sc.day));
    let day_text = read_text(&day_path).context("scenario field `day`")?;
    Ok((text, sc, day_path, day_text))
}

/// Checks the control scenario and its day against the network before any stage runs, so
/// that a bad scenario fails in seconds, not after the grid: the same checks as
/// `cargo xtask control` (fields, one demand column per load, a day of `nmpc.steps_per_day`
/// samples).
fn check_scenario(study: &Study, network: &Network) -> anyhow::Result<()> {
    let (_, sc, day_path, day_text) = read_scenario(study)?;
    let load_ids: Vec<u32> = network.load_ids().iter().map(|id| id.0).collect();
    let design: Vec<f64> = network.loads().map(|(_, s)| s.design_power_kw).collect();
    let day = crate::control::DayProfile::parse(&day_text, &load_ids, &design, sc.steps_per_hour())
        .with_context(|| format!("{}", day_path.display()))?;
    if day.len() != sc.nmpc.steps_per_day {
        anyhow::bail!(
            "{}: the day has {} samples of {} s but `nmpc.steps_per_day` = {}",
            study.scenario_path.display(),
            day.len(),
            sc.tau_s,
            sc.nmpc.steps_per_day
        );
    }
    Ok(())
}

/// The scenario text with `steps` replaced and `day` made absolute, for a profile with its
/// own day length (the copy lives in the unit's directory, away from the day file).
fn scenario_with_steps(
    text: &str,
    path: &Path,
    day_path: &Path,
    steps: usize,
) -> anyhow::Result<String> {
    let mut table: toml::Table =
        toml::from_str(text).with_context(|| format!("{}", path.display()))?;
    let day = std::fs::canonicalize(day_path)
        .with_context(|| format!("{}: cannot resolve", day_path.display()))?;
    table.insert("day".into(), toml::Value::String(day.display().to_string()));
    table.insert("steps".into(), toml::Value::Integer(i64::try_from(steps)?));
    Ok(toml::to_string(&table)?)
}

/// Stage 4: the control day (paper `table:MPCcomp`): the study's control cases (for AROMA:
/// NMPC with PI-GRU30, NMPC with GRU54 and the rule-based policy) on the plant, with the first
/// seed's models of the grid.
fn stage_control(
    run: &mut Run,
    study: &Study,
    inputs: &Inputs,
    grid: &[GridResult],
    docs: &Path,
) -> anyhow::Result<Vec<ControlRun>> {
    let (scenario_text, sc, day_path, day_text) = read_scenario(study)?;
    let steps = study.profile.control_steps;
    let mut runs = Vec::new();
    for case in &study.control {
        let unit_dir = match &case.model {
            Some(name) => match study.entry(name).and_then(|m| first_seed(grid, m)) {
                Some(u) => Some(u.unit.dir.clone()),
                None => continue,
            },
            None => None,
        };
        let mut key = study.profile.key();
        // "control/4": the model is named by its grid unit's directory name (stage, seed and
        // the unit's own key), not its absolute path, so a moved results directory keeps its
        // control days. The key holds inputs, not code: bump the version when a change of the
        // NMPC or of the plant changes the day's results (3: QP screening, which moves the
        // SQP's iterates within its tolerances, and the prediction-error entry; 4: the cost split).
        key.str("control/4")
            .str(&study.network_text)
            .str(&scenario_text)
            .str(&day_text)
            .str(&case.label);
        if let Some(dir) = &unit_dir {
            key.str(&dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default());
        }
        if let Some(n) = steps {
            key.str(&format!("steps {n}"));
        }
        let stage = format!("control-{}", case.model.as_deref().unwrap_or("rule"));
        let controller = if case.model.is_some() {
            crate::control::ControllerKind::Nmpc
        } else {
            crate::control::ControllerKind::Rule
        };
        let unit = run.unit(&stage, key.finish(), |dir| {
            let scenario = match steps {
                Some(n) => {
                    let text =
                        scenario_with_steps(&scenario_text, &study.scenario_path, &day_path, n)?;
                    let path = dir.join("scenario.toml");
                    write_atomic(&path, text.as_bytes())?;
                    path
                }
                None => study.scenario_path.clone(),
            };
            crate::control::control_day(
                &study.network_path,
                &scenario,
                controller,
                unit_dir.as_deref(),
                dir,
            )
        })?;
        runs.push((case.label.clone(), case.model.clone(), unit));
    }
    control_figures(&runs, &inputs.network, &sc, docs)?;
    Ok(runs
        .into_iter()
        .map(|(label, model, unit)| ControlRun { label, model, summary: unit.summary })
        .collect())
}

/// Columns of a trajectory CSV by name, against the hour of the day.
fn trajectory_columns(text: &str, names: &[String], tau_s: f64) -> Vec<Vec<(f64, f64)>> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let idx: Vec<Option<usize>> =
        names.iter().map(|n| header.iter().position(|h| h == n)).collect();
    let mut cols = vec![Vec::new(); names.len()];
    for (k, line) in lines.enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        let t = k as f64 * tau_s / 3600.0;
        for (c, i) in idx.iter().enumerate() {
            if let Some(v) = i.and_then(|i| f.get(i)).and_then(|v| v.parse::<f64>().ok()) {
                cols[c].push((t, v));
            }
        }
    }
    cols
}

type ControlUnits = [(String, Option<String>, Unit)];

fn control_figures(
    runs: &ControlUnits,
    net: &Network,
    sc: &Scenario,
    docs: &Path,
) -> anyhow::Result<()> {
    let steps = runs.iter().filter_map(|(_, _, u)| u.summary["steps"].as_u64()).max().unwrap_or(0);
    let hour = |k: u64| k as f64 * sc.tau_s / 3600.0;
    let bound = |v: &dyn Fn(u64) -> f64| -> Vec<(f64, f64)> {
        (0..=steps).map(|k| (hour(k), v(k))).collect()
    };
    let nm = &sc.nmpc;
    let mut t0s = Vec::new();
    for (label, _, unit) in runs {
        let text = read_text(&unit.dir.join("trajectory.csv"))?;
        let col = trajectory_columns(&text, &["T0s".to_string()], sc.tau_s).remove(0);
        t0s.push(Series { name: label.clone(), points: col, bound: false });
    }
    t0s.push(Series {
        name: format!("bounds {} / {} °C", nm.t0s_min_c, nm.t0s_max_c),
        points: bound(&|_| nm.t0s_min_c),
        bound: true,
    });
    t0s.push(Series { name: String::new(), points: bound(&|_| nm.t0s_max_c), bound: true });
    let mut panels = vec![Panel {
        title: "station supply temperature T0s over the control day".into(),
        x_label: "hour of the day".into(),
        y_label: "°C".into(),
        series: t0s,
    }];
    if let Some((label, _, unit)) = runs.first() {
        let names: Vec<String> = net.load_ids().iter().map(|id| format!("Ts_{id}")).collect();
        let text = read_text(&unit.dir.join("trajectory.csv"))?;
        let mut series: Vec<Series> = trajectory_columns(&text, &names, sc.tau_s)
            .into_iter()
            .zip(&names)
            .map(|(points, name)| Series { name: name.clone(), points, bound: false })
            .collect();
        series.push(Series {
            name: format!("lower bound {} / {} °C", nm.ts_min_night_c, nm.ts_min_day_c),
            points: bound(&|k| nm.ts_min_at(k as usize)),
            bound: true,
        });
        series.push(Series {
            name: format!("upper bound {} °C", nm.ts_max_c),
            points: bound(&|_| nm.ts_max_c),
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

/// The paper's C_p / t_avg / P_loss of table `MPCcomp` for a control case of the AROMA study.
fn paper_control(model: Option<&str>) -> Option<&'static str> {
    match model {
        Some("pi_gru_30") => Some(" [881.4 € / 17 s / 10.4 kW]"),
        Some("gru_54") => Some(" [907.2 € / 40 s / 16.0 kW]"),
        Some("gru_90") => Some(" [intractable: about 180 s per iteration]"),
        None => Some(" [936.8 € / - / 32.0 kW]"),
        Some(_) => None,
    }
}

fn control_section(s: &mut String, study: &Study, runs: &[ControlRun]) {
    if runs.is_empty() {
        return;
    }
    let _ = writeln!(s, "## 4. The control day\n");
    match read_scenario(study) {
        Ok((_, sc, day_path, _)) => {
            let steps = runs.iter().filter_map(|r| r.summary["steps"].as_u64()).max().unwrap_or(0);
            let _ = writeln!(
                s,
                "{} steps of {} s on the `dhs-sim` plant (`{}`, the day `{}`), after {} steps of \
                 rule-based operation; NMPC with N = {}, N_b = {}, {} observer, {} demand \
                 forecast, models of the grid's first seed. Metrics are computed on the \
                 plant.{}\n",
                steps,
                sc.tau_s,
                study.scenario_path.display(),
                day_path.display(),
                sc.prerun.steps,
                sc.nmpc.horizon_steps,
                sc.nmpc.block_steps,
                match sc.observer.kind {
                    crate::control::ObserverKind::OpenLoop => "open-loop",
                    crate::control::ObserverKind::Ekf => "EKF",
                },
                match sc.forecast.kind {
                    crate::control::ForecastKind::Perfect => "perfect",
                    crate::control::ForecastKind::Multiplicative => "multiplicative-error",
                },
                if study.paper {
                    " The paper's numbers in brackets come from its own plant and day, so \
                     compare orderings and relative savings, not euros."
                } else {
                    ""
                }
            );
        }
        Err(e) => {
            let _ = writeln!(s, "(scenario unreadable: {e})\n");
        }
    }
    let _ = writeln!(
        s,
        "| controller | C_p [€] | t_avg [s] | max solve [s] | P_loss [kW] | ground loss [kW] | stored heat change [MWh] | C_p corrected for storage [€] | violation [K·h] | max T_s shortfall [K] |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    for r in runs {
        let f = |k: &str| r.summary[k].as_f64().unwrap_or(f64::NAN);
        let paper = if study.paper { paper_control(r.model.as_deref()) } else { None };
        let _ = writeln!(
            s,
            "| {}{} | {:.2} | {:.3} | {:.3} | {:.1} | {:.1} | {:+.3} | {:.2} | {:.3} | {:.2} |",
            r.label,
            paper.unwrap_or(""),
            f("cost_eur"),
            f("mean_solve_s"),
            f("max_solve_s"),
            f("mean_loss_kw"),
            f("mean_ground_loss_kw"),
            f("stored_heat_change_mwh"),
            f("cost_corrected_eur"),
            f("violation_kh"),
            f("max_ts_shortfall_k"),
        );
    }
    if let Some(rule) = runs.iter().find(|r| r.model.is_none()) {
        let base = rule.summary["cost_eur"].as_f64().unwrap_or(f64::NAN);
        let base_c = rule.summary["cost_corrected_eur"].as_f64().unwrap_or(base);
        let lines: Vec<String> = runs
            .iter()
            .filter(|r| r.model.is_some())
            .map(|r| {
                let c = r.summary["cost_eur"].as_f64().unwrap_or(f64::NAN);
                let cc = r.summary["cost_corrected_eur"].as_f64().unwrap_or(c);
                format!(
                    "{}: {:+.2} % ({:+.2} % after correcting for the heat drawn from storage{})",
                    r.label,
                    100.0 * (c / base - 1.0),
                    100.0 * (cc / base_c - 1.0),
                    if study.paper {
                        format!(
                            ", {:.0} % of the perfect-model reference's -1.5 % on this day",
                            100.0 * (1.0 - cc / base_c) / 0.015
                        )
                    } else {
                        String::new()
                    }
                )
            })
            .collect();
        if !lines.is_empty() {
            let _ = writeln!(
                s,
                "\nCost against the rule-based policy: {}.{}\n",
                lines.join("; "),
                if study.paper {
                    " The paper reports -5.9 % (PI-GRU30) and -3.2 % (GRU54) on its plant; part \
                     of such a saving is heat drawn from the network's storage by the end of the \
                     day, which the corrected column removes. The perfect-model reference \
                     (issue 6) optimised hourly values of T0s offline with an energy-neutral end; \
                     the NMPC re-plans at every 5-minute sample and applies its first value, so \
                     T0s can move 12 times an hour and a corrected saving above 100 % of the \
                     reference is possible (we have not rerun the reference at that resolution)."
                } else {
                    ""
                }
            );
        }
    }
    saving_sources(s, runs);
    let shortfalls: Vec<String> = runs
        .iter()
        .filter(|r| r.model.is_some())
        .filter_map(|r| {
            let k = r.summary["max_ts_shortfall_k"].as_f64()?;
            Some(format!(
                "{} {k:.2} K ({})",
                r.label,
                if k <= TS_SHORTFALL_TOLERANCE_K { "within" } else { "beyond" }
            ))
        })
        .collect();
    if !shortfalls.is_empty() {
        let _ = writeln!(
            s,
            "Largest load supply temperature below its bound on the plant: {}. The NMPC's \
             bounds on T_s are soft and enforced on the model's prediction, so a model error \
             shows up as a small shortfall on the plant (the next table gives each model's \
             error along the day); the tolerance is {TS_SHORTFALL_TOLERANCE_K} K.\n",
            shortfalls.join("; "),
        );
    }
    prediction_table(s, runs);
    let _ = writeln!(s, "![control day](figures/control_day.svg)\n");
}

/// Where each NMPC's cost differs from the rule-based policy's, by the parts of
/// `summary.json` `cost_split_eur` (plant energy balance; `control::metrics` doc).
fn saving_sources(s: &mut String, runs: &[ControlRun]) {
    let Some(rule) = runs.iter().find(|r| r.model.is_none()) else { return };
    let part = |r: &ControlRun, k: &str| r.summary["cost_split_eur"][k].as_f64();
    let mut lines = Vec::new();
    for r in runs.iter().filter(|r| r.model.is_some()) {
        let d = |k: &str| Some(part(r, k)? - part(rule, k)?);
        let (Some(g), Some(t), Some(n), Some(del)) =
            (d("ground_loss"), d("storage_timing"), d("storage_net"), d("delivered"))
        else {
            continue;
        };
        let dg_kw = r.summary["mean_ground_loss_kw"].as_f64().unwrap_or(f64::NAN)
            - rule.summary["mean_ground_loss_kw"].as_f64().unwrap_or(f64::NAN);
        lines.push(format!(
            "{}: {:+.2} € total = ground losses {g:+.2} € ({dg_kw:+.1} kW on average) + timing of \
             the stored heat {t:+.2} € + net heat drawn from storage {n:+.2} € + delivered heat \
             {del:+.2} €",
            r.label,
            g + t + n + del
        ));
    }
    if !lines.is_empty() {
        let _ = writeln!(
            s,
            "Where the difference of cost against the rule-based policy comes from, by the \
             plant's energy balance P0 = delivered + ground loss + change of stored heat, each \
             valued at the price of its sample (`cost_split_eur` in `summary.json`; timing = \
             heat stored while cheap and drawn while expensive, relative to the day's mean \
             price): {}.\n",
            lines.join("; ")
        );
    }
}

/// The models' prediction error along the applied trajectory (`summary.json` `prediction`).
fn prediction_table(s: &mut String, runs: &[ControlRun]) {
    let rows: Vec<(&ControlRun, &serde_json::Value)> = runs
        .iter()
        .filter_map(|r| Some((r, r.summary.get("prediction").filter(|p| !p.is_null())?)))
        .collect();
    let Some((_, first)) = rows.first() else { return };
    let steps: Vec<String> = first["horizon_steps"]
        .as_array()
        .map(|a| a.iter().map(|v| v.to_string()).collect())
        .unwrap_or_default();
    let _ = writeln!(
        s,
        "Prediction error of each NMPC's model along the day it controlled: from every sample \
         the model runs from the state estimate the NMPC got, with the inputs actually applied \
         and the true demands, and its outputs after j steps are compared with the plant's \
         (all loads pooled; bias = model − plant, so a positive T_s bias means the model \
         expects warmer supply than the plant delivers and its NMPC under-heats).\n"
    );
    let steps = steps.join(" / ");
    let _ = writeln!(
        s,
        "| model | T_s RMS [K] after {steps} steps | T_s bias [K] after {steps} steps | T0r RMS over the horizon [K] |\n|---|---|---|---|"
    );
    let cells = |v: &serde_json::Value, sign: bool| -> String {
        v.as_array()
            .map(|a| {
                a.iter()
                    .map(|x| match x.as_f64() {
                        Some(x) if sign => format!("{x:+.2}"),
                        Some(x) => format!("{x:.2}"),
                        None => "–".into(),
                    })
                    .collect::<Vec<_>>()
                    .join(" / ")
            })
            .unwrap_or_default()
    };
    for (r, p) in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.2} |",
            r.label,
            cells(&p["ts_rms_k"], false),
            cells(&p["ts_bias_k"], true),
            p["t0r_rms_horizon_k"].as_f64().unwrap_or(f64::NAN)
        );
    }
    let _ = writeln!(s);
}

/// Largest shortfall of a load supply temperature below its lower bound on the plant that the
/// control day accepts (issue 6: "no plant violation of the 70/65 C supply bounds beyond a
/// documented tolerance"), K.
const TS_SHORTFALL_TOLERANCE_K: f64 = 0.5;

#[cfg(test)]
mod tests;
