//! `cargo xtask reproduce-paper [--quick] [--study FILE] [--out DIR] [--docs DIR] [--force]
//! [--shard i/n] [--stale refuse|flag|redo]`:
//! the paper's experiments from one command, with `results.md` and `figures/*.svg`.
//!
//! What runs is a study (`configs/reproduce/aroma.toml` by default, `study`): the network,
//! the MPRBS experiment, the identification grid, the control scenario, the budgets of the
//! quick and full profiles and the paper's reference numbers. The run is a sequence of stages
//! (paper order): 1. the network and its reduced graph, 2. the identification data sets
//! (`stages`), 3. the identification grid (`grid`), 3a. the model selection
//! (`selection`), 3b. the physics-informed loss against the grid's model without it
//! (`physics`), 3c. the linear baselines (`linear`), 3d. plant fidelity: grid entries
//! identified on the data of a higher-fidelity plant of the same topology (`fidelity`),
//! 4. the control day
//! (`control_stage`), 4b. the robustness of the supply-temperature bound over every seed
//! and observer (`robustness`), 5. speed (the criterion benchmarks found on disk and the run's own
//! timings, `speed`). The `plan` lists every unit of every stage before any runs; each
//! unit lives in the store of the study engine (`study_runner::Store`): keyed by the canonical
//! JSON of its job spec (content hashes of config texts, profile, upstream keys), built in a
//! temporary directory and moved into place when complete, with a typed summary (`summary`)
//! and its provenance (git revision, dirty work tree, the stage's code fingerprint, `code`).
//! A re-run skips units done by the current code, `--stale` decides about units of other
//! code, `--force` redoes them, an interrupt loses at most the running units. The manifest
//! (`OUT/manifest.json`) records git revision, host, code fingerprints, config hashes, seeds,
//! and every unit's timing and provenance; `report` writes `results.md`, stating under every
//! section the revisions its numbers come from.
//!
//! The full profile writes `docs/results.md` and `docs/figures/`; the quick profile writes
//! them into `OUT/docs/` (default `results/quick/docs/`), so a quick run leaves the committed
//! documents alone. `--docs DIR` chooses the directory for either.

mod code;
mod control_stage;
mod fidelity;
mod grid;
mod linear;
mod manifest;
pub mod merge;
mod plan;
pub use merge::merge_results;
mod physics;
mod report;
mod robustness;
mod season;
mod selection;
mod speed;
mod stages;
mod study;
mod summary;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use dhs_graph::Network;
use dhs_sim::MprbsConfig;

// The user commands' modules (`dhs_cli`), imported under their names: `crate::control`,
// `crate::train`, … to the stages.
use dhs_cli::{control, csvio, evaluate, figures, fsutil, generate_data, graph, hash, train};

use crate::fsutil::{read_text, write_atomic};
use crate::generate_data::read_mprbs_config;
use code::Stage;
use grid::run_grid;
use manifest::Manifest;
use study::Study;
use study_runner::{Fingerprint, GitState, Plan, Store, Unit, UnitRecord, UnitState};
pub use study_runner::{Shard, StalePolicy};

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
    /// Where `results.md` and `figures/` go (default: `docs` for the full profile, `OUT/docs`
    /// for the quick one).
    #[arg(long)]
    pub docs: Option<PathBuf>,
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
    /// What to do with a done unit computed by code other than this build (another code
    /// fingerprint of its stage, or none recorded): `redo` computes it again, `flag` uses it
    /// and marks it in the manifest and the document, `refuse` stops with an error naming it.
    #[arg(long, default_value = "redo")]
    pub stale: StalePolicy,
}

impl ReproduceArgs {
    /// The defaults of the command line: the quick or full profile of the default study,
    /// results in `results/<profile>`, documents in `docs` (full) or `results/quick/docs`.
    pub fn new(quick: bool) -> ReproduceArgs {
        ReproduceArgs {
            quick,
            study: PathBuf::from(study::DEFAULT_STUDY),
            out: None,
            docs: None,
            criterion: None,
            force: false,
            shard: None,
            stale: StalePolicy::Redo,
        }
    }
}

/// Where the documents of a run go: `--docs`, else `docs` for the full profile and `OUT/docs`
/// for the quick one.
fn docs_dir(args: &ReproduceArgs, out: &Path) -> PathBuf {
    match &args.docs {
        Some(dir) => dir.clone(),
        None if args.quick => out.join("docs"),
        None => PathBuf::from("docs"),
    }
}

/// A path as the documents show it: relative to the workspace root (or to the working
/// directory) when it lies inside, else as given.
pub(crate) fn shown(path: &Path) -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).ancestors().nth(2).map(Path::to_path_buf);
    let bases = [root, std::env::current_dir().ok()];
    for base in bases.iter().flatten() {
        if let Ok(rel) = path.strip_prefix(base) {
            return if rel.as_os_str().is_empty() { ".".into() } else { rel.display().to_string() };
        }
    }
    path.display().to_string()
}

/// The inputs every stage reads, loaded once.
pub(crate) struct Inputs {
    pub(crate) network: Network,
    pub(crate) mprbs: MprbsConfig,
}

/// What one run collects for the manifest and the results document.
pub(crate) struct Run {
    pub(crate) store: Store,
    fingerprints: BTreeMap<Stage, Fingerprint>,
    plan: Plan,
    units: Vec<UnitRecord>,
}

impl Run {
    /// Whether this run (with `shard`) runs the planned unit `name`.
    pub(crate) fn runs(&self, name: &str, shard: Option<Shard>) -> bool {
        self.plan.runs(name, shard)
    }

    /// With `--stale refuse`: an error naming every unit this run would run that is done by
    /// other code, before any unit runs.
    fn refuse_stale(&self, shard: Option<Shard>) -> anyhow::Result<()> {
        let mut stale = Vec::new();
        for u in self.plan.selected(shard) {
            let stage = Stage::of_unit(&u.name).context("a planned unit of no stage")?;
            if self.store.state(&u.name, u.key, self.fingerprint(stage))? == UnitState::Stale {
                stale.push(self.store.dir(&u.name, u.key).join("summary.json"));
            }
        }
        let Some(first) = stale.first() else { return Ok(()) };
        bail!(
            "{}: computed by code other than this build{}; rerun with `--stale redo` to compute \
             the stale units again or `--stale flag` to use them",
            first.display(),
            if stale.len() > 1 {
                format!(" (and {} more units)", stale.len() - 1)
            } else {
                String::new()
            }
        )
    }

    /// The code fingerprint of `stage` in this build.
    pub(crate) fn fingerprint(&self, stage: Stage) -> &Fingerprint {
        &self.fingerprints[&stage]
    }

    /// Runs (or finds done) the unit `name`/`key` of `stage` and records it for the manifest.
    pub(crate) fn unit<S: serde::Serialize + serde::de::DeserializeOwned>(
        &mut self,
        stage: Stage,
        name: &str,
        key: u64,
        work: impl FnOnce(&Path) -> anyhow::Result<S>,
    ) -> anyhow::Result<Unit<S>> {
        let unit = self.store.run(name, key, &self.fingerprints[&stage], work)?;
        self.report(name, &unit);
        Ok(unit)
    }

    /// Prints a unit's outcome and records it for the manifest.
    fn report<S>(&mut self, stage: &str, unit: &Unit<S>) {
        eprintln!("[{stage}] {} in {:.1} s -> {}", outcome(unit), unit.seconds, unit.dir.display());
        self.record(stage, unit);
    }

    /// Adds a unit to the manifest's list.
    fn record<S>(&mut self, stage: &str, unit: &Unit<S>) {
        // Every unit a stage runs is one of the plan (the plan and the stages share the
        // stages' `plan` functions; a unit outside it would escape the shards).
        let name = unit.dir_name();
        debug_assert!(
            self.plan.units().iter().any(|u| u.dir_name() == name),
            "unit {name} is not in the plan"
        );
        self.units.push(unit.record(stage));
    }
}

/// How a unit was had, as the progress lines say it.
pub(crate) fn outcome<S>(unit: &Unit<S>) -> &'static str {
    match (unit.cached, unit.stale) {
        (false, _) => "done",
        (true, false) => "up to date",
        (true, true) => "STALE (computed by other code, kept by --stale flag)",
    }
}

/// Runs `cargo xtask reproduce-paper` with these options: every stage of the study, the
/// manifest and the results document (or, with a shard, that share of the grid only).
pub fn reproduce_paper(args: ReproduceArgs) -> anyhow::Result<()> {
    // A season study (`kind = "season"`) has stages of its own.
    if season::is_season_study(&args.study) {
        return season::run(&args);
    }
    let started = Instant::now();
    // Before any stage writes: the state of the sources this run used.
    let git = GitState::current();
    let fingerprints = code::fingerprints()?;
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
    physics::check(&study, profile.data_samples)?;
    let selection_shapes = selection::check(&study, profile.data_samples)?;
    fidelity::check(&study, profile.data_samples)?;
    let scenario = control_stage::read_scenario(&study, &network)?;
    linear::check_entries(&study)?;
    // Every unit of every stage, before any runs.
    let plan = plan::plan(&study, &selection_shapes, &scenario.texts)?;
    // The default study's results in `results/<profile>`, another study's in
    // `results/<slug>/<profile>`, so that two studies never share a manifest.
    let out = args.out.clone().unwrap_or_else(|| {
        let base = PathBuf::from("results");
        if study.path == Path::new(study::DEFAULT_STUDY) {
            base.join(profile.name)
        } else {
            base.join(study.slug()).join(profile.name)
        }
    });
    let docs = docs_dir(&args, &out);
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    eprintln!(
        "reproduce-paper: study {} ({}), profile {}, results in {}, documents in {}{}",
        study.name,
        study.path.display(),
        profile.name,
        out.display(),
        docs.display(),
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
    let store = Store { out: out.clone(), force: args.force, stale: args.stale, git: git.clone() };
    let units = plan.all.units();
    eprintln!(
        "reproduce-paper: plan of {} units ({} trainings to share among shards){}",
        units.len(),
        units.iter().filter(|u| u.placement == study_runner::Placement::Sharded).count(),
        args.shard.map_or(String::new(), |sh| format!(
            ", shard {}/{} runs {} of them",
            sh.index,
            sh.count,
            plan.all.selected(Some(sh)).len()
        ))
    );
    write_atomic(&out.join("plan.json"), (plan::plan_json(&plan.all)? + "\n").as_bytes())?;
    let mut run = Run { store, fingerprints, plan: plan.all.clone(), units: Vec::new() };
    if args.stale == StalePolicy::Refuse {
        run.refuse_stale(args.shard)?;
    }
    let shard = args.shard;

    // Stages 1-3.
    let network_unit = stages::stage_network(&mut run, &study, &inputs, plan.network, &docs)?;
    let data_unit = stages::stage_data(&mut run, &study, &inputs, plan.data, &docs)?;
    let data_csv = data_unit.dir.join("mprbs.csv");
    let grid_results = run_grid(&run, &study, &plan.grid, &data_csv, shard)?;
    for r in &grid_results {
        eprintln!(
            "[grid] {} seed {}: {} in {:.1} s, test FIT {:.2} %",
            study.grid[r.model].name,
            r.seed,
            outcome(&r.unit),
            r.unit.seconds,
            r.unit.summary.fit
        );
        run.record("grid", &r.unit);
    }
    let selection = selection::stage_selection(
        &mut run,
        &study,
        &plan.selection,
        &data_csv,
        &grid_results,
        shard,
    )?;
    let fidelity = match &plan.fidelity {
        Some((dkey, units)) => {
            fidelity::stage_fidelity(&mut run, &study, &inputs, (*dkey, units), &data_csv, shard)?
        }
        None => None,
    };
    // Stages 3b, 3c, 4 and 5 (not for a shard).
    let linear_unit = match (shard, plan.linear) {
        (None, Some(key)) => Some(linear::stage_linear(&mut run, &study, key, &data_csv)?),
        _ => None,
    };
    let (grid_figures, physics, control, speed) = if shard.is_none() {
        let mut figures = stages::grid_figures(&study, &grid_results, &docs)?;
        figures.extend(stages::trace_figure(&study, &grid_results, &data_csv, &docs)?);
        let physics =
            physics::stage_physics(&mut run, &study, &plan.physics, &data_csv, &grid_results)?;
        let control =
            control_stage::stage_control(&mut run, &study, &inputs, &plan.control, &docs)?;
        let robustness =
            robustness::stage_robustness(&mut run, &study, &plan.robustness, &data_csv, &docs)?;
        let criterion = args.criterion.clone().unwrap_or_else(speed::default_criterion_dir);
        let measured = speed::measured(&study, &data_unit, &grid_results, &control);
        let report = speed::stage_speed(&criterion, measured, &docs, &study.slug())?;
        write_atomic(
            &out.join("speed.json"),
            (serde_json::to_string_pretty(&report)? + "\n").as_bytes(),
        )?;
        (figures, physics, (control, robustness), Some(report))
    } else {
        (Vec::new(), Vec::new(), (Vec::new(), Vec::new()), None)
    };
    let (control, robustness) = control;

    let mut config_hashes = BTreeMap::new();
    let mut hash_file = |path: &Path, text: &str| {
        config_hashes.insert(shown(path), crate::hash::hash_hex(&[text.as_bytes()]));
    };
    hash_file(&study.path, &read_text(&study.path)?);
    hash_file(&study.network_path, &study.network_text);
    hash_file(&study.mprbs_path, &study.mprbs_text);
    for e in &study.grid {
        hash_file(&e.config, &e.config_text);
    }
    if let Some(p) = &study.physics_loss {
        hash_file(&p.config, &p.config_text);
    }
    for e in &study.linear {
        hash_file(&e.config, &e.config_text);
    }
    for m in study.selection.iter().flat_map(|s| &s.models) {
        hash_file(&m.config, &m.config_text);
    }
    if let Some(f) = &study.fidelity {
        hash_file(&f.network_path, &f.network_text);
    }
    hash_file(&study.scenario_path, &scenario.texts[0]);
    hash_file(&scenario.day_path, &scenario.texts[1]);
    let manifest = Manifest::of_run(
        profile.name,
        &git,
        run,
        config_hashes,
        std::iter::once(profile.data_seed).chain(profile.grid.seeds.iter().copied()).collect(),
        started.elapsed().as_secs_f64(),
    );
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

    let results = report::Results {
        network: &network_unit.summary,
        data: &data_unit.summary,
        grid: &grid_results,
        grid_figures: &grid_figures,
        selection: (&selection_shapes, &selection),
        physics: &physics,
        linear: linear_unit.as_ref().map(|u| &u.summary),
        fidelity: fidelity.as_ref(),
        control: &control,
        robustness: &robustness,
        speed: speed.as_ref(),
    };
    let doc = report::results_md(&study, &out, &manifest, &results);
    write_atomic(&docs.join(&study.document), doc.as_bytes())?;
    eprintln!(
        "reproduce-paper: wrote {} and {} in {:.1} s",
        docs.join(&study.document).display(),
        out.join("manifest.json").display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

#[cfg(test)]
mod tests;
