//! `cargo xtask control`: the closed-loop day (`docs/formats.md` §3, §6; the paper's "Control
//! results"), a thin shell over the `dhs-control` library: it reads the network, the scenario,
//! its day profile and the model directory, runs `dhs_control::run_day` with a progress bar,
//! and writes `summary.json` and `trajectory.csv` atomically.

#[cfg(test)]
mod tests;

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use dhs_control::{
    ControlModel, DayProfile, DaySummary, ForecastConfig, MeasurementNoise, ObserverKind, Policy,
    Scenario, run_day, trajectory_csv,
};
use dhs_graph::Network;

use crate::fsutil::{read_text, write_atomic};

/// Which controller runs the day.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ControllerKind {
    /// Economic NMPC on the identified model (`--model`).
    Nmpc,
    /// Constant supply temperature `rule.t0s_c`.
    Rule,
    /// The scenario's `[heating_curve]` on the profile's outdoor temperature `T_out`.
    HeatingCurve,
}

/// Options of `cargo xtask control`.
#[derive(clap::Args)]
pub struct ControlArgs {
    /// Network description (TOML, docs/formats.md §2).
    #[arg(long)]
    network: PathBuf,
    /// Scenario TOML (e.g. `configs/control/aroma_day.toml`).
    #[arg(long)]
    scenario: PathBuf,
    /// Controller.
    #[arg(long, value_enum)]
    controller: ControllerKind,
    /// Model directory (`model.json` + `model.safetensors`, docs/formats.md §5); required for nmpc.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Output directory: `summary.json` and `trajectory.csv`.
    #[arg(long)]
    out: PathBuf,
    /// Observer, instead of the scenario's `observer.kind` (the paper's is `open-loop`).
    #[arg(long, value_enum)]
    observer: Option<ObserverArg>,
    /// With `--controller heating-curve`: first commission the curve, the lowest parallel
    /// shift in [-20, 30] K (to 0.05 K) whose run of the scenario keeps every load's lower
    /// supply-temperature bound, written to `heating_curve_tuning.json`; then run with it.
    #[arg(long)]
    tune: bool,
    /// Runs a part of a period scenario: from this calendar day (MM-DD; the scenario's
    /// `start` names the profile's first day), after the scenario's rule-based pre-run over
    /// the samples before it. With `--days`.
    #[arg(long, requires = "days")]
    start: Option<String>,
    /// Days of the part run by `--start`.
    #[arg(long, requires = "start")]
    days: Option<usize>,
    /// Drops the scenario's back-off of the lower supply-temperature bounds (fixed and
    /// adaptive margins): with `--observer open-loop`, the paper's NMPC.
    #[arg(long)]
    no_margin: bool,
    /// The NMPC gets the true demands (`forecast.kind = "perfect"`) instead of the scenario's
    /// forecast, e.g. the day-ahead forecaster of a season scenario.
    #[arg(long)]
    perfect_forecast: bool,
}

/// `--observer`: the scenario's `observer.kind` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum ObserverArg {
    /// The model alone (the paper's).
    OpenLoop,
    /// EKF on the model state.
    Ekf,
    /// Open-loop state and output disturbances.
    OffsetFree,
    /// EKF on the model state and the output disturbances.
    EkfOffsetFree,
}

impl From<ObserverArg> for ObserverKind {
    fn from(a: ObserverArg) -> ObserverKind {
        match a {
            ObserverArg::OpenLoop => ObserverKind::OpenLoop,
            ObserverArg::Ekf => ObserverKind::Ekf,
            ObserverArg::OffsetFree => ObserverKind::OffsetFree,
            ObserverArg::EkfOffsetFree => ObserverKind::EkfOffsetFree,
        }
    }
}

/// Changes to a scenario after it is read (each `None` leaves the scenario's value): fewer
/// samples, another observer, a multiplicative demand forecast error, measurement noise, a
/// back-off of the T_s lower bound, the rule's set-point, the NMPC's form of P0.
#[derive(Debug, Clone, Copy, Default)]
pub struct Adjust<'a> {
    /// The number of control steps, instead of the scenario's `steps`.
    pub steps: Option<usize>,
    /// The state observer, instead of the scenario's `[observer] kind`.
    pub observer: Option<ObserverKind>,
    /// A multiplicative demand forecast error of this relative standard deviation.
    pub forecast_relative_std: Option<f64>,
    /// The measurement noise, instead of the scenario's.
    pub noise: Option<MeasurementNoise>,
    /// The back-off of the loads' lower T_s bounds: when any of these three is set, they
    /// replace the scenario's whole `[backoff]` (an unset one is 0 or absent).
    pub backoff_ts_min_k: Option<f64>,
    /// `backoff.model_quantile`: the quantile of the model's validation error added to the
    /// fixed back-off (see `backoff_ts_min_k`).
    pub backoff_model_quantile: Option<f64>,
    /// `backoff.adaptive`: adaptive back-off margins (see `backoff_ts_min_k`).
    pub backoff_adaptive: Option<nmpc::AdaptiveConfig>,
    /// The rule-based policy's supply temperature, instead of the scenario's `rule.t0s_c`.
    pub rule_t0s_c: Option<f64>,
    /// The NMPC's form of P0, instead of the scenario's `nmpc.p0_form`.
    pub p0_form: Option<nmpc::PowerForm>,
    /// The true demands as the forecast, instead of the scenario's `[forecast]`.
    pub perfect_forecast: bool,
    /// Commission the heating curve's shift before the day (`--tune`).
    pub tune_heating_curve: bool,
    /// A part of a period scenario: its first calendar day (MM-DD) and its days.
    pub part: Option<(&'a str, usize)>,
    /// The model's identification data: its validation-error quantiles are computed from
    /// them when its `model.json` does not record them.
    pub validation_data: Option<&'a pi_rnn::Table>,
}

impl Adjust<'_> {
    /// Applies the changes to a scenario.
    pub fn apply(&self, sc: &mut Scenario) {
        if let Some(n) = self.steps {
            sc.steps = n;
        }
        if let Some(kind) = self.observer {
            sc.observer.kind = kind;
        }
        if self.perfect_forecast {
            sc.forecast = ForecastConfig::perfect();
        }
        if let Some(relative_std) = self.forecast_relative_std {
            sc.forecast = ForecastConfig::multiplicative(relative_std);
        }
        if let Some(noise) = self.noise {
            sc.noise = noise;
        }
        // Any back-off change replaces the scenario's whole back-off (fixed, model quantile
        // and adaptive margins), so that a fixed margin never stacks on the scenario's
        // adaptive ones; `backoff_ts_min_k = Some(0.0)` alone is no margin at all.
        if self.backoff_ts_min_k.is_some()
            || self.backoff_model_quantile.is_some()
            || self.backoff_adaptive.is_some()
        {
            sc.backoff.ts_min_k = self.backoff_ts_min_k.unwrap_or(0.0);
            sc.backoff.model_quantile = self.backoff_model_quantile;
            sc.backoff.adaptive = self.backoff_adaptive;
        }
        if let Some(t) = self.rule_t0s_c {
            sc.rule.t0s_c = t;
        }
        if let Some(f) = self.p0_form {
            sc.nmpc.p0_form = f;
        }
    }
}

/// Reads `DIR/model.json` and `DIR/model.safetensors` into a model in physical units; errors
/// name the file. Without recorded validation-error quantiles and with `validation_data`,
/// computes them from those data (the model's recorded split and washout).
pub fn load_model(
    dir: &Path,
    validation_data: Option<&pi_rnn::Table>,
) -> anyhow::Result<ControlModel> {
    let json_path = dir.join("model.json");
    let st_path = dir.join("model.safetensors");
    let text = read_text(&json_path)?;
    let bytes =
        std::fs::read(&st_path).with_context(|| format!("{}: cannot read", st_path.display()))?;
    let loaded = pi_rnn::LoadedModel::from_bytes(&text, &bytes)
        .with_context(|| format!("{} + {}", json_path.display(), st_path.display()))?;
    let computed = match validation_data {
        Some(table) if loaded.validation_error().is_none() => Some(
            loaded
                .compute_validation_error(table)
                .with_context(|| format!("{}: validation error", dir.display()))?,
        ),
        _ => None,
    };
    let mut m = ControlModel::from_loaded(loaded)
        .with_context(|| format!("{} + {}", json_path.display(), st_path.display()))?;
    if computed.is_some() {
        m.validation_error = computed;
    }
    m.description = format!("{} from {}", m.description, dir.display());
    Ok(m)
}

/// A scenario file with its day profile, read and checked against the network.
pub struct ScenarioFiles {
    /// The parsed scenario.
    pub scenario: Scenario,
    /// The day profile, one value per sample.
    pub profile: DayProfile,
    /// The scenario's text and the day's (for the content hash).
    pub texts: [String; 2],
    /// Where the day profile was read from.
    pub day_path: PathBuf,
}

/// Reads the scenario at `path` and its day profile (path relative to the scenario); errors
/// name the file and the field or row.
pub fn read_scenario(path: &Path, network: &Network) -> anyhow::Result<ScenarioFiles> {
    let text = read_text(path)?;
    let scenario =
        Scenario::from_toml_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let day_path = path.parent().unwrap_or(Path::new(".")).join(&scenario.day);
    let day_text = read_text(&day_path).context("scenario field `day`")?;
    let profile = DayProfile::from_csv_for_network(&day_text, network, scenario.steps_per_hour())
        .map_err(|e| anyhow::anyhow!("{}: {e}", day_path.display()))?;
    if profile.days(scenario.ts_min.steps_per_day).is_none() {
        bail!(
            "{}: the profile has {} samples of {} s, not a whole number of days of \
             `nmpc.steps_per_day` = {}",
            path.display(),
            profile.len(),
            scenario.tau_s,
            scenario.ts_min.steps_per_day
        );
    }
    Ok(ScenarioFiles { scenario, profile, texts: [text, day_text], day_path })
}

/// The calendar day (`MM-DD`, 365-day calendar) `days` after `start`.
fn calendar_day(start: &str, days: usize) -> String {
    const MONTH_DAYS: [usize; 12] = [31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31];
    let mut doy = (dhs_control::month_day(start).unwrap_or_default() + days) % 365;
    let mut month = 0;
    while doy >= MONTH_DAYS[month] {
        doy -= MONTH_DAYS[month];
        month += 1;
    }
    format!("{:02}-{:02}", month + 1, doy + 1)
}

/// A profile of several days is a period: the run (its test days from `first_day`) must lie
/// inside it. Otherwise an error naming the profile file, the days it covers and the first
/// day of the run it lacks (calendar days when the scenario has `start`), before anything
/// runs or is written.
fn check_covered(files: &ScenarioFiles, scenario_path: &Path, part: bool) -> anyhow::Result<()> {
    let sc = &files.scenario;
    let per_day = sc.ts_min.steps_per_day;
    let days = files.profile.days(per_day).unwrap_or(0);
    let needed = sc.first_day + sc.steps.div_ceil(per_day);
    if days <= 1 || needed <= days {
        return Ok(());
    }
    let name = |d: usize| match &sc.start {
        Some(start) => calendar_day(start, d),
        None => format!("day {d}"),
    };
    let asked = if part {
        format!("`--start {} --days {}`", name(sc.first_day), needed - sc.first_day)
    } else {
        format!("`steps` = {} of {}", sc.steps, scenario_path.display())
    };
    let first_missing = sc.first_day.max(days);
    bail!(
        "{}: the profile covers {} … {} ({days} days); {asked} runs {} … {}, and {} is not in it",
        files.day_path.display(),
        name(0),
        name(days - 1),
        name(sc.first_day),
        name(needed - 1),
        name(first_missing)
    );
}

/// Runs `cargo xtask control`.
pub fn run(args: ControlArgs) -> anyhow::Result<()> {
    if args.tune && args.controller != ControllerKind::HeatingCurve {
        bail!("--tune commissions the heating curve: it needs --controller heating-curve");
    }
    let adjust = Adjust {
        observer: args.observer.map(ObserverKind::from),
        tune_heating_curve: args.tune,
        perfect_forecast: args.perfect_forecast,
        part: args.start.as_deref().zip(args.days),
        backoff_ts_min_k: args.no_margin.then_some(0.0),
        ..Adjust::default()
    };
    control_day(
        &args.network,
        &args.scenario,
        args.controller,
        args.model.as_deref(),
        &adjust,
        &args.out,
    )
    .map(|_| ())
}

/// One closed-loop day: reads the network, scenario and model, runs the day (with
/// `steps` test-day samples instead of the scenario's when given) and writes
/// `out/summary.json` and `out/trajectory.csv`. Returns the summary.
pub fn control_day(
    network_path: &Path,
    scenario_path: &Path,
    controller: ControllerKind,
    model_dir: Option<&Path>,
    adjust: &Adjust,
    out: &Path,
) -> anyhow::Result<DaySummary> {
    let network = crate::csvio::read_network(network_path)?;
    let mut files = read_scenario(scenario_path, &network)?;
    let tuning_path = out.join("heating_curve_tuning.json");
    let mut outputs =
        vec![out.join("trajectory.csv"), out.join("summary.json"), out.join("days.csv")];
    if adjust.tune_heating_curve {
        outputs.push(tuning_path.clone());
    }
    let mut inputs = vec![network_path, scenario_path, files.day_path.as_path()];
    inputs.extend(model_dir);
    crate::fsutil::check_outputs(&outputs, &inputs)?;
    adjust.apply(&mut files.scenario);
    if let Some((from, days)) = adjust.part {
        let sc = &mut files.scenario;
        let Some(start) = &sc.start else {
            bail!(
                "{}: --start needs the scenario's `start`, the calendar day of its profile's \
                 first day",
                scenario_path.display()
            );
        };
        sc.first_day = dhs_control::days_between(start, from)
            .with_context(|| format!("--start {from:?}: expected a calendar day MM-DD"))?;
        if days == 0 {
            bail!("--days 0: a part has at least one day");
        }
        sc.steps = days.saturating_mul(sc.ts_min.steps_per_day);
    }
    files.scenario.validate().with_context(|| format!("{}", scenario_path.display()))?;
    check_covered(&files, scenario_path, adjust.part.is_some())?;
    let model = match (model_dir, controller) {
        (Some(dir), ControllerKind::Nmpc) => Some(load_model(dir, adjust.validation_data)?),
        (None, ControllerKind::Nmpc) => bail!("--controller nmpc needs --model DIR"),
        (_, ControllerKind::Rule | ControllerKind::HeatingCurve) => None,
    };
    let policy = match (&model, controller) {
        (Some(m), _) => Policy::Nmpc(m),
        (None, ControllerKind::HeatingCurve) => Policy::HeatingCurve,
        (None, _) => Policy::Rule,
    };
    if adjust.tune_heating_curve {
        let t = dhs_control::tune_shift(
            &network,
            &files.scenario,
            &files.profile,
            dhs_control::TuningTarget::default(),
        )
        .with_context(|| format!("{}: tuning the heating curve", scenario_path.display()))?;
        let text = serde_json::to_string_pretty(&t)? + "\n";
        write_atomic(&tuning_path, text.as_bytes())?;
        eprintln!(
            "heating curve: lowest shift {:+.2} K holding every bound ({} runs) -> {}",
            t.shift_k,
            t.trials.len(),
            tuning_path.display()
        );
        if let Some(h) = files.scenario.heating_curve.as_mut() {
            h.shift_k = t.shift_k;
        }
    }
    let sc = &files.scenario;
    let bar = indicatif::ProgressBar::new(sc.steps as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix} [{bar:40}] {pos}/{len} samples, {elapsed} ({eta} left) {msg}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar.set_prefix(policy.name());
    let run = run_day(&network, sc, &files.profile, policy, &mut |k, cost| {
        bar.set_position(k as u64);
        bar.set_message(format!("{cost:.1} EUR"));
    })
    .with_context(|| format!("{}", scenario_path.display()))?;
    bar.finish_and_clear();
    let [sc_text, day_text] = &files.texts;
    let hash = crate::hash::hash_hex(&[sc_text.as_bytes(), day_text.as_bytes()]);
    let summary = DaySummary::new(&run, sc, policy, &hash);
    let values = [
        ("cost_eur", summary.cost_eur),
        ("mean_loss_kw", summary.mean_loss_kw),
        ("violation_kh", summary.violation_kh),
        ("heat_mwh", summary.heat_mwh),
    ];
    crate::fsutil::check_finite(
        |k| format!("{}: `{}`", out.join("summary.json").display(), values[k].0),
        values.iter().map(|(_, v)| v),
    )?;
    let text = serde_json::to_string_pretty(&summary)? + "\n";
    write_atomic(&out.join("trajectory.csv"), trajectory_csv(&network, &run, sc.tau_s).as_bytes())?;
    write_atomic(&out.join("summary.json"), text.as_bytes())?;
    if !summary.days.is_empty() {
        write_atomic(&out.join("days.csv"), dhs_control::DayRow::csv(&summary.days).as_bytes())?;
    }
    let m = &run.metrics;
    eprintln!(
        "{}: cost {:.2} EUR (corrected for storage {:.2} EUR), stored heat {:+.3} MWh, \
         mean loss {:.1} kW, violation {:.3} K h, mean solve {:.3} s -> {}",
        summary.controller,
        m.cost_eur,
        m.cost_corrected_eur,
        m.stored_heat_change_mwh,
        m.mean_loss_kw,
        m.violation_kh,
        summary.mean_solve_s,
        out.display()
    );
    Ok(summary)
}
