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
//! the day's price of `--price` (a day profile of 24 hours), repeated every day, or with
//! `--price-series` the price of the same calendar hour in an hourly series of a year.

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
pub struct DemandArgs {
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
    #[arg(long, conflicts_with = "price_series")]
    price: Option<PathBuf>,
    /// Hourly price series of a year (`time` ISO 8601, `price_eur_mwh` in EUR/MWh; e.g.
    /// datasets/prices/smard_2018_de_day_ahead.csv): each hour of the period takes the price
    /// of the series' hour of the same month, day and hour of the day (the weather file's
    /// local time), instead of a repeated day.
    #[arg(long)]
    price_series: Option<PathBuf>,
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
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/control/day.csv")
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

/// An hourly price series (`time`, `price_eur_mwh`; consecutive hours by the weather CSV's
/// rules, finite prices within ±1e5 €/MWh) as the price of each (month, day, hour) of the
/// 365-day calendar, index `day · 24 + hour` (day 0: 1 January) (a 29 February is not used).
/// Errors name the file and the row; a calendar hour the series lacks is an error naming it.
fn read_price_series(path: &Path) -> anyhow::Result<Vec<f64>> {
    let text = fsutil::read_text(path)?;
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header: Vec<&str> = lines
        .next()
        .unwrap_or_default()
        .trim_start_matches('\u{feff}')
        .split(',')
        .map(str::trim)
        .collect();
    if header != ["time", "price_eur_mwh"] {
        bail!("{}: header {:?}, expected `time,price_eur_mwh`", path.display(), header.join(","));
    }
    let mut times = String::from("time,T_out\n");
    let mut prices = Vec::new();
    for (r, line) in lines.enumerate() {
        let row = r + 1;
        let Some((t, p)) = line.split_once(',') else {
            bail!("{}: row {row}: expected two fields", path.display());
        };
        let p: f64 = p.trim().parse().ok().filter(|p: &f64| p.is_finite() && p.abs() <= 1e5).with_context(
            || format!("{}: row {row}, column `price_eur_mwh`: {p:?} is not a price within ±1e5 EUR/MWh", path.display()),
        )?;
        times.push_str(t.trim());
        times.push_str(",0\n");
        prices.push(p);
    }
    let clock = Weather::from_csv_str(&times).with_context(|| format!("{}", path.display()))?;
    let mut by_hour = vec![None; 365 * 24];
    for (k, &p) in prices.iter().enumerate() {
        let lh = clock.local_hour(k);
        if lh.month == 2 && lh.day == 29 {
            continue;
        }
        let leap_shift =
            u32::from(lh.month > 2 && dhs_signals::weather::days_in_month(lh.year, 2) == 29);
        let doy = lh.day_of_year() - leap_shift;
        by_hour[doy as usize * 24 + lh.hour as usize] = Some(p);
    }
    by_hour
        .iter()
        .enumerate()
        .map(|(i, p)| {
            p.with_context(|| {
                let (m, d) = month_day_of(i / 24);
                format!(
                    "{}: no price for {m:02}-{d:02} {:02}:00; the series must cover a whole year",
                    path.display(),
                    i % 24
                )
            })
        })
        .collect()
}

/// Month and day of the 0-based day of the 365-day calendar.
fn month_day_of(mut doy: usize) -> (usize, usize) {
    const MONTH_DAYS: [usize; 12] = [31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31];
    let mut month = 0;
    while doy >= MONTH_DAYS[month] {
        doy -= MONTH_DAYS[month];
        month += 1;
    }
    (month + 1, doy + 1)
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

/// Runs `cargo xtask demand`.
pub fn run(args: DemandArgs) -> anyhow::Result<()> {
    let price_path =
        args.price_series.clone().or_else(|| args.price.clone()).unwrap_or_else(default_price);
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
    let hours = period_hours(&weather, &args.weather, month_day, args.days)?;
    let prices: Vec<f64> = if args.price_series.is_some() {
        let by_hour = read_price_series(&price_path)?;
        hours
            .iter()
            .map(|&w| {
                let lh = weather.local_hour(w);
                let leap = u32::from(
                    lh.month > 2 && dhs_signals::weather::days_in_month(lh.year, 2) == 29,
                );
                let doy = (lh.day_of_year() - leap) as usize;
                by_hour[(doy % 365) * 24 + lh.hour as usize]
            })
            .collect()
    } else {
        let day = read_day_prices(&price_path)?;
        (0..hours.len()).map(|k| day[k % 24]).collect()
    };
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
        csv.push_str(&format!("{k},{}", prices[k]));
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
        "price_file": match (&args.price_series, &args.price) {
            (Some(p), _) | (None, Some(p)) => p.display().to_string(),
            (None, None) => "configs/control/day.csv".to_string(),
        },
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

    /// A series whose price is its hour's index in the 365-day calendar: read back as
    /// exactly that, from a leap year too (its 29 February is skipped, 1 March is day 59);
    /// half a year names the first calendar hour it lacks, a bad price its row.
    #[test]
    fn price_series_by_calendar_hour() {
        let tmp = tempfile::tempdir().expect("temporary directory");
        let write = |name: &str, year: i32, hours: usize, bad_row: Option<usize>| {
            let start = dhs_signals::weather::days_from_civil(year, 1, 1);
            let mut text = String::from("time,price_eur_mwh\n");
            let mut calendar = 0;
            for k in 0..hours {
                let (y, m, d) = dhs_signals::weather::civil_from_days(start + (k / 24) as i64);
                let price =
                    if bad_row == Some(k + 1) { "NaN".to_string() } else { calendar.to_string() };
                text.push_str(&format!("{y}-{m:02}-{d:02}T{:02}:00+01:00,{price}\n", k % 24));
                if !(m == 2 && d == 29) {
                    calendar += 1;
                }
            }
            let path = tmp.path().join(name);
            std::fs::write(&path, text).expect("write");
            path
        };
        for (year, hours) in [(2018, 8760), (2020, 8784)] {
            let v = read_price_series(&write("year.csv", year, hours, None)).expect("series");
            assert_eq!(v.len(), 8760);
            assert!(v.iter().enumerate().all(|(i, &p)| p == i as f64), "{year}");
        }
        let half = write("half.csv", 2018, 181 * 24, None);
        let e = read_price_series(&half).expect_err("half a year").to_string();
        assert!(e.contains("half.csv: no price for 07-01 00:00"), "{e}");
        let bad = write("bad.csv", 2018, 8760, Some(30));
        let e = format!("{:#}", read_price_series(&bad).expect_err("NaN"));
        assert!(e.contains("bad.csv: row 30, column `price_eur_mwh`"), "{e}");
        assert_eq!(month_day_of(0), (1, 1));
        assert_eq!(month_day_of(364), (12, 31));
        assert_eq!(month_day_of(59), (3, 1));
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
