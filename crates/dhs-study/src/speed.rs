//! Stage 5 of `reproduce-paper`: speed. The criterion benchmarks found on disk (a table of
//! mean and 95 % confidence interval per bench id and a bar chart) and the timings the run
//! itself measured (data simulation, epoch time per model, time to the best epoch, NMPC solve
//! times, wall time of the control day) beside the paper's.
//!
//! Criterion writes `<target>/criterion/<bench dir>/new/estimates.json` (times in ns) and
//! `benchmark.json` (the bench id) for every benchmark run; this stage only reads them, it
//! never runs a benchmark. Without any, the document says so and gives the commands.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use serde::Serialize;

use super::control_stage::ControlRun;
use super::grid::{GridResult, first_seed};
use super::shown;
use super::stages::csv_columns;
use super::study::Study;
use super::summary::DataSummary;
use crate::fsutil::{read_text, write_atomic};
use study_runner::Unit;

/// The commands that produce the criterion results this stage reads.
pub(crate) const BENCH_COMMANDS: [&str; 5] = [
    "cargo bench -p dhs-sim --bench main",
    "cargo bench -p rnn-core --bench main",
    "cargo bench -p pi-rnn --bench main",
    "cargo bench -p nmpc --bench main",
    "cargo bench -p dhs-graph --bench main",
];

/// One criterion benchmark: its id and the mean time per iteration with its confidence
/// interval, in seconds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub(crate) struct Bench {
    pub(crate) id: String,
    pub(crate) mean_s: f64,
    pub(crate) lower_s: f64,
    pub(crate) upper_s: f64,
    pub(crate) confidence: f64,
}

/// One timing the run measured, with the paper's where it reports one.
#[derive(Debug, Clone, Serialize)]
pub(crate) struct Timing {
    pub(crate) what: String,
    pub(crate) ours_s: Option<f64>,
    /// The paper's value, s, with its source in words.
    pub(crate) paper: Option<String>,
}

/// What stage 5 found and measured (`OUT/speed.json`).
#[derive(Serialize)]
pub(crate) struct SpeedReport {
    pub(crate) criterion_dir: PathBuf,
    pub(crate) benches: Vec<Bench>,
    /// File name of the bar chart under `figures/` (only with benchmarks).
    pub(crate) figure: Option<String>,
    pub(crate) measured: Vec<Timing>,
}

/// `$CARGO_TARGET_DIR/criterion`, else `target/criterion` (the workspace's, relative to the
/// working directory `cargo xtask` runs in).
pub(crate) fn default_criterion_dir() -> PathBuf {
    match std::env::var_os("CARGO_TARGET_DIR") {
        Some(dir) if !dir.is_empty() => PathBuf::from(dir).join("criterion"),
        _ => PathBuf::from("target").join("criterion"),
    }
}

fn find_estimates(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    let mut entries: Vec<_> = entries.flatten().map(|e| e.path()).collect();
    entries.sort();
    for path in entries {
        if !path.is_dir() || path.file_name().is_some_and(|n| n == "report") {
            continue;
        }
        if path.file_name().is_some_and(|n| n == "new") {
            if path.join("estimates.json").is_file() && path.join("benchmark.json").is_file() {
                out.push(path);
            }
        } else {
            find_estimates(&path, out);
        }
    }
}

/// One benchmark from its `new/` directory; errors name the file and the field.
fn read_bench(new_dir: &Path) -> anyhow::Result<Bench> {
    let est_path = new_dir.join("estimates.json");
    let bench_path = new_dir.join("benchmark.json");
    let est: serde_json::Value = serde_json::from_str(&read_text(&est_path)?)
        .with_context(|| format!("{}: not JSON", est_path.display()))?;
    let meta: serde_json::Value = serde_json::from_str(&read_text(&bench_path)?)
        .with_context(|| format!("{}: not JSON", bench_path.display()))?;
    let id = meta["full_id"]
        .as_str()
        .with_context(|| format!("{}: no string field `full_id`", bench_path.display()))?
        .to_string();
    let num = |v: &serde_json::Value, field: &str| -> anyhow::Result<f64> {
        v.as_f64()
            .filter(|x| x.is_finite())
            .with_context(|| format!("{}: field `{field}` is not a number", est_path.display()))
    };
    let mean = &est["mean"];
    let ci = &mean["confidence_interval"];
    Ok(Bench {
        id,
        mean_s: num(&mean["point_estimate"], "mean.point_estimate")? * 1e-9,
        lower_s: num(&ci["lower_bound"], "mean.confidence_interval.lower_bound")? * 1e-9,
        upper_s: num(&ci["upper_bound"], "mean.confidence_interval.upper_bound")? * 1e-9,
        confidence: num(&ci["confidence_level"], "mean.confidence_interval.confidence_level")?,
    })
}

/// Every benchmark under a criterion directory, sorted by id (none if it does not exist).
pub(crate) fn read_benches(criterion_dir: &Path) -> anyhow::Result<Vec<Bench>> {
    let mut dirs = Vec::new();
    find_estimates(criterion_dir, &mut dirs);
    let mut benches = dirs.iter().map(|d| read_bench(d)).collect::<anyhow::Result<Vec<_>>>()?;
    benches.sort_by(|a, b| a.id.cmp(&b.id));
    Ok(benches)
}

/// Mean of column `wall_s` of a `history.csv`: seconds per epoch.
fn mean_epoch_s(history: &str) -> Option<f64> {
    let col = csv_columns(history, &["wall_s"]).ok()?.remove(0);
    (!col.is_empty()).then(|| col.iter().map(|(_, v)| v).sum::<f64>() / col.len() as f64)
}

/// The timings of this run: data stage, epoch time and time to the best epoch per model
/// (first seed), NMPC solve times and the day's wall time per controller, beside the paper's
/// (the study's `[paper]`).
pub(crate) fn measured(
    study: &Study,
    data: &Unit<DataSummary>,
    grid: &[GridResult],
    control: &[ControlRun],
) -> Vec<Timing> {
    let mut out = vec![Timing {
        what: format!(
            "data stage: simulate {} MPRBS samples and write the files (wall)",
            data.summary.samples
        ),
        ours_s: Some(data.seconds),
        paper: None,
    }];
    for (m, entry) in study.grid.iter().enumerate() {
        let Some(r) = first_seed(grid, m) else { continue };
        let history = read_text(&r.unit.dir.join("history.csv")).ok();
        out.push(Timing {
            what: format!("{}: mean epoch (seed {})", entry.label, r.seed),
            ours_s: history.as_deref().and_then(mean_epoch_s),
            paper: None,
        });
        let to_best = study.paper_model(&entry.name).and_then(|p| {
            let (min, epoch) = (p.time_to_best_min?, p.best_epoch?);
            Some(format!("{:.0} ({min} min, {epoch} epochs)", 60.0 * min))
        });
        out.push(Timing {
            what: format!("{}: training to the best epoch (seed {})", entry.label, r.seed),
            ours_s: Some(r.unit.summary.time_to_best_s),
            paper: to_best,
        });
    }
    let per_iteration_paper = |model: &str| {
        let p = study.paper_control(Some(model))?;
        let t = p.iteration_s?;
        Some(match &p.iteration_quote {
            Some(q) => format!("about {t:.0} (\"{q}\")"),
            None => format!("about {t:.0}"),
        })
    };
    for c in control {
        let paper = study.paper_control(c.model.as_deref());
        let m = &c.summary;
        if let Some(model) = c.model.as_deref() {
            out.push(Timing {
                what: format!("{}: mean NMPC solve per step", c.label),
                ours_s: Some(m.mean_solve_s),
                paper: paper.and_then(|p| p.mean_solve_s).map(|t| format!("{t:.0}")),
            });
            out.push(Timing {
                what: format!("{}: max NMPC solve per step", c.label),
                ours_s: Some(m.max_solve_s),
                paper: None,
            });
            // Solve time over the day divided by its SQP iterations.
            out.push(Timing {
                what: format!("{}: mean time per SQP iteration", c.label),
                ours_s: (m.sqp_iterations > 0)
                    .then(|| m.mean_solve_s * m.steps as f64 / m.sqp_iterations as f64),
                paper: per_iteration_paper(model),
            });
        }
        out.push(Timing {
            what: format!("{}: control day incl. pre-run (wall)", c.label),
            ours_s: Some(m.wall_s),
            paper: None,
        });
    }
    // The paper's per-iteration times of NMPCs this study does not run.
    for entry in &study.grid {
        let run_here = control.iter().any(|c| c.model.as_deref() == Some(entry.name.as_str()));
        if let Some(paper) = per_iteration_paper(&entry.name).filter(|_| !run_here) {
            out.push(Timing {
                what: format!("NMPC with the {}, per solver iteration (not run here)", entry.label),
                ours_s: None,
                paper: Some(paper),
            });
        }
    }
    out
}

/// Stage 5: reads the criterion results, draws their bar chart into `docs/figures/`.
pub(crate) fn stage_speed(
    criterion_dir: &Path,
    measured: Vec<Timing>,
    docs: &Path,
    slug: &str,
) -> anyhow::Result<SpeedReport> {
    let benches = read_benches(criterion_dir)?;
    let figure = if benches.is_empty() {
        None
    } else {
        let file = format!("{slug}_benchmarks.svg");
        let bars: Vec<crate::figures::Bar> = benches
            .iter()
            .map(|b| crate::figures::Bar {
                name: b.id.clone(),
                value: b.mean_s,
                lower: b.lower_s,
                upper: b.upper_s,
            })
            .collect();
        let svg = crate::figures::bars_svg(
            "criterion benchmarks: mean time per iteration (95 % CI)",
            "seconds per iteration (log scale)",
            &bars,
        )?;
        write_atomic(&docs.join("figures").join(&file), svg.as_bytes())?;
        Some(file)
    };
    eprintln!("[speed] {} criterion benchmark(s) in {}", benches.len(), criterion_dir.display());
    Ok(SpeedReport { criterion_dir: criterion_dir.to_path_buf(), benches, figure, measured })
}

/// Seconds with a unit that fits.
fn fmt_s(s: f64) -> String {
    match s.abs() {
        x if x >= 1.0 => format!("{s:.2} s"),
        x if x >= 1e-3 => format!("{:.3} ms", s * 1e3),
        x if x >= 1e-6 => format!("{:.3} µs", s * 1e6),
        _ => format!("{:.1} ns", s * 1e9),
    }
}

impl SpeedReport {
    /// Section 5 of `results.md`.
    pub(crate) fn section(&self, s: &mut String, study: &Study) {
        let _ = writeln!(s, "## 5. Speed\n");
        let _ = writeln!(
            s,
            "Timings of this run (wall clock on the machine above, shared with whatever else ran \
             on it, so treat them as indications){}.\n",
            if study.paper.is_some() {
                "; the paper's (Section 5) are from its own hardware (PyTorch training, \
                 CasADi/IPOPT NMPC)"
            } else {
                ""
            }
        );
        let _ = writeln!(s, "| quantity | ours | paper [s] |\n|---|---|---|");
        for t in &self.measured {
            let _ = writeln!(
                s,
                "| {} | {} | {} |",
                t.what,
                t.ours_s.map_or("-".to_string(), fmt_s),
                t.paper.as_deref().unwrap_or("–")
            );
        }
        let _ = writeln!(s);
        if self.benches.is_empty() {
            let _ = writeln!(
                s,
                "No criterion results were found in `{}`, so there is no benchmark table. They \
                 come from (each writes `target/criterion/`, then re-run this command):\n",
                shown(&self.criterion_dir)
            );
            for cmd in BENCH_COMMANDS {
                let _ = writeln!(s, "    {cmd}");
            }
            let _ = writeln!(s);
            return;
        }
        let _ = writeln!(
            s,
            "Criterion benchmarks found in `{}` (the latest run of each; mean time per \
             iteration and its {:.0} % confidence interval):\n",
            shown(&self.criterion_dir),
            100.0 * self.benches[0].confidence
        );
        let _ = writeln!(s, "| bench | mean | CI low | CI high |\n|---|---|---|---|");
        for b in &self.benches {
            let _ = writeln!(
                s,
                "| `{}` | {} | {} | {} |",
                b.id,
                fmt_s(b.mean_s),
                fmt_s(b.lower_s),
                fmt_s(b.upper_s)
            );
        }
        let _ = writeln!(
            s,
            "\nOnly benchmarks that have been run (into this directory) appear; every crate's \
             benches run with {}.\n",
            BENCH_COMMANDS.map(|c| format!("`{c}`")).join(", ")
        );
        if let Some(file) = &self.figure {
            let _ = writeln!(s, "![criterion benchmarks](figures/{file})\n");
        }
    }
}

#[cfg(test)]
mod tests;
