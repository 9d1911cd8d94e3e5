//! The season study's document (`docs/season_study.md`, or `OUT/docs/` for the quick profile)
//! and its figures: the seasonal and monthly tables of the baselines, the NMPC weeks' table
//! against the same days of the baselines' runs, the effect of the margin, and the cold week
//! of each climate (`figures/season_cold_week_<climate>.svg`). Every table row names the
//! revision that computed it (the unit's provenance).

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;
use plotters::prelude::*;

use super::super::manifest::Manifest;
use super::super::shown;
use super::super::stages::csv_columns;
use super::{Policy, Results, RunResult, SeasonStudy};
use crate::fsutil::{read_text, write_atomic};
use dhs_control::DayRow;

const MONTHS: [&str; 12] =
    ["Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec"];
const MONTH_DAYS: [usize; 12] = [31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31];

/// The month (0-11) and day of month (1-based) `days` after the calendar day `start` (MM-DD,
/// 365-day calendar).
pub(crate) fn calendar(start: &str, days: usize) -> (usize, usize) {
    let mut doy = (dhs_control::month_day(start).unwrap_or_default() + days) % 365;
    let mut month = 0;
    while doy >= MONTH_DAYS[month] {
        doy -= MONTH_DAYS[month];
        month += 1;
    }
    (month, doy + 1)
}

/// The revision that computed a unit, as the tables show it.
fn revision<S>(unit: &study_runner::Unit<S>) -> String {
    unit.provenance.as_ref().map_or("unknown".into(), |p| format!("`{}`", p.git().short()))
}

/// The first day of a run, in days from its profile's first day.
fn first_day(study: &SeasonStudy, r: &RunResult) -> usize {
    let c = &study.climates[r.job.climate];
    r.job.part.as_ref().and_then(|p| dhs_control::days_between(&c.start, &p.start)).unwrap_or(0)
}

/// A run's day rows (one row for a run of one day).
fn day_rows(r: &RunResult) -> Vec<DayRow> {
    let s = &r.unit.summary;
    if !s.days.is_empty() {
        return s.days.clone();
    }
    vec![DayRow {
        day: 0,
        steps: s.steps,
        cost_eur: s.cost_eur,
        cost_corrected_eur: s.cost_corrected_eur,
        heat_mwh: s.heat_mwh,
        stored_heat_change_mwh: s.stored_heat_change_mwh,
        violation_kh: s.violation_kh,
        violation_ts_low_kh: s.violation_ts_low_kh,
        max_ts_shortfall_k: s.max_ts_shortfall_k,
        mean_solve_s: s.mean_solve_s,
        max_solve_s: s.max_solve_s,
        fallbacks: s.fallbacks,
    }]
}

/// Indexes of a span of samples of a run's trajectory, recomputed from `trajectory.csv`: the
/// supply temperature below the day/night bound per load (K·h), the largest shortfall (K),
/// T0r outside its soft band (K·h), and the columns the figure draws.
struct Span {
    ts_low_by_load: Vec<f64>,
    max_shortfall: f64,
    t0r_band_kh: f64,
    t0s: Vec<f64>,
    ts_far: Vec<f64>,
    price: Vec<f64>,
}

fn span(
    study: &SeasonStudy,
    r: &RunResult,
    rows: std::ops::Range<usize>,
    sc: &dhs_control::Scenario,
    far_load: &str,
) -> anyhow::Result<Span> {
    let path = r.unit.dir.join("trajectory.csv");
    let text = read_text(&path)?;
    let ids = study_loads(study)?;
    let mut names: Vec<String> = vec!["T0s".into(), "T0r".into(), "price_eur_mwh".into()];
    names.extend(ids.iter().map(|id| format!("Ts_{id}")));
    names.push(format!("Ts_{far_load}"));
    let refs: Vec<&str> = names.iter().map(String::as_str).collect();
    let cols = csv_columns(&text, &refs).with_context(|| shown(&path))?;
    let h = sc.tau_s / 3600.0;
    let take = |c: &Vec<(usize, f64)>| -> Vec<(usize, f64)> {
        c.iter().filter(|(k, _)| rows.contains(k)).copied().collect()
    };
    let mut ts_low_by_load = Vec::new();
    let mut max_shortfall: f64 = 0.0;
    for col in &cols[3..3 + ids.len()] {
        let mut sum = 0.0;
        for (k, ts) in take(col) {
            let low = (sc.ts_min.at(k) - ts).max(0.0);
            max_shortfall = max_shortfall.max(low);
            sum += low * h;
        }
        ts_low_by_load.push(sum);
    }
    let nm = &sc.nmpc;
    let t0r_band_kh = take(&cols[1])
        .iter()
        .map(|(_, t)| ((nm.t0r_min_c - t).max(0.0) + (t - nm.t0r_max_c).max(0.0)) * h)
        .sum();
    let values = |c: &Vec<(usize, f64)>| take(c).into_iter().map(|(_, v)| v).collect();
    Ok(Span {
        ts_low_by_load,
        max_shortfall,
        t0r_band_kh,
        t0s: values(&cols[0]),
        ts_far: values(&cols[3 + ids.len()]),
        price: values(&cols[2]),
    })
}

fn study_loads(study: &SeasonStudy) -> anyhow::Result<Vec<String>> {
    let net = dhs_graph::Network::from_toml_str(&study.network_text)
        .with_context(|| study.network_path.display().to_string())?;
    Ok(net.load_ids().iter().map(|id| id.to_string()).collect())
}

/// `€ 1 234.5` style: thousands separated by a thin space as the documents write them.
fn eur(v: f64) -> String {
    let s = format!("{v:.1}");
    let (int, frac) = s.split_once('.').unwrap_or((&s, "0"));
    let neg = int.starts_with('-');
    let digits: Vec<char> = int.trim_start_matches('-').chars().collect();
    let mut out = String::new();
    for (i, c) in digits.iter().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) && digits.len() > 4 {
            out.push(' ');
        }
        out.push(*c);
    }
    format!("{}{out}.{frac}", if neg { "-" } else { "" })
}

/// Per-load violations as `load 5: 0.235 (0.23)`, loads with none omitted (`0` when none).
fn by_load(ids: &[String], kh: &[f64]) -> String {
    let parts: Vec<String> = ids
        .iter()
        .zip(kh)
        .filter(|(_, v)| **v >= 0.0005)
        .map(|(id, v)| format!("load {id}: {v:.3}"))
        .collect();
    if parts.is_empty() { "0".into() } else { parts.join(", ") }
}

/// The statuses of a run's solves, the largest counts first.
fn statuses(r: &RunResult) -> String {
    let mut v: Vec<(&String, &usize)> = r.unit.summary.statuses.iter().collect();
    v.sort_by(|a, b| b.1.cmp(a.1));
    v.iter().map(|(s, n)| format!("{n} {s}")).collect::<Vec<_>>().join(", ")
}

/// The document of a season-study run; writes its figures under `docs/figures/`.
pub(crate) fn document(
    study: &SeasonStudy,
    manifest: &Manifest,
    res: &Results<'_>,
    docs: &Path,
) -> anyhow::Result<String> {
    let p = &study.profile;
    let ids = study_loads(study)?;
    let mut s = String::new();
    let rev = &manifest.git_revision[..manifest.git_revision.len().min(12)];
    let _ = writeln!(s, "# The heating-season study ({} profile)\n", p.name);
    let _ = writeln!(
        s,
        "Generated by `cargo xtask reproduce-paper --study {}{}` (this build: `{rev}`{}); \
         every row names the revision that computed it. The pieces (scenarios, weather, \
         demand, price, forecaster, heating curve) are described in `docs/season.md`.\n",
        shown(&study.path),
        if p.name == "quick" { " --quick" } else { "" },
        if manifest.git_dirty { ", dirty work tree" } else { "" }
    );
    let period = match &p.season {
        Some(part) => format!("{} + {} days", part.start, part.days),
        None => "the whole profile".into(),
    };
    let _ = writeln!(
        s,
        "Profile `{}`: the baselines over {period} of each climate, the NMPC on {} sampled \
         period(s) of {} day(s) in {} variant(s); the model identified on {} samples (seed \
         {}) for at most {} epochs{}. Wall time of this run: {:.0} s.\n",
        p.name,
        study.weeks.len(),
        p.week_days,
        study.variants.len(),
        p.data_samples,
        p.data_seed,
        p.budget.epochs,
        p.budget.patience.map_or(String::new(), |n| format!(" (patience {n})")),
        manifest.total_seconds
    );

    // The model.
    let (d, m) = (&res.data.summary, &res.model.summary);
    let _ = writeln!(s, "## The NMPC's model\n");
    let _ = writeln!(
        s,
        "{}: `{}`, identified on {} samples of the MPRBS experiment's T0s with the demand of \
         `{}` (demand {:.2}-{:.2} of each load's design power; revision {}). Best epoch {} of \
         {}, validation FIT {:.2} %, test FIT {:.2} % (R² {:.2}-{:.2} %), {:.0} s of \
         training (revision {}).\n",
        study.model_label,
        shown(&study.model_config),
        d.samples,
        d.demand_file,
        d.demand_fraction[0],
        d.demand_fraction[1],
        revision(res.data),
        m.best_epoch,
        m.epochs_run,
        m.best_val_fit,
        m.fit,
        m.r2_min,
        m.r2_max,
        m.train_s,
        revision(res.model)
    );

    // Seasonal table.
    let _ = writeln!(s, "## The baselines: seasonal table\n");
    let _ = writeln!(
        s,
        "Over {period}. Storage-corrected: the run's cost with its change of stored heat \
         bought back at its mean price; Ts below bound: the sum over the loads of the plant's \
         load supply temperatures below the day/night bound; the curve's shift is the one \
         commissioned over the same period (`control --controller heating-curve --tune`).\n"
    );
    let _ = writeln!(
        s,
        "| climate | policy | days | cost, € | storage-corrected, € | heat, MWh | Ts below \
         bound, K·h | largest shortfall, K | T0r outside 40-70 °C, K·h | curve shift, K | \
         wall, s | revision |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in res.baselines {
        let sm = &r.unit.summary;
        let shift = if r.job.policy == Policy::TunedCurve {
            let t = read_text(&r.unit.dir.join("heating_curve_tuning.json"))?;
            let v: serde_json::Value = serde_json::from_str(&t)?;
            v["shift_k"].as_f64().map_or("–".into(), |x| format!("{x:+.2}"))
        } else {
            String::new()
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {:.1} | {:.3} | {:.2} | {:.2} | {shift} | {:.1} | {} |",
            study.climates[r.job.climate].label,
            policy_label(r.job.policy),
            day_rows(r).len(),
            eur(sm.cost_eur),
            eur(sm.cost_corrected_eur),
            sm.heat_mwh,
            sm.violation_ts_low_kh,
            sm.max_ts_shortfall_k,
            sm.violation_t0r_kh,
            sm.wall_s,
            revision(&r.unit)
        );
    }
    s.push('\n');

    // Monthly table.
    let _ = writeln!(
        s,
        "Per month: the sum of the days' storage-corrected costs, € (the constant rule / the \
         tuned heating curve); a month only partly in the period shows its days in it.\n"
    );
    let mut months: Vec<usize> = Vec::new();
    let mut table: Vec<(String, Vec<[f64; 2]>)> = Vec::new();
    for (ci, c) in study.climates.iter().enumerate() {
        let mut sums: std::collections::BTreeMap<usize, [f64; 2]> = Default::default();
        for r in res.baselines.iter().filter(|r| r.job.climate == ci) {
            let col = usize::from(r.job.policy == Policy::TunedCurve);
            let first = first_day(study, r);
            for row in day_rows(r) {
                let (month, _) = calendar(&c.start, first + row.day);
                sums.entry(month).or_default()[col] += row.cost_corrected_eur;
            }
        }
        // Season order: October first.
        let mut keys: Vec<usize> = sums.keys().copied().collect();
        keys.sort_by_key(|m| (m + 12 - 9) % 12);
        if months.len() < keys.len() {
            months = keys.clone();
        }
        table.push((c.label.clone(), keys.iter().map(|k| sums[k]).collect()));
    }
    let _ = writeln!(
        s,
        "| climate | {} |",
        months.iter().map(|m| MONTHS[*m]).collect::<Vec<_>>().join(" | ")
    );
    let _ = writeln!(s, "|---|{}", "---|".repeat(months.len()));
    for (label, vals) in &table {
        let cells: Vec<String> =
            vals.iter().map(|[a, b]| format!("{} / {}", eur(*a), eur(*b))).collect();
        let _ = writeln!(s, "| {label} | {} |", cells.join(" | "));
    }
    s.push('\n');

    // The NMPC weeks.
    let _ = writeln!(s, "## The NMPC on sampled weeks\n");
    let _ = writeln!(
        s,
        "Each NMPC run is `control --start MM-DD --days {}` of the season scenario: the \
         scenario's rule-based pre-run over the days before it, then the NMPC with the \
         scenario's offset-free observer and forecaster. The baselines' rows are the same days \
         of their runs above (the plant and the curve in the state their run reached). Costs \
         are the sums of the days' storage-corrected costs; the saving is against the tuned \
         curve's; Ts below bound per load (loads with none omitted) and the largest shortfall \
         of any load, from `trajectory.csv`.\n",
        p.week_days
    );
    let _ = writeln!(
        s,
        "| climate, period | policy | cost, € | storage-corrected, € | saving vs curve | Ts \
         below bound, K·h | largest shortfall, K | T0r band, K·h | mean / max solve, s | \
         fallbacks | statuses | revision |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut margin_rows: Vec<String> = Vec::new();
    for (wi, w) in study.weeks.iter().enumerate() {
        let c = &study.climates[w.climate];
        let sc = dhs_control::Scenario::from_toml_str(&c.texts[0])
            .map_err(|e| anyhow::anyhow!("{}: {e}", c.scenario.display()))?;
        let w_first = dhs_control::days_between(&c.start, &w.start).unwrap_or(0);
        let (m0, d0) = calendar(&c.start, w_first);
        let (m1, d1) = calendar(&c.start, w_first + p.week_days - 1);
        let period = if p.week_days == 1 {
            format!("{d0} {}", MONTHS[m0])
        } else {
            format!("{d0} {}-{d1} {}", MONTHS[m0], MONTHS[m1])
        };
        let head = format!("{}, {period} ({})", c.label, w.label);
        let per_day = sc.ts_min.steps_per_day;
        let base_of = |policy: Policy| {
            res.baselines.iter().find(|r| r.job.climate == w.climate && r.job.policy == policy)
        };
        let week_cost = |r: &RunResult, off: usize| -> [f64; 2] {
            day_rows(r)
                .iter()
                .filter(|row| (off..off + p.week_days).contains(&row.day))
                .fold([0.0, 0.0], |a, row| [a[0] + row.cost_eur, a[1] + row.cost_corrected_eur])
        };
        let curve = base_of(Policy::TunedCurve);
        let curve_cost = curve.map(|r| week_cost(r, w_first - first_day(study, r))[1]);
        let saving = |cc: f64| {
            curve_cost.map_or("–".into(), |base| format!("{:.2} %", 100.0 * (base - cc) / base))
        };
        let mut spans = Vec::new();
        for policy in [Policy::Rule, Policy::TunedCurve] {
            let Some(r) = base_of(policy) else { continue };
            let off = w_first - first_day(study, r);
            let [cost, corr] = week_cost(r, off);
            let sp = span(
                study,
                r,
                off * per_day..(off + p.week_days) * per_day,
                &sc,
                &study_far(study),
            )?;
            let _ = writeln!(
                s,
                "| {head} | {} | {} | {} | {} | {} | {:.2} | {:.2} | | | | {} |",
                policy_label(policy),
                eur(cost),
                eur(corr),
                if policy == Policy::TunedCurve { String::new() } else { saving(corr) },
                by_load(&ids, &sp.ts_low_by_load),
                sp.max_shortfall,
                sp.t0r_band_kh,
                revision(&r.unit)
            );
            spans.push((policy_label(policy).to_string(), sp));
        }
        let runs: Vec<&RunResult> = res.nmpc.iter().filter(|r| r.job.week == Some(wi)).collect();
        for r in &runs {
            let v = &study.variants[r.job.variant.unwrap_or(0)];
            let [cost, corr] = week_cost(r, 0);
            let sp = span(study, r, 0..p.week_days * per_day, &sc, &study_far(study))?;
            let sm = &r.unit.summary;
            let _ = writeln!(
                s,
                "| {head} | {} | {} | {} | **{}** | {} | {:.2} | {:.2} | {:.3} / {:.2} | {} | {} \
                 | {} |",
                v.label,
                eur(cost),
                eur(corr),
                saving(corr),
                by_load(&ids, &sp.ts_low_by_load),
                sp.max_shortfall,
                sp.t0r_band_kh,
                sm.mean_solve_s,
                sm.max_solve_s,
                sm.fallbacks,
                statuses(r),
                revision(&r.unit)
            );
            spans.push((v.label.clone(), sp));
        }
        // The margin's effect: each variant with the margin against its twin without.
        for r in &runs {
            let v = &study.variants[r.job.variant.unwrap_or(0)];
            if v.no_margin {
                continue;
            }
            let twin = runs.iter().find(|o| {
                let ov = &study.variants[o.job.variant.unwrap_or(0)];
                ov.no_margin && ov.perfect_forecast == v.perfect_forecast
            });
            let Some(twin) = twin else { continue };
            let (a, b) = (&r.unit.summary, &twin.unit.summary);
            let (ca, cb) = (week_cost(r, 0)[1], week_cost(twin, 0)[1]);
            margin_rows.push(format!(
                "| {head} | {} | {:+.3} % | {:.3} → {:.3} | {:.2} → {:.2} | {:.3} → {:.3} |",
                if v.perfect_forecast { "true demand" } else { "forecast demand" },
                100.0 * (ca - cb) / cb,
                b.violation_ts_low_kh,
                a.violation_ts_low_kh,
                b.max_ts_shortfall_k,
                a.max_ts_shortfall_k,
                b.mean_solve_s,
                a.mean_solve_s
            ));
        }
        if w.figure
            && let Some(curve) = curve
        {
            let file = format!("season_cold_week_{}.svg", c.name);
            let off = w_first - first_day(study, curve);
            let rows = off * per_day..(off + p.week_days) * per_day;
            let curve_span = span(study, curve, rows, &sc, &study_far(study))?;
            let nmpc = runs
                .iter()
                .find(|r| {
                    let v = &study.variants[r.job.variant.unwrap_or(0)];
                    !v.perfect_forecast && !v.no_margin
                })
                .or(runs.first());
            if let Some(nm) = nmpc {
                let v = &study.variants[nm.job.variant.unwrap_or(0)];
                let nm_span = span(study, nm, 0..p.week_days * per_day, &sc, &study_far(study))?;
                let svg = week_figure(
                    &format!("{}, {period}", c.label),
                    &[(v.label.as_str(), &nm_span), ("tuned heating curve", &curve_span)],
                    &sc,
                    &study_far(study),
                )?;
                write_atomic(&docs.join("figures").join(&file), svg.as_bytes())?;
                let _ = writeln!(s, "\n![{head}](figures/{file})\n");
                s.push_str(&format!(
                    "*{head}: station supply temperature T0s of the NMPC ({}) and of the tuned \
                     heating curve; the supply temperature of load {} (the far load) against \
                     its day/night bound; the day-ahead price.*\n\n",
                    v.label,
                    study_far(study)
                ));
            }
        }
        let _ = spans;
    }
    if !margin_rows.is_empty() {
        let _ = writeln!(s, "\n## The margin: with and without the adaptive back-off\n");
        let _ = writeln!(
            s,
            "The scenario's back-off (`[backoff]`) against the same runs without it \
             (`control --no-margin`): the change of the storage-corrected cost, and the \
             violation (K·h, every load), the largest shortfall (K) and the mean solve (s), \
             without → with the margin.\n"
        );
        let _ = writeln!(
            s,
            "| climate, period | demand | cost | Ts below bound, K·h | largest shortfall, K | \
             mean solve, s |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|");
        for row in &margin_rows {
            let _ = writeln!(s, "{row}");
        }
        s.push('\n');
    }
    Ok(s)
}

/// The load whose supply temperature the figure draws: the study's `far_load`.
fn study_far(study: &SeasonStudy) -> String {
    study.far_load.to_string()
}

fn policy_label(p: Policy) -> &'static str {
    match p {
        Policy::Rule => "constant 75 °C",
        Policy::TunedCurve => "tuned heating curve",
        Policy::Nmpc => "NMPC",
    }
}

fn plot_err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow::anyhow!("figure: {e}")
}

/// The cold week's figure: three panels against the day of the period (T0s of each run with
/// the station's limits; the far load's Ts of each run with its day/night bound; the price),
/// each with its legend in a band above the data.
fn week_figure(
    title: &str,
    runs: &[(&str, &Span)],
    sc: &dhs_control::Scenario,
    far: &str,
) -> anyhow::Result<String> {
    let day = |k: usize| k as f64 * sc.tau_s / 86400.0;
    let n = runs.iter().map(|(_, s)| s.t0s.len()).max().unwrap_or(0);
    let nm = &sc.nmpc;
    let series = |f: &dyn Fn(&Span) -> &Vec<f64>| -> Vec<(String, Vec<(f64, f64)>)> {
        runs.iter()
            .map(|(l, s)| {
                (l.to_string(), f(s).iter().enumerate().map(|(k, v)| (day(k), *v)).collect())
            })
            .collect()
    };
    let bound =
        |v: &dyn Fn(usize) -> f64| -> Vec<(f64, f64)> { (0..n).map(|k| (day(k), v(k))).collect() };
    type Lines = Vec<(String, Vec<(f64, f64)>)>;
    let panels: Vec<(String, &str, Lines, Lines)> = vec![
        (
            format!("{title}: station supply temperature T0s"),
            "°C",
            series(&|s| &s.t0s),
            vec![
                (
                    format!("limits {} / {} °C", nm.t0s_min_c, nm.t0s_max_c),
                    bound(&|_| nm.t0s_min_c),
                ),
                (String::new(), bound(&|_| nm.t0s_max_c)),
            ],
        ),
        (
            format!("supply temperature of load {far}"),
            "°C",
            series(&|s| &s.ts_far),
            vec![(
                format!("lower bound {} / {} °C", sc.ts_min.ts_min_night_c, sc.ts_min.ts_min_day_c),
                bound(&|k| sc.ts_min.at(k)),
            )],
        ),
        (
            "day-ahead electricity price".into(),
            "€/MWh",
            series(&|s| &s.price)
                .into_iter()
                .take(1)
                .map(|(_, p)| ("price".to_string(), p))
                .collect(),
            vec![],
        ),
    ];
    let (w, h) = (1000u32, 300u32);
    let mut svg = String::new();
    {
        let root =
            SVGBackend::with_string(&mut svg, (w, h * panels.len() as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let areas = root.split_evenly((panels.len(), 1));
        let colors =
            [RGBColor(0x1f, 0x77, 0xb4), RGBColor(0xd6, 0x27, 0x28), RGBColor(0x2c, 0xa0, 0x2c)];
        for ((ptitle, unit, lines, bounds), area) in panels.iter().zip(areas.iter()) {
            let (mut y0, mut y1) = (f64::MAX, f64::MIN);
            for (_, pts) in lines.iter().chain(bounds) {
                for &(_, y) in pts.iter().filter(|p| p.1.is_finite()) {
                    (y0, y1) = (y0.min(y), y1.max(y));
                }
            }
            if y1 <= y0 {
                y1 = y0 + 1.0;
            }
            // A band above the data for the legend: a third of the panel's height.
            let range = y1 - y0;
            let (y0, y1) = (y0 - 0.05 * range, y1 + 0.55 * range);
            let x1 = day(n.max(1));
            let mut chart = ChartBuilder::on(area)
                .caption(ptitle, ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(36)
                .y_label_area_size(60)
                .build_cartesian_2d(0.0..x1, y0..y1)
                .map_err(plot_err)?;
            chart
                .configure_mesh()
                .x_desc("day of the period")
                .y_desc(*unit)
                .light_line_style(WHITE.mix(0.0))
                .draw()
                .map_err(plot_err)?;
            for (i, (name, pts)) in lines.iter().enumerate() {
                let style = colors[i % colors.len()].stroke_width(2);
                chart
                    .draw_series(LineSeries::new(pts.iter().copied(), style))
                    .map_err(plot_err)?
                    .label(name.as_str())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
            }
            for (name, pts) in bounds {
                let style = BLACK.stroke_width(1);
                let drawn = chart
                    .draw_series(LineSeries::new(pts.iter().copied(), style))
                    .map_err(plot_err)?;
                if !name.is_empty() {
                    drawn
                        .label(name.as_str())
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
                }
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.9))
                .border_style(BLACK)
                .draw()
                .map_err(plot_err)?;
        }
        root.present().map_err(plot_err)?;
    }
    Ok(svg)
}
