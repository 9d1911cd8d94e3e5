//! `cargo xtask demand`: the hourly heat demand of every load of a network over a period of a
//! weather file, by the BDEW standard load profiles (`dhs_signals::demand`), written as a
//! multi-day profile (`docs/formats.md` §10: `hour, price_eur_mwh, demand_frac_<id>, T_out,
//! T_ground`; `T_ground`, by Kusuda–Achenbach fitted to the file's year, only from a file of
//! at least 365 days) with `<stem>.meta.json` beside it (seed, design temperature, classes).
//!
//! The period starts at local midnight of `--start` (MM-DD) in the weather file and has
//! `--days` days. A weather file of exactly one year from 1 January (a typical year such as a
//! test reference year) is read cyclically: a period past 31 December continues at 1 January,
//! so a heating season October to April is one period. The price of each hour is the hour of
//! the day's price of `--price` (a day profile of 24 hours), repeated every day.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use dhs_graph::Network;
use dhs_signals::demand::{
    BdewTables, BuildingClass, BuildingDemand, Variation, coldest_weighted_temperature, daily_means,
};
use dhs_signals::ground::{DEFAULT_DEPTH_M, DEFAULT_DIFFUSIVITY_M2_S, KusudaAchenbach};
use dhs_signals::weather::Weather;
use serde_json::json;

use crate::{csvio, fsutil};

/// Options of `cargo xtask demand`.
#[derive(clap::Args)]
pub(crate) struct DemandArgs {
    /// Network description (TOML, `docs/formats.md` §2); each load's `building_class`.
    #[arg(long)]
    network: PathBuf,
    /// Hourly weather CSV (`docs/formats.md` §14), whole days from a local midnight.
    #[arg(long)]
    weather: PathBuf,
    /// First day of the period, MM-DD (the period starts at its local midnight).
    #[arg(long)]
    start: String,
    /// Days in the period, 1 to 3660.
    #[arg(long)]
    days: usize,
    /// Seed of the per-building variation (ChaCha8, one stream per load id).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output profile CSV; `<stem>.meta.json` is written beside it.
    #[arg(long)]
    out: PathBuf,
    /// Day profile whose `price_eur_mwh` (24 hours) repeats every day. Default:
    /// configs/control/day.csv of the workspace.
    #[arg(long)]
    price: Option<PathBuf>,
    /// Design outdoor temperature, °C: each load's `design_power_kw` is its mean demand on a
    /// day whose 4-day weighted temperature is this. Default: the coldest weighted day of the
    /// whole weather file.
    #[arg(long, allow_hyphen_values = true)]
    design_t_out: Option<f64>,
    /// Relative standard deviation σ of the per-building variation, in [0, 0.5] (0: the
    /// standard profile itself).
    #[arg(long, default_value_t = 0.05)]
    variation: f64,
    /// Hour-to-hour correlation ρ of the variation, in [0, 1).
    #[arg(long, default_value_t = 0.8)]
    variation_correlation: f64,
    /// The site is windy (BDEW wind class 1: the sigmoid coefficients of windy locations).
    #[arg(long)]
    windy: bool,
    /// Depth of the ground temperature (`T_ground`, Kusuda-Achenbach), m.
    #[arg(long, default_value_t = DEFAULT_DEPTH_M, allow_hyphen_values = true)]
    ground_depth_m: f64,
    /// Soil thermal diffusivity of the ground temperature, m²/s.
    #[arg(long, default_value_t = DEFAULT_DIFFUSIVITY_M2_S)]
    soil_diffusivity_m2_s: f64,
}

const MAX_DAYS: usize = 3660;

fn default_price() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/control/day.csv")
}

fn meta_path(out: &Path) -> PathBuf {
    let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    out.with_file_name(format!("{stem}.meta.json"))
}

/// `MM-DD` as (month, day); the day must exist in a leap year at least.
fn parse_month_day(s: &str) -> anyhow::Result<(u32, u32)> {
    let bad = || anyhow::anyhow!("--start {s:?}: expected MM-DD, e.g. 10-01");
    let (m, d) = s.split_once('-').ok_or_else(bad)?;
    if m.len() != 2 || d.len() != 2 {
        return Err(bad());
    }
    let (m, d): (u32, u32) = (m.parse().map_err(|_| bad())?, d.parse().map_err(|_| bad())?);
    if !(1..=12).contains(&m) || d < 1 || d > dhs_signals::weather::days_in_month(2000, m) {
        bail!("--start {s}: no such day");
    }
    Ok((m, d))
}

/// The 24 hourly prices of a day profile's `price_eur_mwh` (hours 0 … 23, finite, within
/// ±1e5 €/MWh); other columns are not read.
fn read_day_prices(path: &Path) -> anyhow::Result<Vec<f64>> {
    let text = fsutil::read_text(path)?;
    let mut reader = csv::ReaderBuilder::new().trim(csv::Trim::All).from_reader(text.as_bytes());
    let header = reader.headers().with_context(|| format!("{}: header", path.display()))?.clone();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .with_context(|| format!("{}: missing column `{name}`", path.display()))
    };
    let (c_hour, c_price) = (col("hour")?, col("price_eur_mwh")?);
    let mut prices = Vec::new();
    for (r, rec) in reader.records().enumerate() {
        let row = r + 1;
        let rec = rec.with_context(|| format!("{}: row {row}", path.display()))?;
        let num = |c: usize, what: &str| -> anyhow::Result<f64> {
            let s = rec.get(c).unwrap_or("");
            s.parse::<f64>().ok().filter(|v| v.is_finite()).with_context(|| {
                format!(
                    "{}: row {row}, column `{what}`: {s:?} is not a finite number",
                    path.display()
                )
            })
        };
        if num(c_hour, "hour")? != r as f64 {
            bail!(
                "{}: row {row}, column `hour`: expected {r} (hours 0 … 23 in order)",
                path.display()
            );
        }
        let p = num(c_price, "price_eur_mwh")?;
        if p.abs() > 1e5 {
            bail!(
                "{}: row {row}, column `price_eur_mwh`: {p} outside ±1e5 EUR/MWh",
                path.display()
            );
        }
        prices.push(p);
    }
    if prices.len() != 24 {
        bail!(
            "{}: {} hours; the price day needs the 24 hours of one day",
            path.display(),
            prices.len()
        );
    }
    Ok(prices)
}

/// Every load's building class as the demand model takes it.
fn load_classes(network: &Network, path: &Path) -> anyhow::Result<Vec<(u32, f64, BuildingClass)>> {
    network
        .loads()
        .map(|(id, spec)| {
            let b = spec.building();
            let class = BuildingClass::new(b.profile, b.age_class)
                .with_context(|| format!("{}: node {id}", path.display()))?;
            Ok((id.0, spec.design_power_kw, class))
        })
        .collect()
}

/// The weather's hour indexes of the period: `days` days from the local midnight of
/// (month, day); a one-year file from 1 January wraps.
fn period_hours(
    weather: &Weather,
    path: &Path,
    (month, day): (u32, u32),
    days: usize,
) -> anyhow::Result<Vec<usize>> {
    let n_days = weather.len() / 24;
    let first = (0..n_days)
        .find(|&d| {
            let h = weather.local_hour(d * 24);
            (h.month, h.day) == (month, day)
        })
        .with_context(|| format!("{}: has no day {month:02}-{day:02}", path.display()))?;
    let start = weather.local_hour(0);
    let one_year = n_days == 365 && (start.month, start.day) == (1, 1);
    if first + days > n_days && !one_year {
        bail!(
            "{}: the period {month:02}-{day:02} + {days} days ends after the file's last day \
             {} (only a file of one year from 1 January is read cyclically)",
            path.display(),
            weather.local_hour(weather.len() - 1)
        );
    }
    if !one_year && first < 3 {
        bail!(
            "{}: the period starts on the file's day {}; the weighted temperature of its first \
             day needs the three days before it (only a file of one year from 1 January is read \
             cyclically)",
            path.display(),
            first + 1
        );
    }
    if one_year && days > MAX_DAYS {
        bail!("--days {days}: at most {MAX_DAYS}");
    }
    Ok((0..days * 24).map(|k| (first * 24 + k) % weather.len()).collect())
}

pub(crate) fn run(args: DemandArgs) -> anyhow::Result<()> {
    let price_path = args.price.clone().unwrap_or_else(default_price);
    let meta_file = meta_path(&args.out);
    fsutil::check_outputs(
        &[args.out.clone(), meta_file.clone()],
        &[&args.network, &args.weather, &price_path],
    )?;
    if !(1..=MAX_DAYS).contains(&args.days) {
        bail!("--days {}: must be in [1, {MAX_DAYS}]", args.days);
    }
    let month_day = parse_month_day(&args.start)?;
    let variation =
        Variation { relative_std: args.variation, correlation: args.variation_correlation };
    variation.validate().map_err(|e| anyhow::anyhow!("--variation: {e}"))?;
    if let Some(t) = args.design_t_out
        && !(t.is_finite() && (-60.0..=30.0).contains(&t))
    {
        bail!("--design-t-out {t}: must be in [-60, 30] °C");
    }
    KusudaAchenbach::new(0.0, 0.0, 0.0, args.ground_depth_m, args.soil_diffusivity_m2_s)
        .context("--ground-depth-m, --soil-diffusivity-m2-s")?;
    let network = csvio::read_network(&args.network)?;
    let classes = load_classes(&network, &args.network)?;
    let weather = Weather::from_csv_str(&fsutil::read_text(&args.weather)?)
        .with_context(|| format!("{}", args.weather.display()))?;
    let daily = daily_means(&weather).with_context(|| format!("{}", args.weather.display()))?;
    let prices = read_day_prices(&price_path)?;
    let hours = period_hours(&weather, &args.weather, month_day, args.days)?;
    let t_design = match args.design_t_out {
        Some(t) => t,
        None => coldest_weighted_temperature(&weather)
            .with_context(|| format!("{}", args.weather.display()))?,
    };
    // the ground temperature needs a year of weather for its annual wave
    let ground = if daily.len() >= 365 {
        Some(
            KusudaAchenbach::fit(&daily, args.ground_depth_m, args.soil_diffusivity_m2_s)
                .with_context(|| format!("{}: ground temperature", args.weather.display()))?,
        )
    } else {
        None
    };

    let tables = BdewTables::builtin();
    let mut fracs: Vec<Vec<f64>> = Vec::with_capacity(classes.len());
    for &(id, design_kw, class) in &classes {
        let model = BuildingDemand {
            class,
            windy: args.windy,
            include_dhw: true,
            design_kw,
            t_design_c: t_design,
        };
        let year = model
            .hourly_kw(tables, &weather)
            .with_context(|| format!("{}: node {id}", args.network.display()))?;
        let mut kw: Vec<f64> = hours.iter().map(|&k| year[k]).collect();
        variation.apply(&mut kw, args.seed, u64::from(id))?;
        let frac: Vec<f64> = kw.iter().map(|p| p / design_kw).collect();
        if let Some((k, f)) = frac.iter().enumerate().find(|(_, f)| !(0.0..=10.0).contains(*f)) {
            bail!(
                "{}: node {id}: hour {k}: demand {f} times the design power, outside the day \
                 profile's [0, 10] (is --design-t-out far above the weather's temperatures?)",
                args.network.display()
            );
        }
        fracs.push(frac);
    }

    let mut csv = String::from("hour,price_eur_mwh");
    for (id, _, _) in &classes {
        csv.push_str(&format!(",demand_frac_{id}"));
    }
    csv.push_str(if ground.is_some() { ",T_out,T_ground\n" } else { ",T_out\n" });
    let mut t_ground = Vec::with_capacity(hours.len());
    for (k, &w) in hours.iter().enumerate() {
        csv.push_str(&format!("{k},{}", prices[k % 24]));
        for f in &fracs {
            csv.push_str(&format!(",{:.6}", f[k]));
        }
        csv.push_str(&format!(",{}", weather.t_out_c()[w]));
        if let Some(g) = &ground {
            let lh = weather.local_hour(w);
            let tg = g.temperature_c(f64::from(lh.day_of_year()) + f64::from(lh.hour) / 24.0);
            t_ground.push(tg);
            csv.push_str(&format!(",{tg:.3}"));
        }
        csv.push('\n');
    }
    fsutil::check_finite(|k| format!("{}: T_ground of hour {k}", args.out.display()), &t_ground)?;

    let first = weather.local_hour(hours[0]);
    let meta = json!({
        "format": "dhs-demand/1",
        "network": network.name(),
        "network_file": args.network.display().to_string(),
        "weather_file": args.weather.display().to_string(),
        "price_file": args.price.as_ref().map_or_else(
            || "configs/control/day.csv".to_string(), |p| p.display().to_string()),
        "start": format!("{:02}-{:02}", first.month, first.day),
        "first_hour": weather.time_string(hours[0]),
        "days": args.days,
        "hours": hours.len(),
        "seed": args.seed,
        "variation_relative_std": args.variation,
        "variation_correlation": args.variation_correlation,
        "windy": args.windy,
        "design_t_out_c": t_design,
        "design_t_out_default": args.design_t_out.is_none(),
        "ground": ground.map(|g| json!({"model": "kusuda_achenbach", "mean_c": g.mean_c,
            "amplitude_k": g.amplitude_k, "phase_day": g.phase_day,
            "depth_m": g.depth_m, "diffusivity_m2_s": g.diffusivity_m2_s})),
        "loads": classes.iter().zip(&fracs).map(|((id, design_kw, class), f)| json!({
            "id": id, "design_power_kw": design_kw, "building_class": class.profile(),
            "building_age_class": class.age_class(),
            "mean_demand_frac": f.iter().sum::<f64>() / f.len() as f64,
            "max_demand_frac": f.iter().copied().fold(0.0, f64::max)})).collect::<Vec<_>>(),
    });
    let meta_text = serde_json::to_string_pretty(&meta)? + "\n";
    fsutil::write_atomic(&args.out, csv.as_bytes())?;
    fsutil::write_atomic(&meta_file, meta_text.as_bytes())?;
    println!(
        "demand: {} days ({} hours) from {} of {}, {} loads, design T_out {t_design:.2} °C{}, \
         seed {}, variation {}",
        args.days,
        hours.len(),
        weather.time_string(hours[0]),
        args.weather.display(),
        classes.len(),
        if args.design_t_out.is_none() { " (coldest weighted day)" } else { "" },
        args.seed,
        args.variation
    );
    if ground.is_none() {
        println!(
            "no T_ground column: the ground temperature's annual wave needs a weather file of \
             at least 365 days"
        );
    }
    println!("wrote {} and {}", args.out.display(), meta_file.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The network's list of building classes is the demand model's: every name the network
    /// accepts has its tables, and the default is a valid class.
    #[test]
    fn network_building_classes_are_the_demand_models() {
        assert_eq!(dhs_graph::LoadBuilding::PROFILES, dhs_signals::demand::BDEW_PROFILES);
        let d = dhs_graph::LoadBuilding::DEFAULT;
        let class = BuildingClass::new(d.profile, d.age_class).expect("the default is valid");
        assert_eq!((class.profile(), class.age_class()), ("MFH", 11));
        for p in dhs_graph::LoadBuilding::PROFILES {
            let c = BuildingClass::new(p, None).expect("every network class is a BDEW class");
            assert!(BdewTables::builtin().sigmoid_of(c, false).is_ok());
        }
    }

    #[test]
    fn month_day_arguments() {
        assert_eq!(parse_month_day("10-01").unwrap(), (10, 1));
        assert_eq!(parse_month_day("02-29").unwrap(), (2, 29));
        for bad in ["2-29", "02-30", "13-01", "00-10", "10-1", "ab-cd", "1001"] {
            assert!(parse_month_day(bad).is_err(), "{bad}");
        }
    }
}
