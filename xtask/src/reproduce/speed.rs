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
use serde_json::json;

use super::grid::GridResult;
use super::store::Unit;
use super::study::Study;
use super::{ControlRun, first_seed};
use crate::fsutil::{read_text, write_atomic};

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
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Bench {
    pub(crate) id: String,
    pub(crate) mean_s: f64,
    pub(crate) lower_s: f64,
    pub(crate) upper_s: f64,
    pub(crate) confidence: f64,
}

/// One timing the run measured, with the paper's where it reports one.
#[derive(Debug, Clone)]
pub(crate) struct Timing {
    pub(crate) what: String,
    pub(crate) ours_s: Option<f64>,
    pub(crate) paper: Option<&'static str>,
}

/// What stage 5 found and measured.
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
    let mut lines = history.lines();
    let col = lines.next()?.split(',').position(|h| h == "wall_s")?;
    let v: Vec<f64> =
        lines.filter_map(|l| l.split(',').nth(col).and_then(|x| x.parse().ok())).collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// The timings of this run: data stage, epoch time and time to the best epoch per model
/// (first seed), NMPC solve times and the day's wall time per controller.
pub(crate) fn measured(
    study: &Study,
    data: &Unit,
    grid: &[GridResult],
    control: &[ControlRun],
) -> anyhow::Result<Vec<Timing>> {
    let paper = |s: &'static str| study.paper.then_some(s);
    let mut out = vec![Timing {
        what: format!(
            "data stage: simulate {} MPRBS samples and write the files (wall)",
            data.summary["samples"]
        ),
        ours_s: Some(data.seconds),
        paper: None,
    }];
    for (m, entry) in study.grid.iter().enumerate() {
        let Some(r) = first_seed(grid, m) else { continue };
        let history = read_text(&r.unit.dir.join("history.csv"))?;
        out.push(Timing {
            what: format!("{}: mean epoch (seed {})", entry.label, r.seed),
            ours_s: mean_epoch_s(&history),
            paper: None,
        });
        let to_best = match entry.name.as_str() {
            "pi_gru_54" => paper("3660 (61 min, 371 epochs)"),
            "gru_54" => paper("6360 (106 min, 1171 epochs)"),
            _ => None,
        };
        out.push(Timing {
            what: format!("{}: training to the best epoch (seed {})", entry.label, r.seed),
            ours_s: r.unit.summary["time_to_best_s"].as_f64(),
            paper: to_best,
        });
    }
    for c in control {
        let solve_paper = match c.model.as_deref() {
            Some("pi_gru_30") => paper("17"),
            Some("gru_54") => paper("40"),
            _ => None,
        };
        if c.model.is_some() {
            out.push(Timing {
                what: format!("{}: mean NMPC solve per step", c.label),
                ours_s: c.summary["mean_solve_s"].as_f64(),
                paper: solve_paper,
            });
            out.push(Timing {
                what: format!("{}: max NMPC solve per step", c.label),
                ours_s: c.summary["max_solve_s"].as_f64(),
                paper: None,
            });
            // Solve time over the day divided by its SQP iterations.
            let per_iteration = || {
                let total = c.summary["mean_solve_s"].as_f64()? * c.summary["steps"].as_f64()?;
                Some(total / c.summary["sqp_iterations"].as_f64().filter(|&n| n > 0.0)?)
            };
            out.push(Timing {
                what: format!("{}: mean time per SQP iteration", c.label),
                ours_s: per_iteration(),
                paper: match c.model.as_deref() {
                    Some("gru_90") => paper("about 180 (\"almost three minutes per iteration\")"),
                    _ => None,
                },
            });
        }
        out.push(Timing {
            what: format!("{}: control day incl. pre-run (wall)", c.label),
            ours_s: c.summary["wall_s"].as_f64(),
            paper: None,
        });
    }
    if study.paper && !control.iter().any(|c| c.model.as_deref() == Some("gru_90")) {
        out.push(Timing {
            what: "NMPC with the 90-state GRU, per solver iteration (not run here)".to_string(),
            ours_s: None,
            paper: paper("about 180 (\"almost three minutes per iteration\")"),
        });
    }
    Ok(out)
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
    /// `OUT/speed.json`.
    pub(crate) fn to_json(&self) -> serde_json::Value {
        json!({
            "criterion_dir": self.criterion_dir.display().to_string(),
            "benches": self.benches.iter().map(|b| json!({
                "id": b.id, "mean_s": b.mean_s, "lower_s": b.lower_s, "upper_s": b.upper_s,
                "confidence": b.confidence,
            })).collect::<Vec<_>>(),
            "figure": self.figure,
            "measured": self.measured.iter().map(|t| json!({
                "what": t.what, "ours_s": t.ours_s, "paper": t.paper,
            })).collect::<Vec<_>>(),
        })
    }

    /// Section 5 of `results.md`.
    pub(crate) fn section(&self, s: &mut String, study: &Study) {
        let _ = writeln!(s, "## 5. Speed\n");
        let _ = writeln!(
            s,
            "Timings of this run (wall clock on the machine above, shared with whatever else ran \
             on it, so treat them as indications){}.\n",
            if study.paper {
                "; the paper's are from its own hardware (PyTorch training, CasADi/IPOPT NMPC)"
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
                t.paper.unwrap_or("-")
            );
        }
        let _ = writeln!(s);
        if self.benches.is_empty() {
            let _ = writeln!(
                s,
                "No criterion results were found in `{}`, so there is no benchmark table. They \
                 come from (each writes `target/criterion/`, then re-run this command):\n",
                self.criterion_dir.display()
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
            self.criterion_dir.display(),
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
