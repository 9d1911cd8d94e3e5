//! Reading the data of `train`, `evaluate` and `predict`: the regular data CSV of
//! `docs/formats.md` §4 as before, or a history CSV (ISO 8601 `time` or `time_s`, irregular
//! stamps, gaps, empty cells; `docs/formats.md` §16) resampled onto the model's
//! sample time by `dhs_signals::history` into a `pi_rnn::Table` with missing values, which
//! `pi-rnn` masks.

use std::path::Path;

use anyhow::{Context, bail};
use dhs_signals::history::{self, History, ResampleReport};
use pi_rnn::Table;

/// The options every command that reads data shares.
#[derive(clap::Args, Debug, Clone, Copy)]
pub(crate) struct HistoryArgs {
    /// History data only: the longest gap filled by linear interpolation, s (the gaps
    /// longer than it are masked). 0: interpolate nothing.
    #[arg(long, default_value_t = history::DEFAULT_MAX_GAP_S)]
    pub(crate) max_gap_s: f64,
}

impl Default for HistoryArgs {
    fn default() -> HistoryArgs {
        HistoryArgs { max_gap_s: history::DEFAULT_MAX_GAP_S }
    }
}

/// The data options of `train`: the history options and the sample time to resample to.
#[derive(clap::Args, Debug, Clone, Copy)]
pub(crate) struct TrainDataArgs {
    /// History data only: the sample time τ to resample to, s (a regular data CSV has its
    /// own, from `time_s`).
    #[arg(long, default_value_t = 300.0)]
    pub(crate) tau_s: f64,
    #[command(flatten)]
    pub(crate) gaps: HistoryArgs,
}

impl Default for TrainDataArgs {
    fn default() -> TrainDataArgs {
        TrainDataArgs { tau_s: 300.0, gaps: HistoryArgs::default() }
    }
}

/// Data read for a command: the table and, for a history, what resampling did.
pub(crate) struct Data {
    pub(crate) table: Table,
    pub(crate) resampled: Option<ResampleReport>,
}

/// Reads `path`: a history (`dhs_signals::history::is_history`) is resampled to `tau_s`
/// with gaps of at most `args.max_gap_s` interpolated; any other file is the regular data
/// CSV, read as before. A history column with no value in any row is an error naming it.
pub(crate) fn read_data(path: &Path, tau_s: f64, args: HistoryArgs) -> anyhow::Result<Data> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    if !history::is_history(&text) {
        let table = Table::from_csv_str(&text).with_context(|| format!("{}", path.display()))?;
        return Ok(Data { table, resampled: None });
    }
    let h = History::from_csv_str(&text).with_context(|| format!("{}", path.display()))?;
    let n_c = h.columns().len();
    for (c, name) in h.columns().iter().enumerate() {
        if h.values().iter().skip(c).step_by(n_c.max(1)).all(|v| v.is_nan()) {
            bail!("{}: column `{name}`: no value in any row (every cell is empty)", path.display());
        }
    }
    let r = h.resample(tau_s, args.max_gap_s).with_context(|| format!("{}", path.display()))?;
    let table =
        Table::with_missing(r.columns, r.values).with_context(|| format!("{}", path.display()))?;
    table.check_ranges().with_context(|| format!("{}: resampled to {tau_s} s", path.display()))?;
    Ok(Data { table, resampled: Some(r.report) })
}

/// Whether the file at `path` is a history (`dhs_signals::history::is_history`).
pub(crate) fn is_history_file(path: &Path) -> anyhow::Result<bool> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    Ok(history::is_history(&text))
}

/// The line that says what resampling did (for the commands' output).
pub(crate) fn describe(path: &Path, tau_s: f64, args: HistoryArgs, r: &ResampleReport) -> String {
    format!(
        "history {}: {} rows resampled to {} samples of {tau_s} s; of {} empty cells {} \
         interpolated (gaps up to {} s), {} missing; {} samples with a missing value",
        path.display(),
        r.source_rows,
        r.bins,
        r.empty_cells,
        r.interpolated_cells,
        args.max_gap_s,
        r.missing_cells,
        r.rows_with_missing
    )
}

/// The resampling report as JSON (for the commands' JSON summaries).
pub(crate) fn report_json(r: &ResampleReport, tau_s: f64, args: HistoryArgs) -> serde_json::Value {
    serde_json::json!({
        "tau_s": tau_s,
        "max_gap_s": args.max_gap_s,
        "source_rows": r.source_rows,
        "samples": r.bins,
        "empty_cells": r.empty_cells,
        "interpolated_cells": r.interpolated_cells,
        "missing_cells": r.missing_cells,
        "samples_with_missing": r.rows_with_missing,
    })
}

/// One line on the masked amount of a [`pi_rnn::MaskReport`].
pub(crate) fn describe_mask(what: &str, m: &pi_rnn::MaskReport) -> String {
    format!(
        "{what}: {} rows, {} with a missing value, {} gap-free run(s), {} rows used",
        m.rows, m.missing_rows, m.runs, m.used_rows
    )
}

#[cfg(test)]
mod tests;
