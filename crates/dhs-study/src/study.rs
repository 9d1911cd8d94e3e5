//! The study description of `reproduce-paper` (`configs/reproduce/*.toml`): which network,
//! data experiment, control scenario, identification grid and budgets a run uses.
//!
//! `configs/reproduce/aroma.toml` is the paper's study and the default; the end-to-end tests
//! run the same stages on a tiny study of their own (`tests/fixtures/tiny/study.toml`). Paths
//! are relative to the study file and are shown lexically normalised (`configs/aroma.toml`,
//! not `configs/reproduce/../aroma.toml`). Unknown fields are errors.

use std::path::{Component, Path, PathBuf};

use anyhow::{Context, bail};
use serde::Deserialize;

use super::grid::GridBudget;

mod paper;
pub(crate) use paper::{PaperControl, PaperModel, PaperRef};

/// The default study: the paper's experiments on AROMA.
pub(crate) const DEFAULT_STUDY: &str = "configs/reproduce/aroma.toml";

/// A study file as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct StudyFile {
    name: String,
    #[serde(default)]
    document: Option<String>,
    network: PathBuf,
    mprbs: PathBuf,
    scenario: PathBuf,
    #[serde(default)]
    control_observer: Option<dhs_control::ObserverKind>,
    #[serde(default)]
    control_no_margin: bool,
    #[serde(default)]
    committed_data: Option<PathBuf>,
    #[serde(default)]
    paper: Option<PaperRef>,
    #[serde(default)]
    perfect_model_saving_pct: Option<f64>,
    grid: Vec<EntryFile>,
    #[serde(default)]
    figure: Vec<FigureSpec>,
    #[serde(default)]
    compare: Vec<[String; 2]>,
    control: Vec<ControlCase>,
    #[serde(default)]
    robustness: Option<Robustness>,
    #[serde(default)]
    physics_loss: Option<PhysicsLossFile>,
    #[serde(default)]
    traces: Option<TraceSpec>,
    #[serde(default)]
    linear: Option<LinearFile>,
    #[serde(default)]
    selection: Option<SelectionFile>,
    #[serde(default)]
    fidelity: Option<FidelityFile>,
    profiles: Profiles,
}

/// `[fidelity]` as written: the higher-fidelity plant and the grid entries identified on it.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FidelityFile {
    network: PathBuf,
    label: String,
    entries: Vec<String>,
}

/// The plant-fidelity stage (`super::fidelity`): grid entries identified on the data of
/// another plant of the same topology.
#[derive(Debug, Clone)]
pub(crate) struct Fidelity {
    /// The higher-fidelity network (normalised path).
    pub(crate) network_path: PathBuf,
    /// Its text (part of the unit keys).
    pub(crate) network_text: String,
    /// How the document names that plant.
    pub(crate) label: String,
    /// Grid entry names (full data), in table order.
    pub(crate) entries: Vec<String>,
}

/// `[selection]` as written: the architectures and optimizers of the model-selection stage.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SelectionFile {
    model: Vec<SelectionModelFile>,
    optimizer: Vec<SelectionOptimizer>,
}

/// One `[[selection.model]]`: a train config whose optimizer the stage replaces.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SelectionModelFile {
    name: String,
    label: String,
    config: PathBuf,
}

/// One `[[selection.optimizer]]`: the optimizer every model of the stage is trained with.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SelectionOptimizer {
    /// Name (unit names), e.g. `adam`.
    pub(crate) name: String,
    /// Column label, e.g. `Adam`.
    pub(crate) label: String,
    /// The optimizer and its hyperparameters, in the train config's form.
    pub(crate) optimizer: rnn_core::OptimizerConfig,
}

/// One architecture of the model-selection stage, read.
#[derive(Debug, Clone)]
pub(crate) struct SelectionModel {
    /// Name (unit names).
    pub(crate) name: String,
    /// Row label.
    pub(crate) label: String,
    /// Train config path (normalised).
    pub(crate) config: PathBuf,
    /// Its text (part of the unit key).
    pub(crate) config_text: String,
}

/// The model-selection stage (`super::selection`): every model with every optimizer.
#[derive(Debug, Clone)]
pub(crate) struct Selection {
    pub(crate) models: Vec<SelectionModel>,
    pub(crate) optimizers: Vec<SelectionOptimizer>,
}

/// A figure of measured and free-run predicted outputs on the test split (`[traces]`): one
/// panel per signal and grid entry (the entry's first seed), signals outermost.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct TraceSpec {
    /// File name under `figures/`.
    pub(crate) file: String,
    /// Caption.
    pub(crate) title: String,
    /// Grid entry names.
    pub(crate) entries: Vec<String>,
    /// Model outputs, e.g. `Ts_5`.
    pub(crate) signals: Vec<String>,
    /// Show only the first this many days of the test split (after the washout); absent: all.
    #[serde(default)]
    pub(crate) days: Option<f64>,
}

/// `[physics_loss]` as written: a grid entry and the same model's train config with the
/// physics-informed penalty.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PhysicsLossFile {
    baseline: String,
    config: PathBuf,
    label: String,
}

/// The physics-informed loss comparison (stage 3b): the grid entry `baseline` (every seed of
/// the profile, its grid units) against `config`, the same train config plus
/// `[train] physics_loss`, on the same seeds and budget.
#[derive(Debug, Clone)]
pub(crate) struct PhysicsLoss {
    /// Grid entry without the penalty.
    pub(crate) baseline: String,
    /// Train config with the penalty (normalised path).
    pub(crate) config: PathBuf,
    /// Its text (part of the unit key).
    pub(crate) config_text: String,
    /// Row label of the model with the penalty.
    pub(crate) label: String,
}

/// `[linear]`: the linear baselines of stage 3c (`super::linear`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LinearFile {
    models: Vec<LinearEntryFile>,
}

/// One entry of `[linear] models`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LinearEntryFile {
    name: String,
    label: String,
    config: PathBuf,
}

/// A linear baseline of stage 3c, read.
#[derive(Debug, Clone)]
pub(crate) struct LinearEntry {
    /// Name (its model directory in the unit).
    pub(crate) name: String,
    /// Row label.
    pub(crate) label: String,
    /// Train config path (normalised).
    pub(crate) config: PathBuf,
    /// Its text (part of the unit key).
    pub(crate) config_text: String,
}

/// The robustness study of the supply-temperature bound (`[robustness]`): the control day
/// for every seed of `models` under every variant.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Robustness {
    /// Grid entries whose models (every seed of the profile) run the day.
    pub(crate) models: Vec<String>,
    /// The variants of the day.
    pub(crate) variant: Vec<RobustnessVariant>,
}

/// One variant of the robustness study: the scenario with another observer, forecast error
/// or measurement noise.
#[derive(Debug, Clone, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RobustnessVariant {
    /// Row label (also part of the unit key).
    pub(crate) label: String,
    /// The observer.
    pub(crate) observer: dhs_control::ObserverKind,
    /// Relative std of a multiplicative demand forecast error (absent: the scenario's
    /// forecast).
    #[serde(default)]
    pub(crate) forecast_relative_std: Option<f64>,
    /// Measurement noise on the observer's outputs (absent: the scenario's).
    #[serde(default)]
    pub(crate) noise: Option<dhs_control::MeasurementNoise>,
    /// Back-off of the NMPC's lower T_s bound, K (absent: the scenario's `backoff.ts_min_k`).
    #[serde(default)]
    pub(crate) backoff_ts_min_k: Option<f64>,
    /// Level of the model's validation-error quantile added to each load's bound (absent:
    /// the scenario's `backoff.model_quantile`).
    #[serde(default)]
    pub(crate) backoff_model_quantile: Option<f64>,
    /// Adaptive margins of the lower T_s bounds (the scenario's `backoff.adaptive` table;
    /// absent: the scenario's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) backoff_adaptive: Option<nmpc::AdaptiveConfig>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct EntryFile {
    name: String,
    label: String,
    config: PathBuf,
    data: DataShare,
    #[serde(default)]
    max_epochs: Option<usize>,
}

/// Which share of the identification data set a grid entry trains on. The share itself is
/// the train config's `split.samples` (part of the unit key through the config text); the
/// study states it so that the run can check the config against it and the tables say it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum DataShare {
    /// Every sample (`split.samples` absent or equal to the data set's length).
    Full,
    /// The first half (`split.samples` = half the data set's length).
    Half,
}

/// A figure of validation FIT against epoch over some grid entries.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct FigureSpec {
    /// File name under `figures/`.
    pub(crate) file: String,
    /// Title and caption.
    pub(crate) title: String,
    /// Grid entry names, one curve each (their first seed).
    pub(crate) entries: Vec<String>,
}

/// One closed-loop run of the control day.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ControlCase {
    /// Row label (also part of the unit key).
    pub(crate) label: String,
    /// Grid entry whose first seed the NMPC uses; absent: the rule-based policy.
    #[serde(default)]
    pub(crate) model: Option<String>,
    /// Rule-based cases: the constant supply temperature, °C, instead of the scenario's
    /// `rule.t0s_c`.
    #[serde(default)]
    pub(crate) t0s_c: Option<f64>,
    /// NMPC cases: the form of P0 in the NMPC, instead of the scenario's `nmpc.p0_form`.
    #[serde(default)]
    pub(crate) p0_form: Option<nmpc::PowerForm>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Profiles {
    quick: ProfileFile,
    full: ProfileFile,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProfileFile {
    data_samples: usize,
    data_seed: u64,
    seeds: Vec<u64>,
    epochs: usize,
    #[serde(default)]
    patience: Option<usize>,
    #[serde(default)]
    control_steps: Option<usize>,
    #[serde(default)]
    robustness_steps: Option<usize>,
    #[serde(default)]
    selection_seeds: Option<usize>,
    #[serde(default)]
    fidelity_seeds: Option<usize>,
    #[serde(default)]
    expected_minutes: Option<f64>,
}

/// One model of the identification grid.
#[derive(Debug, Clone)]
pub(crate) struct GridEntry {
    /// Name (unit names, figures, control cases), e.g. `pi_gru_54`.
    pub(crate) name: String,
    /// Row label of the tables.
    pub(crate) label: String,
    /// Train config path (normalised).
    pub(crate) config: PathBuf,
    /// Its text (part of the unit key).
    pub(crate) config_text: String,
    /// Data share the config trains on.
    pub(crate) data: DataShare,
    /// At most this many epochs, below the profile's (absent: the profile's).
    pub(crate) max_epochs: Option<usize>,
}

impl GridEntry {
    /// The profile's budget with this entry's epoch cap applied.
    pub(crate) fn budget(&self, profile: &GridBudget) -> GridBudget {
        profile.capped(self.max_epochs)
    }
}

/// The budgets of one profile.
#[derive(Debug, Clone)]
pub(crate) struct Profile {
    /// `quick` or `full` (part of every stage key).
    pub(crate) name: &'static str,
    /// Samples of the full identification data set (the paper: 15690).
    pub(crate) data_samples: usize,
    /// Seed of the MPRBS data set.
    pub(crate) data_seed: u64,
    /// Seeds, epochs and patience of every training of the grid.
    pub(crate) grid: GridBudget,
    /// Closed-loop samples of the control day (absent: the scenario's `steps`).
    pub(crate) control_steps: Option<usize>,
    /// Closed-loop samples of the robustness study's days (absent: `control_steps`).
    pub(crate) robustness_steps: Option<usize>,
    /// Seeds of the model-selection stage: the first `selection_seeds` of the grid's.
    pub(crate) selection_seeds: Vec<u64>,
    /// Seeds of the plant-fidelity stage: the first `fidelity_seeds` of the grid's.
    pub(crate) fidelity_seeds: Vec<u64>,
    /// Expected duration printed at the start, minutes.
    pub(crate) expected_minutes: Option<f64>,
}

/// A study, read and checked, with the texts every stage keys on.
pub(crate) struct Study {
    /// Short name, e.g. `AROMA` (headings; its lower case prefixes figure files).
    pub(crate) name: String,
    /// File name of the results document in the documents directory (`results.md` unless
    /// the study's `document` names another).
    pub(crate) document: String,
    /// The paper's numbers the document compares with (absent: no comparison).
    pub(crate) paper: Option<PaperRef>,
    /// Corrected saving of the perfect-model reference on the control day, % (negative: a
    /// saving).
    pub(crate) perfect_model_saving_pct: Option<f64>,
    /// The study file.
    pub(crate) path: PathBuf,
    pub(crate) network_path: PathBuf,
    pub(crate) network_text: String,
    pub(crate) mprbs_path: PathBuf,
    pub(crate) mprbs_text: String,
    pub(crate) scenario_path: PathBuf,
    /// The observer of the control days instead of the scenario's (`control_observer`).
    pub(crate) control_observer: Option<dhs_control::ObserverKind>,
    /// The control days without the scenario's back-off (`control_no_margin`).
    pub(crate) control_no_margin: bool,
    pub(crate) committed_data: Option<PathBuf>,
    pub(crate) grid: Vec<GridEntry>,
    pub(crate) figures: Vec<FigureSpec>,
    /// Pairs (PI model, standard model) whose FITs the document compares.
    pub(crate) compare: Vec<[String; 2]>,
    pub(crate) control: Vec<ControlCase>,
    /// The robustness study, if the study has one.
    pub(crate) robustness: Option<Robustness>,
    /// The physics-informed loss comparison, if the study has one.
    pub(crate) physics_loss: Option<PhysicsLoss>,
    /// The prediction-trace figure, if the study has one.
    pub(crate) traces: Option<TraceSpec>,
    /// The linear baselines of stage 3c (empty: no such stage).
    pub(crate) linear: Vec<LinearEntry>,
    /// The model-selection stage, if the study has one.
    pub(crate) selection: Option<Selection>,
    /// The plant-fidelity stage, if the study has one.
    pub(crate) fidelity: Option<Fidelity>,
    pub(crate) profile: Profile,
}

/// A name of units and files: non-empty, `[A-Za-z0-9_-]`.
fn valid_name(name: &str) -> bool {
    !name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

/// Reads `[selection]`: unique valid names, at least one model and one optimizer, each
/// optimizer's hyperparameters in range, the configs' texts.
fn read_selection(
    sel: &SelectionFile,
    ctx: &str,
    resolve: &dyn Fn(&Path) -> PathBuf,
) -> anyhow::Result<Selection> {
    if sel.model.is_empty() || sel.optimizer.is_empty() {
        bail!(
            "{ctx}: `[selection]`: at least one `[[selection.model]]` and one `[[selection.optimizer]]`"
        );
    }
    let mut models: Vec<SelectionModel> = Vec::new();
    for m in &sel.model {
        if !valid_name(&m.name) || models.iter().any(|e| e.name == m.name) {
            bail!("{ctx}: `[[selection.model]]` `{}`: a new name of [A-Za-z0-9_-]", m.name);
        }
        let config = resolve(&m.config);
        let config_text = crate::fsutil::read_text(&config)
            .with_context(|| format!("{ctx}: `[[selection.model]]` `{}`", m.name))?;
        models.push(SelectionModel {
            name: m.name.clone(),
            label: m.label.clone(),
            config,
            config_text,
        });
    }
    let mut optimizers: Vec<SelectionOptimizer> = Vec::new();
    for o in &sel.optimizer {
        if !valid_name(&o.name) || optimizers.iter().any(|e| e.name == o.name) {
            bail!("{ctx}: `[[selection.optimizer]]` `{}`: a new name of [A-Za-z0-9_-]", o.name);
        }
        let probe = rnn_core::TrainConfig { optimizer: o.optimizer, ..Default::default() };
        probe
            .validate()
            .with_context(|| format!("{ctx}: `[[selection.optimizer]]` `{}`", o.name))?;
        optimizers.push(o.clone());
    }
    Ok(Selection { models, optimizers })
}

/// Reads `[fidelity]`: a readable network, a non-empty label, at least one entry, every entry
/// a grid entry on the full data, none twice.
fn read_fidelity(
    f: &FidelityFile,
    ctx: &str,
    grid: &[GridEntry],
    resolve: &dyn Fn(&Path) -> PathBuf,
) -> anyhow::Result<Fidelity> {
    if f.label.trim().is_empty() {
        bail!("{ctx}: `[fidelity]` field `label`: must not be empty");
    }
    if f.entries.is_empty() {
        bail!("{ctx}: `[fidelity]` field `entries`: at least one grid entry");
    }
    for (i, name) in f.entries.iter().enumerate() {
        let Some(e) = grid.iter().find(|g| g.name == *name) else {
            bail!("{ctx}: `[fidelity]` field `entries`: `{name}` is not a grid entry");
        };
        if e.data != DataShare::Full {
            bail!(
                "{ctx}: `[fidelity]` field `entries`: `{name}` trains on half the data; the \
                 stage needs grid entries with `data = \"full\"`"
            );
        }
        if f.entries[..i].contains(name) {
            bail!("{ctx}: `[fidelity]` field `entries`: `{name}` named twice");
        }
    }
    let network_path = resolve(&f.network);
    let network_text = crate::fsutil::read_text(&network_path)
        .with_context(|| format!("{ctx}: `[fidelity]` field `network`"))?;
    Ok(Fidelity { network_path, network_text, label: f.label.clone(), entries: f.entries.clone() })
}

/// `a/b/../c` -> `a/c`, `./a` -> `a` (no file system access).
pub(crate) fn normalise(path: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                let last = out.components().next_back();
                if matches!(last, Some(Component::Normal(_))) {
                    out.pop();
                } else if !matches!(last, Some(Component::RootDir | Component::Prefix(_))) {
                    out.push("..");
                }
            }
            c => out.push(c.as_os_str()),
        }
    }
    if out.as_os_str().is_empty() { PathBuf::from(".") } else { out }
}

impl Study {
    /// Reads the study at `path` for the `quick` or full profile; errors name the file and
    /// the field or entry.
    pub(crate) fn read(path: &Path, quick: bool) -> anyhow::Result<Study> {
        let text = crate::fsutil::read_text(path)?;
        let file: StudyFile = crate::csvio::parse_toml(path, &text)?;
        let ctx = || format!("{}", path.display());
        let dir = path.parent().unwrap_or(Path::new("."));
        let resolve = |p: &Path| normalise(&dir.join(p));
        if file.name.trim().is_empty() {
            bail!("{}: field `name`: must not be empty", path.display());
        }
        let document = file.document.clone().unwrap_or_else(|| "results.md".to_string());
        if document.contains('/') || !document.ends_with(".md") || document.len() < 4 {
            bail!("{}: field `document`: a plain `*.md` file name, got {document:?}", ctx());
        }
        let network_path = resolve(&file.network);
        let network_text = crate::fsutil::read_text(&network_path).context("field `network`")?;
        let mprbs_path = resolve(&file.mprbs);
        let mprbs_text = crate::fsutil::read_text(&mprbs_path).context("field `mprbs`")?;
        let scenario_path = resolve(&file.scenario);
        if !scenario_path.is_file() {
            bail!(
                "{}: field `scenario`: {} is not a file",
                path.display(),
                scenario_path.display()
            );
        }
        if file.grid.is_empty() {
            bail!("{}: `[[grid]]`: at least one entry", path.display());
        }
        let mut grid = Vec::new();
        for (i, e) in file.grid.iter().enumerate() {
            if !valid_name(&e.name) {
                bail!("{}: grid entry {}: `name` = {:?}: use [A-Za-z0-9_-]", ctx(), i + 1, e.name);
            }
            if grid.iter().any(|g: &GridEntry| g.name == e.name) {
                bail!("{}: grid entry `{}`: name used twice", ctx(), e.name);
            }
            if e.max_epochs == Some(0) {
                bail!("{}: grid entry `{}`: `max_epochs` must be at least 1", ctx(), e.name);
            }
            let config = resolve(&e.config);
            let config_text = crate::fsutil::read_text(&config)
                .with_context(|| format!("{}: grid entry `{}`", ctx(), e.name))?;
            grid.push(GridEntry {
                name: e.name.clone(),
                label: e.label.clone(),
                config,
                config_text,
                data: e.data,
                max_epochs: e.max_epochs,
            });
        }
        let known = |name: &str| grid.iter().any(|g| g.name == name);
        for f in &file.figure {
            if let Some(bad) = f.entries.iter().find(|n| !known(n)) {
                bail!("{}: figure `{}`: `{bad}` is not a grid entry", ctx(), f.file);
            }
            if f.file.contains('/') || !f.file.ends_with(".svg") {
                bail!("{}: figure `{}`: `file` must be a plain `*.svg` name", ctx(), f.file);
            }
        }
        if let Some(t) = &file.traces {
            if let Some(bad) = t.entries.iter().find(|n| !known(n)) {
                bail!("{}: `[traces]` field `entries`: `{bad}` is not a grid entry", ctx());
            }
            if t.file.contains('/') || !t.file.ends_with(".svg") {
                bail!("{}: `[traces]` field `file`: a plain `*.svg` name", ctx());
            }
            use dhs_signals::Signal;
            let output = |n: &str| {
                matches!(
                    Signal::parse(n),
                    Some(Signal::T0r | Signal::Q0 | Signal::Ts(_) | Signal::Tc(_) | Signal::Qc(_))
                )
            };
            if t.days.is_some_and(|d| !(d > 0.0 && d.is_finite())) {
                bail!("{}: `[traces]` field `days`: must be positive", ctx());
            }
            if let Some(bad) = t.signals.iter().find(|n| !output(n)) {
                bail!("{}: `[traces]` field `signals`: `{bad}` is not a model output", ctx());
            }
        }
        for pair in &file.compare {
            if let Some(bad) = pair.iter().find(|n| !known(n)) {
                bail!("{}: `compare`: `{bad}` is not a grid entry", ctx());
            }
        }
        if file.control.is_empty() {
            bail!("{}: `[[control]]`: at least one case", ctx());
        }
        for c in &file.control {
            if let Some(m) = &c.model
                && !known(m)
            {
                bail!("{}: control case `{}`: model `{m}` is not a grid entry", ctx(), c.label);
            }
            match (c.t0s_c, &c.model) {
                (Some(_), Some(_)) => bail!(
                    "{}: control case `{}`: `t0s_c` is for rule-based cases (no `model`)",
                    ctx(),
                    c.label
                ),
                (Some(t), None) if !t.is_finite() => {
                    bail!("{}: control case `{}`: `t0s_c` must be finite", ctx(), c.label)
                }
                _ => {}
            }
            if c.p0_form.is_some() && c.model.is_none() {
                bail!(
                    "{}: control case `{}`: `p0_form` is for NMPC cases (with `model`)",
                    ctx(),
                    c.label
                );
            }
        }
        if let Some(paper) = &file.paper {
            let grid_names: Vec<&String> = paper.grid.keys().collect();
            let control_names: Vec<&String> = paper.control.keys().collect();
            for (table, names) in [("paper.grid", grid_names), ("paper.control", control_names)] {
                if let Some(bad) = names.into_iter().find(|n| !known(n)) {
                    bail!("{}: `[{table}.{bad}]`: `{bad}` is not a grid entry", ctx());
                }
            }
        }
        let (name, p) =
            if quick { ("quick", &file.profiles.quick) } else { ("full", &file.profiles.full) };
        let field = |f: &str| format!("{}: [profiles.{name}] field `{f}`", ctx());
        if p.data_samples < 4 {
            bail!("{}: must be >= 4", field("data_samples"));
        }
        if p.seeds.is_empty() {
            bail!("{}: at least one seed", field("seeds"));
        }
        if p.epochs == 0 {
            bail!("{}: must be >= 1", field("epochs"));
        }
        if p.control_steps == Some(0) {
            bail!("{}: must be >= 1", field("control_steps"));
        }
        if p.robustness_steps == Some(0) {
            bail!("{}: must be >= 1", field("robustness_steps"));
        }
        if let Some(n) = p.selection_seeds
            && !(1..=p.seeds.len()).contains(&n)
        {
            bail!(
                "{}: must be in 1..={} (the profile's seeds)",
                field("selection_seeds"),
                p.seeds.len()
            );
        }
        if let Some(n) = p.fidelity_seeds
            && !(1..=p.seeds.len()).contains(&n)
        {
            bail!(
                "{}: must be in 1..={} (the profile's seeds)",
                field("fidelity_seeds"),
                p.seeds.len()
            );
        }
        if let Some(r) = &file.robustness {
            if let Some(bad) = r.models.iter().find(|n| !known(n)) {
                bail!("{}: `[robustness]` field `models`: `{bad}` is not a grid entry", ctx());
            }
            for v in &r.variant {
                if let Some(a) = &v.backoff_adaptive {
                    if v.backoff_model_quantile.is_some() {
                        bail!(
                            "{}: `[[robustness.variant]]` `{}`: backoff_adaptive and \
                             backoff_model_quantile exclude each other",
                            ctx(),
                            v.label
                        );
                    }
                    if let Err(e) = a.validate() {
                        bail!(
                            "{}: `[[robustness.variant]]` `{}`: backoff_adaptive: {e}",
                            ctx(),
                            v.label
                        );
                    }
                }
                if let Some(b) = v.backoff_ts_min_k
                    && !(b.is_finite() && b >= 0.0)
                {
                    bail!(
                        "{}: `[[robustness.variant]]` `{}`: backoff_ts_min_k must be >= 0, got {b}",
                        ctx(),
                        v.label
                    );
                }
                if let Some(std) = v.forecast_relative_std
                    && !(0.0..1.0).contains(&std)
                {
                    bail!(
                        "{}: `[[robustness.variant]]` `{}`: forecast_relative_std must be in \
                         [0, 1), got {std}",
                        ctx(),
                        v.label
                    );
                }
            }
        }
        let physics_loss = match &file.physics_loss {
            None => None,
            Some(p) => {
                if !known(&p.baseline) {
                    bail!(
                        "{}: `[physics_loss]` field `baseline`: `{}` is not a grid entry",
                        ctx(),
                        p.baseline
                    );
                }
                let config = resolve(&p.config);
                let config_text = crate::fsutil::read_text(&config)
                    .with_context(|| format!("{}: `[physics_loss]` field `config`", ctx()))?;
                Some(PhysicsLoss {
                    baseline: p.baseline.clone(),
                    config,
                    config_text,
                    label: p.label.clone(),
                })
            }
        };
        let mut linear = Vec::new();
        for e in file.linear.iter().flat_map(|l| &l.models) {
            if !valid_name(&e.name) || linear.iter().any(|l: &LinearEntry| l.name == e.name) {
                bail!("{}: `[linear]` model `{}`: a new name of [A-Za-z0-9_-]", ctx(), e.name);
            }
            let config = resolve(&e.config);
            let config_text = crate::fsutil::read_text(&config)
                .with_context(|| format!("{}: `[linear]` model `{}`", ctx(), e.name))?;
            linear.push(LinearEntry {
                name: e.name.clone(),
                label: e.label.clone(),
                config,
                config_text,
            });
        }
        let selection = match &file.selection {
            None => None,
            Some(sel) => Some(read_selection(sel, &ctx(), &resolve)?),
        };
        let fidelity = match &file.fidelity {
            None => None,
            Some(f) => Some(read_fidelity(f, &ctx(), &grid, &resolve)?),
        };
        let selection_seeds = p.seeds[..p.selection_seeds.unwrap_or(p.seeds.len())].to_vec();
        let fidelity_seeds = p.seeds[..p.fidelity_seeds.unwrap_or(p.seeds.len())].to_vec();
        let profile = Profile {
            name,
            data_samples: p.data_samples,
            data_seed: p.data_seed,
            grid: GridBudget { seeds: p.seeds.clone(), epochs: p.epochs, patience: p.patience },
            control_steps: p.control_steps,
            robustness_steps: p.robustness_steps.or(p.control_steps),
            selection_seeds,
            fidelity_seeds,
            expected_minutes: p.expected_minutes,
        };
        Ok(Study {
            name: file.name.clone(),
            document,
            paper: file.paper,
            perfect_model_saving_pct: file.perfect_model_saving_pct,
            path: normalise(path),
            network_path,
            network_text,
            mprbs_path,
            mprbs_text,
            scenario_path,
            control_observer: file.control_observer,
            control_no_margin: file.control_no_margin,
            committed_data: file.committed_data.as_deref().map(resolve),
            grid,
            figures: file.figure,
            compare: file.compare,
            control: file.control,
            robustness: file.robustness,
            physics_loss,
            traces: file.traces,
            linear,
            selection,
            fidelity,
            profile,
        })
    }

    /// Lower-case name with non-alphanumerics as `_`: the prefix of the study's figure files.
    pub(crate) fn slug(&self) -> String {
        self.name
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() { c.to_ascii_lowercase() } else { '_' })
            .collect()
    }

    /// File name under `figures/` of a figure every study draws (`control_day.svg`): the name
    /// itself for a study writing `results.md`, prefixed by the slug (`city150_control_day.svg`)
    /// for one writing its own document, so two studies' figures never overwrite each other.
    pub(crate) fn figure_file(&self, base: &str) -> String {
        if self.document == "results.md" {
            base.to_string()
        } else {
            format!("{}_{base}", self.slug())
        }
    }

    /// The paper's identification results for grid entry `name`.
    pub(crate) fn paper_model(&self, name: &str) -> Option<&PaperModel> {
        self.paper.as_ref()?.grid.get(name)
    }

    /// The paper's control results for a control case (`None`: the rule-based policy).
    pub(crate) fn paper_control(&self, model: Option<&str>) -> Option<&PaperControl> {
        let paper = self.paper.as_ref()?;
        match model {
            Some(name) => paper.control.get(name),
            None => paper.rule.as_ref(),
        }
    }

    /// Position of the grid entry `name`.
    pub(crate) fn entry(&self, name: &str) -> Option<usize> {
        self.grid.iter().position(|g| g.name == name)
    }
}
