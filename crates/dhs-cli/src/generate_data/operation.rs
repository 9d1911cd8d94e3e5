//! `generate-data --operation heating-curve`: operating data as a utility's historian holds
//! them (`docs/training.md`, "Operating-data experiments"): the plant run by the heating
//! curve of a season scenario (`configs/control/season_*.toml`) on its weather-driven demand,
//! optionally with a mild PRBS excitation of ±`--excite-k` on the curve over the first
//! `--excite-days` days (`dhs_control::PrbsExcitation`; the customers' demand untouched),
//! measured with Gaussian sensor noise and with a share `--missing` of empty cells, written
//! as a history CSV (`docs/formats.md` §16) with ISO 8601 time stamps, and a
//! metadata JSON beside it with the seed and every setting.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use dhs_control::{HeatingCurve, PrbsConfig, PrbsExcitation, StepPolicy, run_day_with};
use dhs_signals::history::format_iso_time;
use dhs_signals::weather::days_from_civil;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;

/// The operating-data experiments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum OperationKind {
    /// The scenario's heating curve on its day profile (weather-driven demand).
    HeatingCurve,
}

/// Options of the operating-data experiments of `generate-data`.
#[derive(clap::Args, Debug, Clone)]
pub(crate) struct OperationArgs {
    /// Operating data instead of the MPRBS data set: `heating-curve` (needs `--scenario`).
    #[arg(long, value_enum, requires = "scenario", conflicts_with_all = ["config", "demand"])]
    pub(crate) operation: Option<OperationKind>,
    /// Season scenario (e.g. `configs/control/season_mannheim.toml`): its heating curve, day
    /// profile (demand, `T_out`, `T_ground`), plant settings and pre-run.
    #[arg(long, requires = "operation")]
    pub(crate) scenario: Option<PathBuf>,
    /// First calendar day (MM-DD) of the period; default: the scenario's `start`.
    #[arg(long, requires = "operation")]
    pub(crate) start: Option<String>,
    /// Days of the period; default: the whole scenario.
    #[arg(long, requires = "operation")]
    pub(crate) days: Option<usize>,
    /// Days excited by the PRBS from the period's start (0: normal operation only).
    #[arg(long, default_value_t = 0)]
    pub(crate) excite_days: usize,
    /// PRBS amplitude on the heating curve's T0s, K.
    #[arg(long, default_value_t = 2.0)]
    pub(crate) excite_k: f64,
    /// Hours each PRBS sign is held.
    #[arg(long, default_value_t = 1.0)]
    pub(crate) excite_hold_h: f64,
    /// Sensor noise on every measured temperature (std), K.
    #[arg(long, default_value_t = 0.1)]
    pub(crate) noise_k: f64,
    /// Sensor noise on every flow and power, demands included (std), relative.
    #[arg(long, default_value_t = 0.01)]
    pub(crate) noise_rel: f64,
    /// Share of empty cells (each value cell independently).
    #[arg(long, default_value_t = 0.01)]
    pub(crate) missing: f64,
    /// Calendar year of the time stamps (written at UTC+01:00).
    #[arg(long, default_value_t = 2023)]
    pub(crate) year: i32,
}

/// UTC offset of the written time stamps, minutes (Central European Time).
const OFFSET_MIN: i32 = 60;

/// Runs the experiment and writes `out` and its metadata JSON `meta`.
pub(crate) fn run(
    network_path: &Path,
    seed: u64,
    out: &Path,
    meta: &Path,
    args: &OperationArgs,
) -> anyhow::Result<()> {
    let scenario_path = args.scenario.as_deref().context("--operation needs --scenario")?;
    let network = crate::csvio::read_network(network_path)?;
    let mut files = crate::control::read_scenario(scenario_path, &network)?;
    crate::fsutil::check_outputs(
        &[out.to_path_buf(), meta.to_path_buf()],
        &[network_path, scenario_path, files.day_path.as_path()],
    )?;
    for (name, v) in [("--noise-k", args.noise_k), ("--noise-rel", args.noise_rel)] {
        if !(v >= 0.0 && v.is_finite()) {
            bail!("{name} {v}: must be finite and >= 0");
        }
    }
    if !(0.0..1.0).contains(&args.missing) {
        bail!("--missing {}: a share in [0, 1)", args.missing);
    }
    let sc = &mut files.scenario;
    let spd = sc.ts_min.steps_per_day;
    let start = sc.start.clone().with_context(|| {
        format!(
            "{}: needs `start`, the calendar day of its profile's first day",
            scenario_path.display()
        )
    })?;
    let from = args.start.clone().unwrap_or_else(|| start.clone());
    sc.first_day = dhs_control::days_between(&start, &from)
        .with_context(|| format!("--start {from:?}: expected a calendar day MM-DD"))?;
    let days = args.days.unwrap_or(sc.steps / spd);
    if days == 0 {
        bail!("--days 0: the period has at least one day");
    }
    if args.excite_days > days {
        bail!("--excite-days {} is longer than the period of {days} days", args.excite_days);
    }
    sc.steps = days.saturating_mul(spd);
    sc.validate().with_context(|| format!("{}", scenario_path.display()))?;
    let hold_steps = (args.excite_hold_h * 3600.0 / sc.tau_s).round() as usize;
    let prbs = PrbsConfig {
        amplitude_k: args.excite_k,
        hold_steps,
        excited_steps: args.excite_days * spd,
        seed,
        t0s_min_c: sc.nmpc.t0s_min_c,
        t0s_max_c: sc.nmpc.t0s_max_c,
    };
    let curve =
        HeatingCurve::from_scenario(sc).with_context(|| format!("{}", scenario_path.display()))?;
    let mut policy: Box<dyn StepPolicy> = if args.excite_days > 0 {
        Box::new(PrbsExcitation::new(curve, &prbs).context("--excite-k/--excite-hold-h")?)
    } else {
        Box::new(curve)
    };
    let t_run = Instant::now();
    let run = run_day_with(&network, sc, &files.profile, policy.as_mut(), &mut |_, _| {})
        .with_context(|| format!("{}", scenario_path.display()))?;
    let wall = t_run.elapsed().as_secs_f64();

    // The first sample's time: the period's first day at 00:00 local time.
    let (month, day) = parse_month_day(&from)?;
    let t0 = days_from_civil(args.year, month, day) * 86400 - i64::from(OFFSET_MIN) * 60;
    let k0 = sc.first_day * spd;
    // The PRBS signs draw from `seed`, the noise and the empty cells from `seed + 1`.
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(1));
    let columns = dhs_sim::output_columns(&network);
    let mut text = String::from("time");
    for c in &columns[1..] {
        let _ = write!(text, ",{c}");
    }
    text.push_str(",T_out\n");
    let (mut cells, mut empty) = (0usize, 0usize);
    for (k, r) in run.records.iter().enumerate() {
        let o = &r.out;
        let t = t0 + (k as f64 * sc.tau_s).round() as i64;
        text.push_str(&format_iso_time(t, OFFSET_MIN));
        // Measured values: (value, noise std).
        let temp = |v: f64| (v, args.noise_k);
        let rel = |v: f64| (v, args.noise_rel * v.abs());
        let mut values = vec![temp(r.t0s_c)];
        values.extend(o.demand_kw.iter().map(|&p| rel(p)));
        values.extend([temp(o.t0r_c), rel(o.q0_kg_s), rel(o.p0_kw), rel(o.p_loss_kw)]);
        for i in 0..o.ts_c.len() {
            values.extend([temp(o.ts_c[i]), temp(o.tc_c[i]), rel(o.qc_kg_s[i])]);
        }
        values.push((files.profile.t_out_c(k0 + k).unwrap_or(f64::NAN), 0.0));
        for (v, std) in values {
            cells += 1;
            let noisy = v + std * gaussian(&mut rng);
            // The draw for the cell is made whether or not it is kept (one stream).
            if rng.random_bool(args.missing) || !noisy.is_finite() {
                empty += 1;
                text.push(',');
            } else {
                let _ = write!(text, ",{noisy:.4}");
            }
        }
        text.push('\n');
    }
    let m = &run.metrics;
    let meta_json = json!({
        "format": "dhs-history/1",
        "experiment": if args.excite_days > 0 { "heating_curve+prbs" } else { "heating_curve" },
        "network": network.name(),
        "network_file": network_path.display().to_string(),
        "scenario_file": scenario_path.display().to_string(),
        "seed": seed,
        "start": from,
        "year": args.year,
        "utc_offset_min": OFFSET_MIN,
        "days": days,
        "samples": run.records.len(),
        "tau_s": sc.tau_s,
        "excitation": {"days": args.excite_days, "amplitude_k": args.excite_k,
                       "hold_h": args.excite_hold_h, "hold_steps": hold_steps,
                       "t0s_bounds_c": [prbs.t0s_min_c, prbs.t0s_max_c]},
        "noise": {"temperature_std_k": args.noise_k, "relative_std": args.noise_rel},
        "missing": {"share": args.missing, "cells": cells, "empty_cells": empty},
        "plant": {"heat_mwh": m.heat_mwh, "violation_kh": m.violation_kh,
                  "mean_loss_kw": m.mean_loss_kw},
    });
    crate::csvio::write_atomic(out, text.as_bytes())?;
    crate::csvio::write_atomic(
        meta,
        (serde_json::to_string_pretty(&meta_json)? + "\n").as_bytes(),
    )?;
    println!(
        "generate-data: {} of {days} days from {from} ({} samples of {} s, {} excited by ±{} K \
         held {} h), seed {seed}, network `{}`; noise {} K / {} %, {empty} of {cells} cells \
         empty; plant heat {:.1} MWh, violation {:.3} K h; {wall:.1} s -> {} and {}",
        policy.name(),
        run.records.len(),
        sc.tau_s,
        args.excite_days * spd,
        args.excite_k,
        args.excite_hold_h,
        network.name(),
        args.noise_k,
        100.0 * args.noise_rel,
        m.heat_mwh,
        m.violation_kh,
        out.display(),
        meta.display()
    );
    Ok(())
}

/// `MM-DD` as (month, day).
fn parse_month_day(s: &str) -> anyhow::Result<(u32, u32)> {
    let (m, d) = s.split_once('-').with_context(|| format!("{s:?}: expected MM-DD"))?;
    let (m, d): (u32, u32) = (m.parse()?, d.parse()?);
    Ok((m, d))
}

/// A standard normal draw (Box-Muller).
fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests;
