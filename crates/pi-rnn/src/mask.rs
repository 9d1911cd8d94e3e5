//! Data with gaps: which samples a model may use, and the free-run metrics on the gap-free
//! runs of a block.
//!
//! A [`Table`] from a resampled history holds NaN where a value is missing
//! ([`Table::with_missing`]). A sample (row) is valid for a model when every signal of its
//! inputs and outputs is present (`Ptot_<id>` needs every other demand). Training draws only
//! windows of valid samples (`rnn_core::SeqData::with_valid`); the metrics run the model
//! free from a zero state over each maximal run of valid samples longer than the washout and
//! stack the samples after each run's washout into one FIT and per-output R² (the formulas of
//! `eq:fit` and `eq:r2` on the stacked samples). Nothing is interpolated here: the resampling
//! (`dhs_signals::history`) fills only its bounded short gaps. [`MaskReport`] says how much
//! was left out; a table without a missing value gives the results of the unmasked path.

use std::ops::Range;

use rnn_core::SequenceModel;
use serde::{Deserialize, Serialize};

use crate::data::{Metrics, Table, free_run, metrics};
use crate::error::PiRnnError;
use crate::model_file::ModelFile;

/// How much of a block the gaps took (recorded in `model.json` and the metrics JSON only for
/// data with a missing value).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaskReport {
    /// Rows of the block.
    pub rows: usize,
    /// Rows with a missing input or output of the model.
    pub missing_rows: usize,
    /// Maximal runs of valid rows.
    pub runs: usize,
    /// Rows that enter the loss or the metric: for the metrics, the rows after each run's
    /// washout of the runs longer than it; for training, the rows of some gap-free window.
    pub used_rows: usize,
}

/// The [`MaskReport`] of the three blocks of an identification.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SplitMasks {
    /// The training block (`used_rows`: rows of some gap-free training window).
    pub train: MaskReport,
    /// The validation block (`used_rows`: rows scored by the validation FIT).
    pub val: MaskReport,
    /// The test block (`used_rows`: rows scored by the test metrics).
    pub test: MaskReport,
}

/// Valid rows for `names` over `rows`: every named signal finite.
pub fn valid_rows(
    table: &Table,
    names: &[String],
    rows: Range<usize>,
) -> Result<Vec<bool>, PiRnnError> {
    let data = table.select(names, rows.clone())?;
    let n = names.len().max(1);
    Ok(data.chunks(n).map(|r| r.iter().all(|v| v.is_finite())).collect())
}

/// The maximal runs of `true` in `valid`.
pub(crate) fn runs(valid: &[bool]) -> Vec<Range<usize>> {
    let mut out = Vec::new();
    let mut k = 0;
    while k < valid.len() {
        if !valid[k] {
            k += 1;
            continue;
        }
        let start = k;
        while k < valid.len() && valid[k] {
            k += 1;
        }
        out.push(start..k);
    }
    out
}

/// The report of a block scored after `washout` on the runs of more than `min_run` rows
/// (the trainer's validation scores runs longer than the washout, the metrics of
/// [`free_run_metrics_masked`] runs longer than the washout + 1).
pub(crate) fn metrics_report(valid: &[bool], washout: usize, min_run: usize) -> MaskReport {
    let runs = runs(valid);
    MaskReport {
        rows: valid.len(),
        missing_rows: valid.iter().filter(|v| !**v).count(),
        runs: runs.len(),
        used_rows: runs.iter().filter(|r| r.len() > min_run).map(|r| r.len() - washout).sum(),
    }
}

/// The report of a training block with windows of `window_len`, drawn from starts
/// `0..rows − window_len` as the trainer does.
pub(crate) fn training_report(valid: &[bool], window_len: usize) -> MaskReport {
    let runs = runs(valid);
    let end = valid.len().saturating_sub(window_len);
    let mut covered = vec![false; valid.len()];
    for r in &runs {
        // Starts s in r with s + window_len <= r.end and s < end.
        let last = r.end.saturating_sub(window_len).min(end.saturating_sub(1));
        if r.len() >= window_len && r.start <= last && end > 0 {
            covered[r.start..last + window_len].iter_mut().for_each(|c| *c = true);
        }
    }
    MaskReport {
        rows: valid.len(),
        missing_rows: valid.iter().filter(|v| !**v).count(),
        runs: runs.len(),
        used_rows: covered.iter().filter(|c| **c).count(),
    }
}

/// [`crate::free_run_metrics`] on a block with gaps: `valid` flags the rows of `u` and `y`
/// (row-major `T × n_u`, `T × n_y`; invalid rows may hold NaN). Each run of valid rows longer
/// than `washout` runs free from a zero state; the metrics are computed on the rows after each
/// run's washout, stacked, and carry their [`MaskReport`] in `masked`. The predictions are
/// `T × n_y`, NaN where nothing was predicted. An error when no run is longer than the
/// washout.
pub fn free_run_metrics_masked<M: SequenceModel>(
    model: &M,
    names: &[String],
    u: &[f64],
    y: &[f64],
    valid: &[bool],
    washout: usize,
) -> Result<(Metrics, Vec<f64>), PiRnnError> {
    let d = model.dims();
    if names.len() != d.n_y || valid.len() * d.n_u != u.len() || valid.len() * d.n_y != y.len() {
        return Err(PiRnnError::Data { reason: "inputs/outputs do not match the model".into() });
    }
    let mut pred = vec![f64::NAN; y.len()];
    let (mut yt, mut pt) = (Vec::new(), Vec::new());
    for r in runs(valid).into_iter().filter(|r| r.len() > washout + 1) {
        let (us, ys) = (&u[r.start * d.n_u..r.end * d.n_u], &y[r.start * d.n_y..r.end * d.n_y]);
        let p = free_run(model, us, ys, washout)?;
        yt.extend_from_slice(&ys[washout * d.n_y..]);
        pt.extend_from_slice(&p[washout * d.n_y..]);
        pred[r.start * d.n_y..r.end * d.n_y].copy_from_slice(&p);
    }
    if yt.is_empty() {
        let longest = runs(valid).iter().map(|r| r.len()).max().unwrap_or(0);
        return Err(PiRnnError::Data {
            reason: format!(
                "no run of samples without a missing value is longer than the washout {washout} \
                 + 1 (the longest has {longest} of {} rows)",
                valid.len()
            ),
        });
    }
    let mut metrics = metrics(names, &yt, &pt)?;
    metrics.masked = Some(metrics_report(valid, washout, washout + 1));
    Ok((metrics, pred))
}

/// The longest run of valid rows (the first of equal length).
pub(crate) fn longest_run(valid: &[bool]) -> Option<Range<usize>> {
    runs(valid).into_iter().rev().max_by_key(|r| r.len())
}

/// The rows of a block on which the validation-error quantiles are taken: the block itself,
/// or for a table with gaps its longest run of rows valid for the model (`ErrorQuantiles`
/// needs one uninterrupted free run).
pub(crate) fn quantile_rows(
    file: &ModelFile,
    table: &Table,
    rows: Range<usize>,
) -> Result<Range<usize>, PiRnnError> {
    if !table.has_missing() {
        return Ok(rows);
    }
    let valid = valid_rows(table, &model_signals(file), rows.clone())?;
    let r = longest_run(&valid).ok_or_else(|| PiRnnError::Data {
        reason: format!("rows {}..{} hold no row without a missing value", rows.start, rows.end),
    })?;
    Ok(rows.start + r.start..rows.start + r.end)
}

/// The model's inputs then outputs: the signals a valid row needs.
pub(crate) fn model_signals(file: &ModelFile) -> Vec<String> {
    file.inputs.iter().chain(&file.outputs).cloned().collect()
}

#[cfg(test)]
mod tests;
