//! `cargo xtask forecast`: the backtest of the day-ahead demand forecaster
//! (`dhs_control::forecaster`) on an hourly history (`docs/formats.md` §15), or directly on a
//! profile of `cargo xtask demand` with its `<stem>.meta.json`: fitted on the hours before
//! `--split`, tested from every hour after it, with and without weather input; `R.json`
//! (`docs/formats.md` §15) holds the MAPE of the network total over the test period, per
//! lead hour and per load, and the seed.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use dhs_control::DayProfile;
use dhs_control::forecaster::{
    Backtest, History, MAX_HORIZON_H, Scores, WeatherErrorModel, backtest,
};
use dhs_signals::Signal;
use dhs_signals::weather::Weather;
use serde::{Deserialize, Serialize};

use crate::fsutil;

/// Options of `cargo xtask forecast`.
#[derive(clap::Args)]
#[command(group(clap::ArgGroup::new("input").required(true).args(["history", "profile"])))]
pub struct ForecastArgs {
    /// History CSV: `time` (ISO 8601, consecutive hours), `T_out` (°C), `P_<id>` and/or
    /// `P_total` (kW).
    #[arg(long)]
    history: Option<PathBuf>,
    /// Instead of a history: a profile written by `cargo xtask demand` (its
    /// `<stem>.meta.json` beside it gives the first hour and the design powers).
    #[arg(long)]
    profile: Option<PathBuf>,
    /// First hour of the test period (ISO 8601, e.g. 2010-12-01T00:00); the fit uses the
    /// hours before it.
    #[arg(long)]
    split: String,
    /// Forecast horizon, hours (1 … 168).
    #[arg(long, default_value_t = 24)]
    horizon_h: usize,
    /// Seed of the weather-forecast errors (ChaCha8, one stream per forecast origin).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Standard deviation of the weather-forecast error at lead 1 h, K.
    #[arg(long, default_value_t = WeatherErrorModel::default().sigma_1h_k)]
    sigma_1h_k: f64,
    /// Standard deviation of the weather-forecast error at lead 24 h, K.
    #[arg(long, default_value_t = WeatherErrorModel::default().sigma_24h_k)]
    sigma_24h_k: f64,
    /// Correlation of the weather-forecast errors of successive leads, in [0, 1).
    #[arg(long, default_value_t = WeatherErrorModel::default().correlation)]
    error_correlation: f64,
    /// Treat no day as a German public holiday (by default they take the Sunday's hours).
    #[arg(long)]
    no_holidays: bool,
    /// Output JSON.
    #[arg(long)]
    out: PathBuf,
}

/// The scores of one forecaster in `R.json`.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ScoresJson {
    pub(crate) mape_pct: f64,
    pub(crate) mape_pct_by_lead: Vec<f64>,
    pub(crate) mape_pct_by_load: std::collections::BTreeMap<String, f64>,
    pub(crate) rmse_total_kw: f64,
}

/// `R.json` (`docs/formats.md` §15).
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ForecastReport {
    pub(crate) format: String,
    pub(crate) input_file: String,
    pub(crate) first_hour: String,
    pub(crate) split: String,
    pub(crate) last_hour: String,
    pub(crate) horizon_h: usize,
    pub(crate) issued: String,
    pub(crate) seed: u64,
    pub(crate) weather_error: WeatherErrorModel,
    pub(crate) holidays: String,
    pub(crate) fit_hours: usize,
    pub(crate) test_origins: usize,
    pub(crate) zero_targets: usize,
    pub(crate) mape_pct: f64,
    pub(crate) mape_pct_by_lead: Vec<f64>,
    pub(crate) mape_pct_by_load: std::collections::BTreeMap<String, f64>,
    pub(crate) rmse_total_kw: f64,
    pub(crate) without_weather: ScoresJson,
}

fn scores_json(s: &Scores) -> ScoresJson {
    ScoresJson {
        mape_pct: s.mape_pct,
        mape_pct_by_lead: s.mape_pct_by_lead.clone(),
        mape_pct_by_load: s.mape_pct_by_load.iter().cloned().collect(),
        rmse_total_kw: s.rmse_total_kw,
    }
}

/// The metadata of a `demand` profile that the history needs.
#[derive(Deserialize)]
struct DemandMeta {
    first_hour: String,
    loads: Vec<DemandMetaLoad>,
}

#[derive(Deserialize)]
struct DemandMetaLoad {
    id: u32,
    design_power_kw: f64,
}

fn meta_path(profile: &Path) -> PathBuf {
    let stem = profile.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    profile.with_file_name(format!("{stem}.meta.json"))
}

/// A history from a `demand` profile (hourly) and its meta JSON.
fn history_from_profile(path: &Path, meta_file: &Path) -> anyhow::Result<History> {
    let meta: DemandMeta = serde_json::from_str(&fsutil::read_text(meta_file)?)
        .with_context(|| format!("{}", meta_file.display()))?;
    let ids: Vec<u32> = meta.loads.iter().map(|l| l.id).collect();
    let design: Vec<f64> = meta.loads.iter().map(|l| l.design_power_kw).collect();
    let profile = DayProfile::from_csv_str(&fsutil::read_text(path)?, &ids, &design, 1)
        .with_context(|| format!("{}", path.display()))?;
    let first = Weather::from_csv_str(&format!("time,T_out\n{},0\n", meta.first_hour))
        .with_context(|| format!("{}: field `first_hour`", meta_file.display()))?;
    let n = profile.len();
    let t_out = (0..n)
        .map(|k| profile.t_out_c(k))
        .collect::<Option<Vec<f64>>>()
        .with_context(|| format!("{}: no `T_out` column", path.display()))?;
    let weather = Weather::from_parts(first.local_hour(0), first.offset_min(), t_out);
    let loads: Vec<f64> = (0..n).flat_map(|k| profile.demand(k).to_vec()).collect();
    let names = ids.iter().map(|id| Signal::P(*id).to_string()).collect();
    History::from_loads(weather, names, &loads).with_context(|| format!("{}", path.display()))
}

/// Runs `cargo xtask forecast`.
pub fn run(args: ForecastArgs) -> anyhow::Result<()> {
    let (input, meta) = match (&args.history, &args.profile) {
        (Some(h), _) => (h.clone(), None),
        (None, Some(p)) => (p.clone(), Some(meta_path(p))),
        (None, None) => bail!("one of --history and --profile is required"),
    };
    let mut inputs: Vec<&Path> = vec![&input];
    if let Some(m) = &meta {
        inputs.push(m);
    }
    fsutil::check_outputs(std::slice::from_ref(&args.out), &inputs)?;
    if !(1..=MAX_HORIZON_H).contains(&args.horizon_h) {
        bail!("--horizon-h {}: must be in [1, {MAX_HORIZON_H}]", args.horizon_h);
    }
    let errors = WeatherErrorModel {
        sigma_1h_k: args.sigma_1h_k,
        sigma_24h_k: args.sigma_24h_k,
        correlation: args.error_correlation,
    };
    errors
        .validate()
        .context("weather-forecast error (--sigma-1h-k, --sigma-24h-k, --error-correlation)")?;
    let history = match &meta {
        None => History::from_csv_str(&fsutil::read_text(&input)?)
            .with_context(|| format!("{}", input.display()))?,
        Some(m) => history_from_profile(&input, m)?,
    };
    let n = history.len();
    let split =
        history.hour_index(&args.split).with_context(|| format!("--split {}", args.split))?;
    if split <= 0 || split >= n as i64 {
        bail!(
            "--split {}: outside the history {} ({} … {}); the fit needs hours before it and \
             the test hours after it",
            args.split,
            input.display(),
            history.time_string(0),
            history.time_string(n - 1)
        );
    }
    let split = split as usize;
    let bt: Backtest =
        backtest(&history, split, args.horizon_h, !args.no_holidays, &errors, args.seed)
            .with_context(|| format!("{}: --split {}", input.display(), args.split))?;
    let w = &bt.with_weather;
    let report = ForecastReport {
        format: "dhs-forecast/1".into(),
        input_file: input.display().to_string(),
        first_hour: history.time_string(0),
        split: history.time_string(split),
        last_hour: history.time_string(n - 1),
        horizon_h: args.horizon_h,
        issued: "every hour".into(),
        seed: args.seed,
        weather_error: errors,
        holidays: if args.no_holidays { "none" } else { "DE" }.into(),
        fit_hours: bt.fit_hours,
        test_origins: bt.origins,
        zero_targets: bt.zero_targets,
        mape_pct: w.mape_pct,
        mape_pct_by_lead: w.mape_pct_by_lead.clone(),
        mape_pct_by_load: w.mape_pct_by_load.iter().cloned().collect(),
        rmse_total_kw: w.rmse_total_kw,
        without_weather: scores_json(&bt.without_weather),
    };
    for s in [w, &bt.without_weather] {
        let all = [s.mape_pct, s.rmse_total_kw]
            .into_iter()
            .chain(s.mape_pct_by_lead.iter().copied())
            .chain(s.mape_pct_by_load.iter().map(|(_, v)| *v))
            .collect::<Vec<f64>>();
        fsutil::check_finite(|_| format!("{}: a score", args.out.display()), &all)?;
    }
    let text = serde_json::to_string_pretty(&report)? + "\n";
    fsutil::write_atomic(&args.out, text.as_bytes())?;
    println!(
        "forecast: fit {} hours, tested {} origins × {} h from {}: network MAPE {:.2} % with \
         weather, {:.2} % without (seed {})",
        bt.fit_hours,
        bt.origins,
        args.horizon_h,
        report.split,
        w.mape_pct,
        bt.without_weather.mape_pct,
        args.seed
    );
    println!("wrote {}", args.out.display());
    Ok(())
}
