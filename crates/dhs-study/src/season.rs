//! The season study of `reproduce-paper` (`configs/reproduce/season.toml`, `kind = "season"`):
//! the NMPC against the tuned heating curve and the constant rule on the heating season of
//! each climate's season scenario (`configs/control/season_*.toml`), its document
//! (`docs/season_study.md`) and the figure of each climate's cold week.
//!
//! Units of the study engine (`study_runner::Store`), in plan order ([`plan`]):
//! 1. `season-data`: the identification data set, the MPRBS experiment's T0s on the network
//!    with the loads' demands from a season demand profile (as `generate-data --demand`);
//! 2. `season-model`: the NMPC's model trained on it ([`super::grid::train_summary`]);
//! 3. `season-control-<climate>-rule` and `-curve`: the constant rule and the heating curve
//!    commissioned over the profile's period (`control --controller heating-curve --tune`),
//!    over the whole season (full profile) or a part of it (`[profiles.*] season`);
//! 4. `season-control-<climate>-<MMDD>-<variant>`: the NMPC on a sampled week (`control
//!    --start MM-DD --days N`), per variant: the scenario's forecast or the true demand, with
//!    the scenario's back-off or without it (`--no-margin`).
//!
//! Every key holds the content hashes of the texts the unit reads, the profile's budget and
//! its upstream units' keys, so a rerun with the same inputs and code computes nothing.

#[cfg(test)]
mod tests;

mod report;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use serde::{Deserialize, Serialize};
use study_runner::{GitState, Placement, Plan, Store, Unit};

use super::code::{Stage, key, text_hash};
use super::grid::GridBudget;
use super::manifest::Manifest;
use super::study::normalise;
use super::summary::GridSummary;
use super::{ReproduceArgs, Run, docs_dir, shown};
use crate::fsutil::{read_text, write_atomic};

/// Whether the study file at `path` is a season study (`kind = "season"`).
pub(crate) fn is_season_study(path: &Path) -> bool {
    read_text(path)
        .ok()
        .and_then(|t| t.parse::<toml::Table>().ok())
        .and_then(|t| t.get("kind").and_then(|k| k.as_str()).map(|k| k == "season"))
        .unwrap_or(false)
}

/// A season study file as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SeasonFile {
    kind: String,
    name: String,
    document: String,
    network: PathBuf,
    mprbs: PathBuf,
    far_load: u32,
    model: ModelFile,
    climate: Vec<ClimateFile>,
    week: Vec<WeekFile>,
    variant: Vec<Variant>,
    profiles: Profiles,
}

/// `[model]`: the NMPC's model and its identification data.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelFile {
    label: String,
    config: PathBuf,
    demand: PathBuf,
}

/// One `[[climate]]`: a season scenario.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ClimateFile {
    name: String,
    label: String,
    scenario: PathBuf,
}

/// One `[[week]]`: a sampled period of the NMPC.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WeekFile {
    climate: String,
    start: String,
    label: String,
    #[serde(default)]
    figure: bool,
}

/// One `[[variant]]` of the NMPC's weeks.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Variant {
    /// Unit-name part, e.g. `forecast`.
    pub(crate) name: String,
    /// Row label.
    pub(crate) label: String,
    /// The NMPC gets the true demands (`control --perfect-forecast`).
    #[serde(default)]
    pub(crate) perfect_forecast: bool,
    /// The scenario's back-off dropped (`control --no-margin`).
    #[serde(default)]
    pub(crate) no_margin: bool,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Profiles {
    quick: ProfileFile,
    full: ProfileFile,
}

/// `[profiles.*]` as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProfileFile {
    data_samples: usize,
    data_seed: u64,
    seed: u64,
    epochs: usize,
    #[serde(default)]
    patience: Option<usize>,
    #[serde(default)]
    season: Option<PartFile>,
    week_days: usize,
    #[serde(default)]
    weeks: Option<Vec<String>>,
    #[serde(default)]
    expected_minutes: Option<f64>,
}

/// A part of the season: `{ start = "MM-DD", days = N }`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub(crate) struct PartFile {
    pub(crate) start: String,
    pub(crate) days: usize,
}

/// A climate of the study, read.
#[derive(Debug, Clone)]
pub(crate) struct Climate {
    pub(crate) name: String,
    pub(crate) label: String,
    /// Scenario path (normalised) and the texts of the scenario and its demand profile.
    pub(crate) scenario: PathBuf,
    pub(crate) texts: [String; 2],
    /// Calendar day of the profile's first sample and its days.
    pub(crate) start: String,
    pub(crate) days: usize,
}

/// A sampled week of the study, read.
#[derive(Debug, Clone)]
pub(crate) struct Week {
    /// Position of its climate.
    pub(crate) climate: usize,
    /// First calendar day, MM-DD.
    pub(crate) start: String,
    pub(crate) label: String,
    pub(crate) figure: bool,
}

/// The budgets of one profile.
#[derive(Debug, Clone)]
pub(crate) struct Profile {
    pub(crate) name: &'static str,
    pub(crate) data_samples: usize,
    pub(crate) data_seed: u64,
    pub(crate) seed: u64,
    pub(crate) budget: GridBudget,
    /// The baselines' period (absent: every day of the profile).
    pub(crate) season: Option<PartFile>,
    /// Days of each NMPC week.
    pub(crate) week_days: usize,
    pub(crate) expected_minutes: Option<f64>,
}

/// A season study, read and checked.
#[derive(Debug, Clone)]
pub(crate) struct SeasonStudy {
    pub(crate) name: String,
    pub(crate) document: String,
    pub(crate) path: PathBuf,
    pub(crate) text: String,
    pub(crate) network_path: PathBuf,
    pub(crate) network_text: String,
    pub(crate) mprbs_path: PathBuf,
    pub(crate) mprbs_text: String,
    /// The load whose supply temperature the cold week's figure draws.
    pub(crate) far_load: u32,
    pub(crate) model_label: String,
    pub(crate) model_config: PathBuf,
    pub(crate) model_config_text: String,
    pub(crate) demand_path: PathBuf,
    pub(crate) demand_text: String,
    pub(crate) climates: Vec<Climate>,
    pub(crate) weeks: Vec<Week>,
    pub(crate) variants: Vec<Variant>,
    pub(crate) profile: Profile,
}

fn valid_name(s: &str) -> bool {
    !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
}

impl SeasonStudy {
    /// Reads the season study at `path` for the `quick` or full profile; errors name the file
    /// and the field or entry.
    pub(crate) fn read(path: &Path, quick: bool) -> anyhow::Result<SeasonStudy> {
        let text = read_text(path)?;
        let file: SeasonFile = crate::csvio::parse_toml(path, &text)?;
        let ctx = path.display().to_string();
        if file.kind != "season" {
            bail!("{ctx}: field `kind`: a season study has `kind = \"season\"`");
        }
        if !valid_name(&file.name) {
            bail!("{ctx}: field `name`: use [A-Za-z0-9_], got {:?}", file.name);
        }
        let d = &file.document;
        if d.contains('/') || !d.ends_with(".md") || d.len() < 4 || d == "results.md" {
            bail!("{ctx}: field `document`: a plain `*.md` file name other than results.md");
        }
        let dir = path.parent().unwrap_or(Path::new("."));
        let resolve = |p: &Path| normalise(&dir.join(p));
        let read =
            |p: &Path, field: &str| read_text(p).with_context(|| format!("{ctx}: field `{field}`"));
        let network_path = resolve(&file.network);
        let network_text = read(&network_path, "network")?;
        let network = dhs_graph::Network::from_toml_str(&network_text)
            .with_context(|| network_path.display().to_string())?;
        if !network.load_ids().iter().any(|id| id.0 == file.far_load) {
            bail!(
                "{ctx}: field `far_load`: {} is not a load of {}",
                file.far_load,
                network_path.display()
            );
        }
        let mprbs_path = resolve(&file.mprbs);
        let mprbs_text = read(&mprbs_path, "mprbs")?;
        let model_config = resolve(&file.model.config);
        let model_config_text = read(&model_config, "model.config")?;
        let demand_path = resolve(&file.model.demand);
        let demand_text = read(&demand_path, "model.demand")?;
        if file.climate.is_empty() {
            bail!("{ctx}: `[[climate]]`: at least one climate");
        }
        let mut climates: Vec<Climate> = Vec::new();
        for c in &file.climate {
            if !valid_name(&c.name) || climates.iter().any(|o| o.name == c.name) {
                bail!("{ctx}: climate `{}`: a new name of [A-Za-z0-9_]", c.name);
            }
            let scenario = resolve(&c.scenario);
            let files = crate::control::read_scenario(&scenario, &network)
                .with_context(|| format!("{ctx}: climate `{}`", c.name))?;
            let Some(start) = files.scenario.start.clone() else {
                bail!(
                    "{ctx}: climate `{}`: {} has no `start` (a season scenario names the \
                     calendar day of its profile's first day)",
                    c.name,
                    scenario.display()
                );
            };
            let days = files.profile.days(files.scenario.ts_min.steps_per_day).unwrap_or(0);
            climates.push(Climate {
                name: c.name.clone(),
                label: c.label.clone(),
                scenario,
                texts: files.texts,
                start,
                days,
            });
        }
        let (pname, p) =
            if quick { ("quick", &file.profiles.quick) } else { ("full", &file.profiles.full) };
        let field = |f: &str| format!("{ctx}: [profiles.{pname}] field `{f}`");
        if p.data_samples < 4 {
            bail!("{}: must be >= 4", field("data_samples"));
        }
        if p.epochs == 0 {
            bail!("{}: must be >= 1", field("epochs"));
        }
        if p.week_days == 0 {
            bail!("{}: must be >= 1", field("week_days"));
        }
        let in_profile = |c: &Climate, start: &str, days: usize| -> Option<String> {
            let first = dhs_control::days_between(&c.start, start)?;
            (first + days <= c.days).then_some(())?;
            Some(start.to_string())
        };
        if let Some(s) = &p.season {
            for c in &climates {
                if s.days == 0 || in_profile(c, &s.start, s.days).is_none() {
                    bail!(
                        "{}: {} + {} days is not inside climate `{}`'s profile ({} + {} days)",
                        field("season"),
                        s.start,
                        s.days,
                        c.name,
                        c.start,
                        c.days
                    );
                }
            }
        }
        let mut weeks = Vec::new();
        for w in &file.week {
            let Some(ci) = climates.iter().position(|c| c.name == w.climate) else {
                bail!("{ctx}: week `{}`: climate `{}` is not a `[[climate]]`", w.start, w.climate);
            };
            if let Some(only) = &p.weeks
                && !only.iter().any(|s| *s == format!("{}:{}", w.climate, w.start))
            {
                continue;
            }
            let c = &climates[ci];
            let (lo, days) = match &p.season {
                Some(s) => (dhs_control::days_between(&c.start, &s.start).unwrap_or(0), s.days),
                None => (0, c.days),
            };
            let first = dhs_control::days_between(&c.start, &w.start);
            let inside = first.is_some_and(|f| f >= lo && f + p.week_days <= lo + days);
            if !inside {
                bail!(
                    "{ctx}: week `{}:{}`: its {} days (`week_days` of [profiles.{pname}]) are not \
                     inside the baselines' period",
                    w.climate,
                    w.start,
                    p.week_days
                );
            }
            if weeks.iter().any(|o: &Week| o.climate == ci && o.start == w.start) {
                bail!("{ctx}: week `{}:{}` named twice", w.climate, w.start);
            }
            weeks.push(Week {
                climate: ci,
                start: w.start.clone(),
                label: w.label.clone(),
                figure: w.figure,
            });
        }
        if let Some(only) = &p.weeks
            && let Some(bad) = only
                .iter()
                .find(|s| !file.week.iter().any(|w| **s == format!("{}:{}", w.climate, w.start)))
        {
            bail!("{}: `{bad}` is not a `[[week]]` (climate:MM-DD)", field("weeks"));
        }
        let mut variants: Vec<Variant> = Vec::new();
        for v in &file.variant {
            if !valid_name(&v.name) || variants.iter().any(|o| o.name == v.name) {
                bail!("{ctx}: variant `{}`: a new name of [A-Za-z0-9_]", v.name);
            }
            variants.push(v.clone());
        }
        if variants.is_empty() {
            bail!("{ctx}: `[[variant]]`: at least one");
        }
        let profile = Profile {
            name: pname,
            data_samples: p.data_samples,
            data_seed: p.data_seed,
            seed: p.seed,
            budget: GridBudget { seeds: vec![p.seed], epochs: p.epochs, patience: p.patience },
            season: p.season.clone(),
            week_days: p.week_days,
            expected_minutes: p.expected_minutes,
        };
        Ok(SeasonStudy {
            name: file.name,
            document: file.document,
            path: normalise(path),
            text,
            network_path,
            network_text,
            mprbs_path,
            mprbs_text,
            far_load: file.far_load,
            model_label: file.model.label,
            model_config,
            model_config_text,
            demand_path,
            demand_text,
            climates,
            weeks,
            variants,
            profile,
        })
    }
}

/// The inputs of the data unit.
#[derive(Serialize)]
struct DataSpec<'a> {
    profile: &'a str,
    network: String,
    mprbs: String,
    demand: String,
    samples: usize,
    seed: u64,
}

/// The inputs of the model unit.
#[derive(Serialize)]
struct ModelSpec {
    config: String,
    network: String,
    data: String,
    seed: u64,
    budget: super::grid::Epochs,
}

/// Which policy a closed-loop unit runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum Policy {
    Rule,
    /// The heating curve, its shift commissioned over the run's period first.
    TunedCurve,
    Nmpc,
}

/// The inputs of a closed-loop unit.
#[derive(Serialize)]
struct RunSpec<'a> {
    profile: &'a str,
    network: String,
    scenario: String,
    day: String,
    policy: Policy,
    /// The period run (absent: the whole profile).
    part: Option<PartFile>,
    /// The NMPC's model unit, its directory name.
    model_unit: Option<String>,
    variant: Option<&'a Variant>,
}

/// One planned closed-loop run.
#[derive(Debug, Clone)]
pub(crate) struct RunJob {
    pub(crate) unit: String,
    pub(crate) key: u64,
    pub(crate) climate: usize,
    pub(crate) policy: Policy,
    pub(crate) part: Option<PartFile>,
    /// Week (NMPC runs) and variant positions.
    pub(crate) week: Option<usize>,
    pub(crate) variant: Option<usize>,
}

/// Every unit of the season study.
pub(crate) struct SeasonPlan {
    pub(crate) all: Plan,
    pub(crate) data: u64,
    pub(crate) model: u64,
    pub(crate) baselines: Vec<RunJob>,
    pub(crate) nmpc: Vec<RunJob>,
}

/// The unit name of the model (its directory is `<name>-<key>`).
const MODEL_UNIT: &str = "season-model";

/// The study's plan: its units and keys, before any runs.
pub(crate) fn plan(study: &SeasonStudy) -> anyhow::Result<SeasonPlan> {
    let p = &study.profile;
    let network = text_hash(&study.network_text);
    let data = key(
        Stage::SeasonData,
        &DataSpec {
            profile: p.name,
            network: network.clone(),
            mprbs: text_hash(&study.mprbs_text),
            demand: text_hash(&study.demand_text),
            samples: p.data_samples,
            seed: p.data_seed,
        },
    );
    let model = key(
        Stage::SeasonModel,
        &ModelSpec {
            config: text_hash(&study.model_config_text),
            network: network.clone(),
            data: format!("{data:016x}"),
            seed: p.seed,
            budget: p.budget.epochs(),
        },
    );
    let model_unit = format!("{MODEL_UNIT}-{model:016x}");
    let spec = |c: &Climate, policy, part: Option<PartFile>, variant| RunSpec {
        profile: p.name,
        network: network.clone(),
        scenario: text_hash(&c.texts[0]),
        day: text_hash(&c.texts[1]),
        policy,
        part,
        model_unit: (policy == Policy::Nmpc).then(|| model_unit.clone()),
        variant,
    };
    let mut baselines = Vec::new();
    for (ci, c) in study.climates.iter().enumerate() {
        for (policy, name) in [(Policy::Rule, "rule"), (Policy::TunedCurve, "curve")] {
            let part = p.season.clone();
            let k = key(Stage::SeasonControl, &spec(c, policy, part.clone(), None));
            baselines.push(RunJob {
                unit: format!("season-control-{}-{name}", c.name),
                key: k,
                climate: ci,
                policy,
                part,
                week: None,
                variant: None,
            });
        }
    }
    let mut nmpc = Vec::new();
    for (wi, w) in study.weeks.iter().enumerate() {
        let c = &study.climates[w.climate];
        for (vi, v) in study.variants.iter().enumerate() {
            let part = Some(PartFile { start: w.start.clone(), days: p.week_days });
            let k = key(Stage::SeasonControl, &spec(c, Policy::Nmpc, part.clone(), Some(v)));
            nmpc.push(RunJob {
                unit: format!("season-control-{}-{}-{}", c.name, w.start.replace('-', ""), v.name),
                key: k,
                climate: w.climate,
                policy: Policy::Nmpc,
                part,
                week: Some(wi),
                variant: Some(vi),
            });
        }
    }
    let mut all = Plan::new();
    all.add(Stage::SeasonData.name(), "season-data".into(), data, Placement::Every)?;
    all.add(Stage::SeasonModel.name(), MODEL_UNIT.into(), model, Placement::Every)?;
    for j in baselines.iter().chain(&nmpc) {
        all.add(Stage::SeasonControl.name(), j.unit.clone(), j.key, Placement::Every)?;
    }
    Ok(SeasonPlan { all, data, model, baselines, nmpc })
}

/// The data unit's summary.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct DataSummary {
    pub(crate) samples: usize,
    pub(crate) seed: u64,
    /// The demand profile the loads follow (as the document shows it).
    pub(crate) demand_file: String,
    /// Smallest and largest demand of any load as a fraction of its design power.
    pub(crate) demand_fraction: [f64; 2],
    pub(crate) simulate_s: f64,
}

/// The identification data: the study's MPRBS experiment with the loads' demands from the
/// model's demand profile, into `dir/data.csv`.
fn write_data(study: &SeasonStudy, dir: &Path) -> anyhow::Result<DataSummary> {
    let started = Instant::now();
    let net = dhs_graph::Network::from_toml_str(&study.network_text)
        .with_context(|| study.network_path.display().to_string())?;
    let config = crate::generate_data::read_mprbs_config(&study.mprbs_path)?;
    let per_hour = (3600.0 / config.sim.tau_s).round() as usize;
    let profile = dhs_control::DayProfile::from_csv_for_network(&study.demand_text, &net, per_hour)
        .with_context(|| study.demand_path.display().to_string())?;
    let series: Vec<f64> = (0..profile.len()).flat_map(|k| profile.demand(k).to_vec()).collect();
    let p = &study.profile;
    let ds = dhs_sim::generate_mprbs_with_demand(
        &net,
        &config,
        p.data_samples,
        p.data_seed,
        dhs_sim::OutputSelection::Standard,
        &series,
    )
    .with_context(|| {
        format!("{} with {}", study.network_path.display(), study.demand_path.display())
    })?;
    let csv = crate::csvio::format_dataset(&ds);
    write_atomic(&dir.join("data.csv"), csv.as_bytes())?;
    let design: Vec<f64> = net.loads().map(|(_, l)| l.design_power_kw).collect();
    let n = design.len();
    let mut frac = [f64::INFINITY, f64::NEG_INFINITY];
    for (i, v) in series.iter().take(p.data_samples * n).enumerate() {
        let f = v / design[i % n];
        frac = [frac[0].min(f), frac[1].max(f)];
    }
    Ok(DataSummary {
        samples: ds.n_rows(),
        seed: p.data_seed,
        demand_file: shown(&study.demand_path),
        demand_fraction: frac,
        simulate_s: started.elapsed().as_secs_f64(),
    })
}

/// The `control` adjustments of a planned run.
fn adjust<'a>(
    job: &'a RunJob,
    variant: Option<&Variant>,
    data: Option<&'a pi_rnn::Table>,
) -> crate::control::Adjust<'a> {
    crate::control::Adjust {
        tune_heating_curve: job.policy == Policy::TunedCurve,
        part: job.part.as_ref().map(|p| (p.start.as_str(), p.days)),
        perfect_forecast: variant.is_some_and(|v| v.perfect_forecast),
        backoff_ts_min_k: variant.is_some_and(|v| v.no_margin).then_some(0.0),
        validation_data: data,
        ..Default::default()
    }
}

/// One closed-loop run of the study, done.
pub(crate) struct RunResult {
    pub(crate) job: RunJob,
    pub(crate) unit: Unit<super::control_stage::ControlSummary>,
}

/// What the document needs of a run.
pub(crate) struct Results<'a> {
    pub(crate) data: &'a Unit<DataSummary>,
    pub(crate) model: &'a Unit<GridSummary>,
    pub(crate) baselines: &'a [RunResult],
    pub(crate) nmpc: &'a [RunResult],
}

/// `cargo xtask reproduce-paper --study S` for a season study `S`: every unit of the plan
/// (found done or computed), the manifest and the document with its figures.
pub(crate) fn run(args: &ReproduceArgs) -> anyhow::Result<()> {
    let started = Instant::now();
    let git = GitState::current();
    let fingerprints = super::code::fingerprints()?;
    let study = SeasonStudy::read(&args.study, args.quick)?;
    if args.shard.is_some() {
        bail!("{}: a season study has no training grid to shard", args.study.display());
    }
    let plan = plan(&study)?;
    let p = &study.profile;
    let out =
        args.out.clone().unwrap_or_else(|| PathBuf::from("results").join(&study.name).join(p.name));
    let docs = docs_dir(args, &out);
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    eprintln!(
        "reproduce-paper: season study {} ({}), profile {}, {} units, results in {}, documents \
         in {}{}",
        study.name,
        study.path.display(),
        p.name,
        plan.all.units().len(),
        out.display(),
        docs.display(),
        p.expected_minutes
            .map_or(String::new(), |m| format!(", expected about {m:.0} min on 2 cores"))
    );
    write_atomic(&out.join("plan.json"), (super::plan::plan_json(&plan.all)? + "\n").as_bytes())?;
    let store = Store { out: out.clone(), force: args.force, stale: args.stale, git: git.clone() };
    let mut run = Run { store, fingerprints, plan: plan.all.clone(), units: Vec::new() };
    if args.stale == study_runner::StalePolicy::Refuse {
        run.refuse_stale(None)?;
    }
    let data =
        run.unit(Stage::SeasonData, "season-data", plan.data, |dir| write_data(&study, dir))?;
    let data_csv = data.dir.join("data.csv");
    let model = run.unit(Stage::SeasonModel, MODEL_UNIT, plan.model, |dir| {
        let on_epoch = |_: u64, _: &rnn_core::EpochRecord| {};
        let (summary, _) = super::grid::train_summary(
            "season",
            &study.model_config,
            None,
            &p.budget,
            &data_csv,
            p.seed,
            dir,
            &on_epoch,
        )?;
        Ok(summary)
    })?;
    eprintln!(
        "[season-model] test FIT {:.2} %, best epoch {}",
        model.summary.fit, model.summary.best_epoch
    );
    let table = crate::train::read_table(&data_csv)?;
    let model_dir = model.dir.clone();
    let controller = |p: Policy| match p {
        Policy::Rule => crate::control::ControllerKind::Rule,
        Policy::TunedCurve => crate::control::ControllerKind::HeatingCurve,
        Policy::Nmpc => crate::control::ControllerKind::Nmpc,
    };
    let run_one = |job: &RunJob, dir: &Path| {
        let c = &study.climates[job.climate];
        let variant = job.variant.map(|v| &study.variants[v]);
        let model = (job.policy == Policy::Nmpc).then_some(model_dir.as_path());
        crate::control::control_day(
            &study.network_path,
            &c.scenario,
            controller(job.policy),
            model,
            &adjust(job, variant, Some(&table)),
            dir,
        )
    };
    // The baselines one after the other (seconds each), the NMPC's runs in parallel (rayon,
    // one run per thread; each is single-threaded).
    let mut baselines = Vec::new();
    for job in &plan.baselines {
        let unit = run.unit(Stage::SeasonControl, &job.unit, job.key, |dir| run_one(job, dir))?;
        baselines.push(RunResult { job: job.clone(), unit });
    }
    let fp = run.fingerprint(Stage::SeasonControl).clone();
    let units = study_runner::execute(&plan.nmpc, |job| {
        run.store.run(&job.unit, job.key, &fp, |dir| run_one(job, dir))
    })?;
    let mut nmpc = Vec::new();
    for (job, unit) in plan.nmpc.iter().zip(units) {
        run.report(&job.unit, &unit);
        nmpc.push(RunResult { job: job.clone(), unit });
    }

    let mut config_hashes = BTreeMap::new();
    let mut hash = |path: &Path, text: &str| {
        config_hashes.insert(shown(path), crate::hash::hash_hex(&[text.as_bytes()]));
    };
    hash(&study.path, &study.text);
    hash(&study.network_path, &study.network_text);
    hash(&study.mprbs_path, &study.mprbs_text);
    hash(&study.model_config, &study.model_config_text);
    hash(&study.demand_path, &study.demand_text);
    for c in &study.climates {
        hash(&c.scenario, &c.texts[0]);
    }
    let manifest = Manifest::of_run(
        p.name,
        &git,
        run,
        config_hashes,
        vec![p.data_seed, p.seed],
        started.elapsed().as_secs_f64(),
    );
    write_atomic(&out.join("manifest.json"), serde_json::to_string_pretty(&manifest)?.as_bytes())?;
    let results = Results { data: &data, model: &model, baselines: &baselines, nmpc: &nmpc };
    let doc = report::document(&study, &manifest, &results, &docs)?;
    write_atomic(&docs.join(&study.document), doc.as_bytes())?;
    eprintln!(
        "reproduce-paper: wrote {} and {} in {:.1} s",
        docs.join(&study.document).display(),
        out.join("manifest.json").display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
