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
use super::store::KeyHasher;

/// The default study: the paper's experiments on AROMA.
pub(crate) const DEFAULT_STUDY: &str = "configs/reproduce/aroma.toml";

/// A study file as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct StudyFile {
    name: String,
    network: PathBuf,
    mprbs: PathBuf,
    scenario: PathBuf,
    #[serde(default)]
    committed_data: Option<PathBuf>,
    #[serde(default)]
    paper: bool,
    grid: Vec<EntryFile>,
    #[serde(default)]
    figure: Vec<FigureSpec>,
    #[serde(default)]
    compare: Vec<[String; 2]>,
    control: Vec<ControlCase>,
    profiles: Profiles,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct EntryFile {
    name: String,
    label: String,
    config: PathBuf,
    data: DataShare,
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
    /// Expected duration printed at the start, minutes.
    pub(crate) expected_minutes: Option<f64>,
}

impl Profile {
    /// The hasher every stage key starts from.
    pub(crate) fn key(&self) -> KeyHasher {
        let mut h = KeyHasher::new("reproduce-paper/1");
        h.str(self.name);
        h
    }
}

/// A study, read and checked, with the texts every stage keys on.
pub(crate) struct Study {
    /// Short name, e.g. `AROMA` (headings; its lower case prefixes figure files).
    pub(crate) name: String,
    /// Whether the document compares with the paper's numbers.
    pub(crate) paper: bool,
    /// The study file.
    pub(crate) path: PathBuf,
    pub(crate) network_path: PathBuf,
    pub(crate) network_text: String,
    pub(crate) mprbs_path: PathBuf,
    pub(crate) mprbs_text: String,
    pub(crate) scenario_path: PathBuf,
    pub(crate) committed_data: Option<PathBuf>,
    pub(crate) grid: Vec<GridEntry>,
    pub(crate) figures: Vec<FigureSpec>,
    /// Pairs (PI model, standard model) whose FITs the document compares.
    pub(crate) compare: Vec<[String; 2]>,
    pub(crate) control: Vec<ControlCase>,
    pub(crate) profile: Profile,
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
            let valid_name = !e.name.is_empty()
                && e.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
            if !valid_name {
                bail!("{}: grid entry {}: `name` = {:?}: use [A-Za-z0-9_-]", ctx(), i + 1, e.name);
            }
            if grid.iter().any(|g: &GridEntry| g.name == e.name) {
                bail!("{}: grid entry `{}`: name used twice", ctx(), e.name);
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
        let profile = Profile {
            name,
            data_samples: p.data_samples,
            data_seed: p.data_seed,
            grid: GridBudget { seeds: p.seeds.clone(), epochs: p.epochs, patience: p.patience },
            control_steps: p.control_steps,
            expected_minutes: p.expected_minutes,
        };
        Ok(Study {
            name: file.name.clone(),
            paper: file.paper,
            path: normalise(path),
            network_path,
            network_text,
            mprbs_path,
            mprbs_text,
            scenario_path,
            committed_data: file.committed_data.as_deref().map(resolve),
            grid,
            figures: file.figure,
            compare: file.compare,
            control: file.control,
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

    /// Position of the grid entry `name`.
    pub(crate) fn entry(&self, name: &str) -> Option<usize> {
        self.grid.iter().position(|g| g.name == name)
    }
}
