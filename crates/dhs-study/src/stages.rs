//! Stages 1 and 2 of `reproduce-paper` (the network and the identification data sets, whose
//! simulation [`write_data_set`] stage 3d repeats on its own network) and the
//! figures of stage 3 (validation FIT against epoch, and the study's `[traces]`: measured and
//! free-run predicted outputs on the test split). The grid itself is [`super::grid`], the
//! control day [`super::control_stage`], speed [`super::speed`].

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Context;
use dhs_graph::{OrientedGraph, ReducedGraph};
use dhs_sim::{Dataset, generate_mprbs};
use serde::Serialize;
use study_runner::Unit;

use super::code::{Stage, key, text_hash};
use super::grid::{GridResult, first_seed};
use super::study::{Profile, Study};
use super::summary::{DataSummary, NetworkSummary};
use super::{Inputs, Run};
use crate::figures::{Panel, Series, timeseries_svg};
use crate::fsutil::{read_text, write_atomic};
use crate::generate_data::meta_json;

/// Stage 1: the network, its oriented and reduced graphs as text, JSON, DOT and SVG.
pub(crate) fn stage_network(
    run: &mut Run,
    study: &Study,
    inputs: &Inputs,
    key: u64,
    docs: &Path,
) -> anyhow::Result<Unit<NetworkSummary>> {
    let net = &inputs.network;
    let unit = run.unit(Stage::Network, "network", key, |dir| {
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
        Ok(NetworkSummary {
            network: study.network_path.display().to_string(),
            nodes: net.nodes().len(),
            loads: net.load_ids().len(),
            pipes: net.pipes().len(),
            supply_length_m: net.pipes().iter().map(|p| p.length_m).sum::<f64>(),
            reduced_edges: reduced.edges().iter().map(|&(i, j)| [i.0, j.0]).collect(),
            delayed_edges: reduced.delayed_edges().iter().map(|&(i, j)| [i.0, j.0]).collect(),
            order: reduced.order().iter().map(|id| id.0).collect(),
            distances_m: reduced.distances_m().map(|(id, d)| (id.to_string(), d)).collect(),
        })
    })?;
    let svg = read_text(&unit.dir.join("graphs.svg"))?;
    write_atomic(
        &docs.join("figures").join(format!("{}_graphs.svg", study.slug())),
        svg.as_bytes(),
    )?;
    Ok(unit)
}

/// The inputs of the network unit.
#[derive(Serialize)]
struct NetworkSpec<'a> {
    profile: &'a str,
    network: String,
}

/// The key of the network stage: the profile and the network text's hash.
pub(crate) fn network_key(profile: &Profile, network_text: &str) -> u64 {
    key(Stage::Network, &NetworkSpec { profile: profile.name, network: text_hash(network_text) })
}

/// The inputs of a data unit (stage 2, and the fidelity stage's data on its own network).
#[derive(Serialize)]
pub(crate) struct DataSpec<'a> {
    pub(crate) profile: &'a str,
    /// Hash of the network text simulated.
    pub(crate) network: String,
    /// Hash of the MPRBS config text.
    pub(crate) mprbs: String,
    pub(crate) samples: usize,
    pub(crate) seed: u64,
}

impl DataSpec<'_> {
    /// The spec of the study's MPRBS experiment on the network of text `network_text`.
    pub(crate) fn new<'a>(
        profile: &'a Profile,
        network_text: &str,
        mprbs_text: &str,
    ) -> DataSpec<'a> {
        DataSpec {
            profile: profile.name,
            network: text_hash(network_text),
            mprbs: text_hash(mprbs_text),
            samples: profile.data_samples,
            seed: profile.data_seed,
        }
    }
}

/// The key of the data stage (pinned by a test, like [`super::grid::grid_key`]).
pub(crate) fn data_key(profile: &Profile, network_text: &str, mprbs_text: &str) -> u64 {
    key(Stage::Data, &DataSpec::new(profile, network_text, mprbs_text))
}

/// Stage 2: the MPRBS identification data set (paper Section 5.1, data collection), its
/// first half, their metadata and a figure of the inputs and outputs.
pub(crate) fn stage_data(
    run: &mut Run,
    study: &Study,
    inputs: &Inputs,
    key: u64,
    docs: &Path,
) -> anyhow::Result<Unit<DataSummary>> {
    let unit = run.unit(Stage::Data, "data", key, |dir| {
        write_data_set(
            dir,
            study,
            inputs,
            &inputs.network,
            &study.network_path,
            study.committed_data.as_deref(),
        )
    })?;
    let svg = read_text(&unit.dir.join("mprbs.svg"))?;
    write_atomic(
        &docs.join("figures").join(format!("{}_mprbs.svg", study.slug())),
        svg.as_bytes(),
    )?;
    Ok(unit)
}

/// The study's MPRBS experiment (its config, the profile's samples and data seed) simulated
/// on `net` (read from `network_path`) into `dir`: `mprbs.csv`, its first half
/// `mprbs_half.csv`, `mprbs.meta.json` and `mprbs.svg` (the first week). Returns its summary;
/// `committed`: a data set this one should equal byte for byte.
pub(crate) fn write_data_set(
    dir: &Path,
    study: &Study,
    inputs: &Inputs,
    net: &dhs_graph::Network,
    network_path: &Path,
    committed: Option<&Path>,
) -> anyhow::Result<DataSummary> {
    let profile = &study.profile;
    let ds = generate_mprbs(net, &inputs.mprbs, profile.data_samples, profile.data_seed)?;
    let csv = crate::csvio::format_dataset(&ds);
    write_atomic(&dir.join("mprbs.csv"), csv.as_bytes())?;
    let half_rows = ds.n_rows() / 2;
    let half: String = csv.lines().take(half_rows + 1).flat_map(|l| [l, "\n"]).collect();
    write_atomic(&dir.join("mprbs_half.csv"), half.as_bytes())?;
    let meta = meta_json(
        net,
        &ds,
        &network_path.display().to_string(),
        &study.mprbs_path.display().to_string(),
        &inputs.mprbs,
        profile.data_seed,
    );
    write_atomic(&dir.join("mprbs.meta.json"), serde_json::to_string_pretty(&meta)?.as_bytes())?;
    write_atomic(&dir.join("mprbs.svg"), data_figure(&ds, 7.0)?.as_bytes())?;
    // The committed data set must be this one (same network, config, samples, seed).
    let committed = committed.and_then(|p| std::fs::read_to_string(p).ok());
    let matches_committed = committed.as_deref().map(|c| c == csv);
    let stats = crate::csvio::column_stats(&ds);
    let pipes = serde_json::from_value(meta["pipes"].clone()).context("mprbs.meta.json `pipes`")?;
    Ok(DataSummary {
        samples: ds.n_rows(),
        half_samples: half_rows,
        seed: profile.data_seed,
        tau_s: inputs.mprbs.sim.tau_s,
        columns: stats
            .into_iter()
            .map(|(name, [mean, std, min, max])| {
                (name, super::summary::ColumnStats { mean, std, min, max })
            })
            .collect::<BTreeMap<_, _>>(),
        column_order: ds.columns.clone(),
        pipes,
        unmet_kwh: ds.unmet_kwh,
        demand_kwh: ds.demand_kwh,
        simulated_s: ds.simulated_s,
        matches_committed,
    })
}

/// Most loads whose signals the data figure draws.
pub(crate) const MAX_PLOTTED_LOADS: usize = 6;

/// Inputs and outputs of the first `days` of a data set, one panel per signal family (on a
/// network of more than [`MAX_PLOTTED_LOADS`] loads, that many of them).
fn data_figure(ds: &Dataset, days: f64) -> anyhow::Result<String> {
    let col = |name: &str| ds.columns.iter().position(|c| c == name);
    let width = ds.columns.len();
    let t_idx = col("time_s").context("data set has no time_s column")?;
    let rows = (0..ds.n_rows())
        .take_while(|&r| ds.values[r * width + t_idx] - ds.values[t_idx] <= days * 86400.0);
    let rows: Vec<usize> = rows.collect();
    // Loads whose signals are drawn: all of them, or on a network of many loads
    // MAX_PLOTTED_LOADS spread evenly over the file order (a figure of hundreds of curves is
    // unreadable and megabytes large).
    let mut load_ids: Vec<&str> = ds.columns.iter().filter_map(|c| c.strip_prefix("Ts_")).collect();
    if load_ids.len() > MAX_PLOTTED_LOADS {
        let n = load_ids.len();
        load_ids = (0..MAX_PLOTTED_LOADS)
            .map(|i| load_ids[i * (n - 1) / (MAX_PLOTTED_LOADS - 1)])
            .collect();
    }
    let drawn = |c: &str| c.rsplit_once('_').is_none_or(|(_, id)| load_ids.contains(&id));
    let series = |prefix: &str, exact: bool| -> Vec<Series> {
        ds.columns
            .iter()
            .enumerate()
            .filter(|(_, c)| if exact { c.as_str() == prefix } else { c.starts_with(prefix) })
            .filter(|(_, c)| exact || drawn(c))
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

/// Columns of a CSV by header name, parsed as numbers, each against the row index (rows
/// where a column is empty or not a number are left out of that column).
pub(crate) fn csv_columns(text: &str, names: &[&str]) -> anyhow::Result<Vec<Vec<(usize, f64)>>> {
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    let header = reader.headers().context("CSV header")?.clone();
    let idx: Vec<Option<usize>> =
        names.iter().map(|n| header.iter().position(|h| h == *n)).collect();
    let mut cols = vec![Vec::new(); names.len()];
    for (k, record) in reader.records().enumerate() {
        let record = record.with_context(|| format!("CSV row {}", k + 1))?;
        for (c, i) in idx.iter().enumerate() {
            if let Some(v) = i.and_then(|i| record.get(i)).and_then(|v| v.parse::<f64>().ok()) {
                cols[c].push((k, v));
            }
        }
    }
    Ok(cols)
}

/// Validation FIT against epoch for the first seed of each model of every figure of the study
/// (the paper's Figures 6 and 8).
pub(crate) fn grid_figures(
    study: &Study,
    grid: &[GridResult],
    docs: &Path,
) -> anyhow::Result<Vec<(String, String)>> {
    let curve = |name: &str| -> anyhow::Result<Option<Series>> {
        let Some(m) = study.entry(name) else { return Ok(None) };
        let Some(r) = first_seed(grid, m) else { return Ok(None) };
        let path = r.unit.dir.join("history.csv");
        let cols = csv_columns(&read_text(&path)?, &["epoch", "val_fit"])
            .with_context(|| path.display().to_string())?;
        let epochs: BTreeMap<usize, f64> = cols[0].iter().copied().collect();
        let points = cols[1].iter().filter_map(|(k, v)| Some((*epochs.get(k)?, *v))).collect();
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

/// The study's `[traces]` figure: for every signal and grid entry (its first seed) the
/// measured signal and the model's free-run prediction over the test split (the first `days`
/// of it when the study says so), against the day of the test split (samples after the
/// model's washout; the free run starts at the split's first sample). Returns its (file, caption).
pub(crate) fn trace_figure(
    study: &Study,
    grid: &[GridResult],
    data_csv: &Path,
    docs: &Path,
) -> anyhow::Result<Option<(String, String)>> {
    let Some(spec) = &study.traces else { return Ok(None) };
    let table = crate::train::read_table(data_csv)?;
    // Per entry: (label, seed, tau_s, washout, test rows' predictions and measurements of
    // every signal).
    let mut runs = Vec::new();
    for name in &spec.entries {
        let Some(m) = study.entry(name) else { continue };
        let Some(r) = first_seed(grid, m) else { continue };
        let loaded = crate::evaluate::read_model(&r.unit.dir)?;
        let ctx = || r.unit.dir.display().to_string();
        let file = loaded.file();
        let rows = loaded.split().and_then(|s| s.block("test")).context("no split")?;
        let washout = loaded.washout().context("no washout")?;
        let (u, y) = pi_rnn::normalised_io(file, &table, rows.clone()).with_context(ctx)?;
        let (_, mut pred) =
            pi_rnn::free_run_metrics(loaded.normalised(), &file.outputs, &u, &y, washout)
                .with_context(ctx)?;
        file.normalization(&file.outputs)?.denormalize_in_place(&mut pred);
        let n_y = file.outputs.len();
        let mut columns = Vec::new();
        for signal in &spec.signals {
            let j = file.outputs.iter().position(|o| o == signal).with_context(|| {
                format!("`[traces]`: `{signal}` is not an output of grid entry `{name}`")
            })?;
            let measured = table.signal(signal, rows.start + washout..rows.end)?;
            let predicted: Vec<f64> =
                pred.chunks_exact(n_y).skip(washout).map(|row| row[j]).collect();
            columns.push((measured, predicted));
        }
        runs.push((study.grid[m].label.clone(), r.seed, file.tau_s, washout, columns));
    }
    if runs.is_empty() {
        return Ok(None);
    }
    let mut panels = Vec::new();
    for (si, signal) in spec.signals.iter().enumerate() {
        for (label, seed, tau_s, washout, columns) in &runs {
            let day = |k: usize| (k + washout) as f64 * tau_s / 86_400.0;
            let (measured, predicted) = &columns[si];
            let shown = |k: &usize| spec.days.is_none_or(|d| day(*k) - day(0) <= d);
            let line = |name: &str, v: &[f64]| Series {
                name: name.to_string(),
                points: v
                    .iter()
                    .enumerate()
                    .take_while(|(k, _)| shown(k))
                    .map(|(k, &x)| (day(k), x))
                    .collect(),
                bound: false,
            };
            let unit = if signal.starts_with('q') { "kg/s" } else { "°C" };
            panels.push(Panel {
                title: format!("{signal}, {label} (seed {seed}), test split"),
                x_label: "day of the test split".into(),
                y_label: unit.into(),
                series: vec![line("measured", measured), line("free-run prediction", predicted)],
            });
        }
    }
    let svg = timeseries_svg(&panels)?;
    write_atomic(&docs.join("figures").join(&spec.file), svg.as_bytes())?;
    Ok(Some((spec.file.clone(), spec.title.clone())))
}
