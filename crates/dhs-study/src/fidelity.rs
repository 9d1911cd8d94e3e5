//! Stage 3d of `reproduce-paper`: plant fidelity. Grid entries identified again on the data of
//! a second plant of the same topology (for AROMA, `configs/aroma_walls.toml`: the same
//! network with the heat capacity of its steel pipe walls), beside the same models on the
//! study's plant (the grid's units of the same seeds) and the paper's numbers.
//!
//! The study's `[fidelity]` names the network, a label and grid entries trained on the full
//! data. The fidelity network must have the study network's node ids and kinds and its pipes'
//! from/to list in order (checked at the start, an error names the differing node or pipe):
//! the train configs build their model wiring from the study's network (`check_entry`), which
//! then describes the fidelity plant's signals as well.
//!
//! Units: `fidelity-data` simulates the study's MPRBS experiment (config, samples and seed of
//! stage 2, by stage 2's code) on the fidelity network and records how far every model input
//! and output is from stage 2's data set row by row; it is keyed by the fidelity network
//! text, the MPRBS config, samples, seed and stage 2's key. `fidelity-<entry>-seed<K>` trains
//! the entry's config with the grid's budget on that data set for each of the profile's
//! first `fidelity_seeds` seeds, keyed like a grid unit plus the fidelity network text and
//! the fidelity data key. Trainings run in parallel with the grid's helper; a `--shard` takes
//! its share by their position in the study's plan (`super::plan`).

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, bail};
use dhs_graph::Network;

use super::code::{Stage, key, text_hash};
use super::grid::{
    GridBudget, GridResult, Planned, TrainSpec, check_entry, grid_train_jobs, train_units,
};
use super::stages::DataSpec;
use super::stages::write_data_set;
use super::study::{Profile, Study};
use super::summary::{ColumnDifference, FidelityDataSummary};
use super::{Inputs, Run, shown};
use crate::train::{mean_std, read_table};
use serde::Serialize;
use study_runner::Shard;
use study_runner::Unit;

/// What stage 3d produced: its data unit and one trained unit per (entry, seed).
pub(crate) struct FidelityRun {
    pub(crate) data: Unit<FidelityDataSummary>,
    /// `model` is the entry's position in the study's grid.
    pub(crate) results: Vec<GridResult>,
}

/// Checks that `fidelity` has the node ids and kinds of `study` and the same pipes (from, to)
/// in the same order; the error names the first differing node or pipe and both files.
pub(crate) fn check_topology(
    study: &Network,
    study_path: &Path,
    fidelity: &Network,
    fidelity_path: &Path,
) -> anyhow::Result<()> {
    let (a, b) = (study_path.display(), fidelity_path.display());
    let ctx = || {
        format!(
            "`[fidelity]` network {b}: the train configs' model wiring comes from the study's \
             network {a}, so the two need the same nodes and pipes"
        )
    };
    for n in study.nodes() {
        match fidelity.node(n.id) {
            None => bail!("{}: node {} ({}) of {a} is missing", ctx(), n.id.0, n.kind.as_str()),
            Some(m) if m.kind.as_str() != n.kind.as_str() => bail!(
                "{}: node {} is a {} in {a} and a {} in {b}",
                ctx(),
                n.id.0,
                n.kind.as_str(),
                m.kind.as_str()
            ),
            Some(_) => {}
        }
    }
    if let Some(m) = fidelity.nodes().iter().find(|m| study.node(m.id).is_none()) {
        bail!("{}: node {} ({}) of {b} is not in {a}", ctx(), m.id.0, m.kind.as_str());
    }
    let ends = |net: &Network| -> Vec<(u32, u32)> {
        net.pipes().iter().map(|p| (p.from.0, p.to.0)).collect()
    };
    let (pa, pb) = (ends(study), ends(fidelity));
    for (i, (x, y)) in pa.iter().zip(&pb).enumerate() {
        if x != y {
            bail!(
                "{}: pipe {} is {} -> {} in {a} and {} -> {} in {b}",
                ctx(),
                i + 1,
                x.0,
                x.1,
                y.0,
                y.1
            );
        }
    }
    if pa.len() != pb.len() {
        let (longer, file) = if pa.len() > pb.len() { (&pa, &a) } else { (&pb, &b) };
        let (from, to) = longer[pa.len().min(pb.len())];
        bail!(
            "{}: {a} has {} pipes, {b} {}; pipe {} ({from} -> {to}) is only in {file}",
            ctx(),
            pa.len(),
            pb.len(),
            pa.len().min(pb.len()) + 1
        );
    }
    Ok(())
}

/// Checks the study's `[fidelity]` (if any) before anything runs: its network parses and has
/// the study network's topology ([`check_topology`]), and every entry's train config passes
/// [`check_entry`] (the study's network, the full data). Returns the parsed fidelity network.
pub(crate) fn check(study: &Study, data_rows: usize) -> anyhow::Result<Option<Network>> {
    let Some(f) = &study.fidelity else { return Ok(None) };
    let net = Network::from_toml_str(&f.network_text)
        .with_context(|| format!("`[fidelity]` network {}", f.network_path.display()))?;
    let study_net = Network::from_toml_str(&study.network_text)
        .with_context(|| study.network_path.display().to_string())?;
    check_topology(&study_net, &study.network_path, &net, &f.network_path)?;
    for name in &f.entries {
        let m = study.entry(name).with_context(|| format!("`[fidelity]`: `{name}`"))?;
        check_entry(&study.grid[m], study, data_rows).context("`[fidelity]`")?;
    }
    Ok(Some(net))
}

/// The inputs of the fidelity data unit: the data spec of stage 2 on the fidelity network,
/// and stage 2's key (the data set the differences are taken against).
#[derive(Serialize)]
struct FidelityDataSpec<'a> {
    data: DataSpec<'a>,
    reference: String,
}

/// The key of the fidelity data unit (pinned by a test, like [`super::grid::grid_key`]).
pub(crate) fn fidelity_data_key(
    profile: &Profile,
    fidelity_network_text: &str,
    mprbs_text: &str,
    data_key: u64,
) -> u64 {
    let spec = FidelityDataSpec {
        data: DataSpec::new(profile, fidelity_network_text, mprbs_text),
        reference: format!("{data_key:016x}"),
    };
    key(Stage::FidelityData, &spec)
}

/// The key of one fidelity training unit: the fields of a grid unit's key (entry name, config
/// text, the study's network text, which the wiring comes from, the seed and the budget) with
/// the fidelity network text and the fidelity data key.
pub(crate) fn fidelity_key(
    name: &str,
    config_text: &str,
    network_text: &str,
    fidelity_network_text: &str,
    fidelity_data_key: u64,
    seed: u64,
    budget: &GridBudget,
) -> u64 {
    let spec = TrainSpec {
        entry: Some(name.to_string()),
        plant_network: Some(text_hash(fidelity_network_text)),
        ..TrainSpec::new(config_text, network_text, fidelity_data_key, seed, budget)
    };
    key(Stage::Fidelity, &spec)
}

/// Mean and largest absolute difference of every column of `names` between two data sets of
/// the same rows.
fn differences(
    a: &pi_rnn::Table,
    b: &pi_rnn::Table,
    names: &[String],
) -> anyhow::Result<Vec<(String, ColumnDifference)>> {
    if a.n_rows() != b.n_rows() {
        bail!("the data sets have {} and {} rows", a.n_rows(), b.n_rows());
    }
    names
        .iter()
        .map(|name| {
            let (x, y) = (a.signal(name, 0..a.n_rows())?, b.signal(name, 0..b.n_rows())?);
            let d: Vec<f64> = x.iter().zip(&y).map(|(p, q)| (p - q).abs()).collect();
            let mean_abs = d.iter().sum::<f64>() / d.len().max(1) as f64;
            let max_abs = d.iter().copied().fold(0.0, f64::max);
            Ok((name.clone(), ColumnDifference { mean_abs, max_abs }))
        })
        .collect()
}

/// The units of stage 3d: the fidelity data unit's key and every (entry, fidelity seed)
/// training, entry by entry (study order of `[fidelity] entries`) then seed; `None` without
/// a `[fidelity]`.
pub(crate) fn plan(study: &Study, data_key: u64) -> Option<(u64, Vec<Planned>)> {
    let f = study.fidelity.as_ref()?;
    let profile = &study.profile;
    let dkey = fidelity_data_key(profile, &f.network_text, &study.mprbs_text, data_key);
    let mut units = Vec::new();
    for m in f.entries.iter().filter_map(|name| study.entry(name)) {
        let entry = &study.grid[m];
        for &seed in &profile.fidelity_seeds {
            units.push(Planned {
                model: m,
                seed,
                unit: format!("fidelity-{}-seed{seed}", entry.name),
                key: fidelity_key(
                    &entry.name,
                    &entry.config_text,
                    &study.network_text,
                    &f.network_text,
                    dkey,
                    seed,
                    &entry.budget(&profile.grid),
                ),
            });
        }
    }
    Some((dkey, units))
}

/// Stage 3d (module doc): the data unit `dkey` and the planned trainings this run (or
/// shard) runs. `data_csv`: stage 2's data set.
pub(crate) fn stage_fidelity(
    run: &mut Run,
    study: &Study,
    inputs: &Inputs,
    (dkey, planned): (u64, &[Planned]),
    data_csv: &Path,
    shard: Option<Shard>,
) -> anyhow::Result<Option<FidelityRun>> {
    let Some(net) = check(study, study.profile.data_samples)? else { return Ok(None) };
    let Some(f) = &study.fidelity else { return Ok(None) };
    let data = run.unit(Stage::FidelityData, "fidelity-data", dkey, |dir| {
        let summary = write_data_set(dir, study, inputs, &net, &f.network_path, None)?;
        let loads: Vec<u32> = inputs.network.load_ids().iter().map(|id| id.0).collect();
        let mut names = dhs_signals::model_inputs(&loads);
        names.extend(dhs_signals::model_outputs(&loads));
        let difference =
            differences(&read_table(data_csv)?, &read_table(&dir.join("mprbs.csv"))?, &names)
                .context("fidelity data set against stage 2's")?;
        Ok(FidelityDataSummary {
            network: f.network_path.display().to_string(),
            data: summary,
            difference,
        })
    })?;
    let picked: Vec<&Planned> = planned.iter().filter(|p| run.runs(&p.unit, shard)).collect();
    let jobs = grid_train_jobs(study, &picked);
    let fidelity_csv = data.dir.join("mprbs.csv");
    let units = train_units(run, Stage::Fidelity, &study.profile.grid, &fidelity_csv, &jobs)?;
    let mut results = Vec::with_capacity(units.len());
    for (p, unit) in picked.into_iter().zip(units) {
        let (model, seed) = (p.model, p.seed);
        eprintln!(
            "[fidelity] {} seed {seed}: {} in {:.1} s, test FIT {:.2} %",
            study.grid[model].name,
            super::outcome(&unit),
            unit.seconds,
            unit.summary.fit
        );
        run.record("fidelity", &unit);
        results.push(GridResult { model, seed, unit });
    }
    Ok(Some(FidelityRun { data, results }))
}

/// (mean, sample std) of the test FIT over the units of grid model `m` whose seed is in `seeds`.
fn fit_stat(results: &[GridResult], m: usize, seeds: &[u64]) -> Option<(f64, f64)> {
    let v: Vec<f64> = results
        .iter()
        .filter(|r| r.model == m && seeds.contains(&r.seed))
        .map(|r| r.unit.summary.fit)
        .collect();
    (!v.is_empty()).then(|| mean_std(&v))
}

/// The differences of one signal family (`Ts_` for every load's supply temperature).
struct Family {
    /// Mean over the family's columns of their mean absolute difference.
    mean: f64,
    /// Largest single difference in any of its columns.
    max: f64,
    /// Each column's mean absolute difference.
    per_column: Vec<(String, f64)>,
}

/// The differences of the columns whose name starts with `prefix` (`T0r` names one column).
fn family_difference(diff: &[(String, ColumnDifference)], prefix: &str) -> Option<Family> {
    let cols: Vec<&(String, ColumnDifference)> =
        diff.iter().filter(|(n, _)| n.starts_with(prefix)).collect();
    if cols.is_empty() {
        return None;
    }
    Some(Family {
        mean: cols.iter().map(|(_, d)| d.mean_abs).sum::<f64>() / cols.len() as f64,
        max: cols.iter().map(|(_, d)| d.max_abs).fold(0.0, f64::max),
        per_column: cols.iter().map(|(n, d)| (n.clone(), d.mean_abs)).collect(),
    })
}

/// Section 3d of `results.md`: the entries' test FIT on both plants and the paper's, the
/// PI-minus-standard gaps of the study's `compare` pairs among them, and how far the two data
/// sets are apart.
pub(crate) fn fidelity_section(
    s: &mut String,
    study: &Study,
    grid: &[GridResult],
    fidelity: Option<&FidelityRun>,
) {
    let (Some(f), Some(run)) = (&study.fidelity, fidelity) else { return };
    let b = &study.profile.grid;
    let seeds = &study.profile.fidelity_seeds;
    let _ = writeln!(s, "## 3d. Plant fidelity: the grid on {}\n", f.label);
    let _ = writeln!(
        s,
        "The grid entries below, identified again on the data of a second plant, {} (`{}`): the \
         MPRBS experiment of section 2 (same config, {} samples, seed {}) simulated on it, the \
         same train configs and budget (at most {} epochs{}), {} seed(s) {:?}. The model wiring \
         comes from the study's network `{}`, whose node ids, node kinds and pipes the second \
         network shares (checked). The first FIT column is the grid's units of the same seeds \
         (section 3). Test FIT in free run, mean ± std over seeds, %{}.\n",
        f.label,
        shown(&f.network_path),
        run.data.summary.data.samples,
        run.data.summary.data.seed,
        b.epochs,
        b.patience.map_or(String::new(), |n| format!(", patience {n}")),
        seeds.len(),
        seeds,
        shown(&study.network_path),
        if study.paper.is_some() {
            "; the paper's from its Modelica plant (Tables 2-3)"
        } else {
            ""
        },
    );
    let diff = &run.data.summary.difference;
    let inputs: Vec<&(String, ColumnDifference)> =
        diff.iter().filter(|(n, _)| n == "T0s" || n.starts_with("P_")).collect();
    let input_max = inputs.iter().map(|(_, d)| d.max_abs).fold(0.0, f64::max);
    let mut sentence = if input_max == 0.0 {
        "Both data sets have the same inputs (T0s and every P_i, row by row).".to_string()
    } else {
        format!("The inputs of the two data sets differ by up to {input_max:.3} (T0s, P_i).")
    };
    if let Some(ts) = family_difference(diff, "Ts_") {
        let list: Vec<String> =
            ts.per_column.iter().map(|(n, d)| format!("{n} {d:.3} K")).collect();
        let (mean, max) = (ts.mean, ts.max);
        let _ = write!(
            sentence,
            " On them the load supply temperatures Ts_i of the two plants differ by {mean:.3} K \
             on average (mean absolute difference over the samples, averaged over the loads: {}), \
             at most {max:.3} K",
            list.join(", ")
        );
        if let Some(t0r) = family_difference(diff, "T0r") {
            let _ = write!(
                sentence,
                "; the station return temperature T0r by {:.3} K on average, at most {:.3} K",
                t0r.mean, t0r.max
            );
        }
        sentence.push('.');
    }
    let _ = writeln!(s, "{sentence}\n");
    let here = format!("{} (section 3)", study.name);
    let _ = writeln!(
        s,
        "| model | n_x | test FIT, {here} | test FIT, {} | paper |\n|---|---|---|---|---|",
        f.label
    );
    let pm = |v: Option<(f64, f64)>| {
        v.map_or("not run".to_string(), |(a, sd)| format!("{a:.1} ± {sd:.1}"))
    };
    let n_x = |m: usize| {
        run.results
            .iter()
            .chain(grid)
            .find(|r| r.model == m)
            .map_or("-".to_string(), |r| r.unit.summary.n_x.to_string())
    };
    for name in &f.entries {
        let Some(m) = study.entry(name) else { continue };
        let paper = study.paper_model(name);
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} |",
            study.grid[m].label,
            n_x(m),
            pm(fit_stat(grid, m, seeds)),
            pm(fit_stat(&run.results, m, seeds)),
            paper.map_or("–".to_string(), |p| format!("{:.1} ± {:.1}", p.fit[0], p.fit[1])),
        );
    }
    let in_stage = |n: &String| f.entries.contains(n);
    let pairs: Vec<&[String; 2]> =
        study.compare.iter().filter(|[pi, st]| in_stage(pi) && in_stage(st)).collect();
    if !pairs.is_empty() {
        let _ = writeln!(
            s,
            "\nPI model minus the standard model of the same size (difference of the mean test \
             FITs above, points):\n\n| pair | {here} | {} | paper |\n|---|---|---|---|",
            f.label
        );
        let gap = |results: &[GridResult], pi: &str, st: &str| -> String {
            let mean = |n: &str| study.entry(n).and_then(|m| fit_stat(results, m, seeds));
            match (mean(pi), mean(st)) {
                (Some(a), Some(c)) => format!("{:+.1}", a.0 - c.0),
                _ => "not run".to_string(),
            }
        };
        for [pi, st] in pairs {
            let paper = match (study.paper_model(pi), study.paper_model(st)) {
                (Some(a), Some(c)) => format!("{:+.1}", a.fit[0] - c.fit[0]),
                _ => "–".to_string(),
            };
            let _ = writeln!(
                s,
                "| {pi} − {st} | {} | {} | {paper} |",
                gap(grid, pi, st),
                gap(&run.results, pi, st)
            );
        }
    }
    let _ = writeln!(s);
    if study.profile.name == "quick" {
        let _ = writeln!(
            s,
            "The quick profile trains far fewer epochs and one seed; the FITs are below their \
             converged values on both plants.\n"
        );
    }
}
