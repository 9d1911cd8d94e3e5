//! Data tables, normalisation statistics, and the identification metrics of `sec:results`
//! (FIT `eq:fit` over all outputs stacked, per-output FIT and R² `eq:r2`) in free run.

use std::collections::BTreeMap;
use std::ops::Range;

use dhs_signals::Signal;
use rnn_core::{Normalization, SequenceModel, fit, r2};
use serde::{Deserialize, Deserializer, Serialize};

use crate::error::PiRnnError;
use crate::model_file::ModelFile;

/// A numeric table: named columns, row-major values. Built from CSV text
/// ([`Table::from_csv_str`]) or from owned parts ([`Table::new`], which takes the `columns`
/// and `values` of a `dhs_sim::Dataset` without copying).
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    columns: Vec<String>,
    data: Vec<f64>,
}

impl Table {
    /// Checks that `data` holds whole rows of finite values and that names are unique.
    pub fn new(columns: Vec<String>, data: Vec<f64>) -> Result<Table, PiRnnError> {
        let n = columns.len();
        if n == 0 || !data.len().is_multiple_of(n) {
            return Err(PiRnnError::Data {
                reason: format!("{} values do not fill rows of {n} columns", data.len()),
            });
        }
        for (i, c) in columns.iter().enumerate() {
            if columns[..i].contains(c) {
                return Err(PiRnnError::Data { reason: format!("column `{c}` appears twice") });
            }
        }
        if let Some(i) = data.iter().position(|v| !v.is_finite()) {
            return Err(PiRnnError::Data {
                reason: format!("row {}: column `{}` is not finite", i / n + 1, columns[i % n]),
            });
        }
        Ok(Table { columns, data })
    }

    /// A table with missing values, marked NaN (a resampled history,
    /// `dhs_signals::history::Resampled`): as [`Table::new`], but NaN is allowed in every
    /// column except `time_s` (infinities are not). The rows a model may use are those
    /// without NaN in its signals (`crate::mask`).
    pub fn with_missing(columns: Vec<String>, data: Vec<f64>) -> Result<Table, PiRnnError> {
        let n = columns.len();
        let time = Signal::Time.to_string();
        let bad = data.iter().enumerate().position(|(i, v)| {
            v.is_infinite() || (v.is_nan() && columns.get(i % n.max(1)) == Some(&time))
        });
        if let Some(i) = bad {
            return Err(PiRnnError::Data {
                reason: format!("row {}: column `{}` is not finite", i / n + 1, columns[i % n]),
            });
        }
        // Table::new's checks on finite placeholders.
        let placeholders: Vec<f64> =
            data.iter().map(|v| if v.is_nan() { 0.0 } else { *v }).collect();
        Table::new(columns.clone(), placeholders)?;
        Ok(Table { columns, data })
    }

    /// Checks the physical ranges of the data CSV (`docs/formats.md` §4, as
    /// [`Table::from_csv_str`] does) on every value present; the error names the row and the
    /// column (for a resampled history, the resampled row).
    pub fn check_ranges(&self) -> Result<(), PiRnnError> {
        let n = self.columns.len();
        let ranges: Vec<ColumnRange> = self.columns.iter().map(|c| ColumnRange::of(c)).collect();
        for (i, v) in self.data.iter().enumerate().filter(|(_, v)| !v.is_nan()) {
            if let Some(expected) = ranges[i % n].check(*v) {
                return Err(PiRnnError::Csv {
                    row: i / n + 1,
                    column: Some(self.columns[i % n].clone()),
                    reason: format!("{v:?} is out of range: {expected}"),
                });
            }
        }
        Ok(())
    }

    /// Whether some value is missing (NaN; only a [`Table::with_missing`] has any).
    pub fn has_missing(&self) -> bool {
        self.data.iter().any(|v| v.is_nan())
    }

    /// Parses a numeric CSV text (a header, then one row per sample; fields trimmed). Errors
    /// name the data row (1-based below the header) and the column.
    pub fn from_csv_str(text: &str) -> Result<Table, PiRnnError> {
        let csv_err = |row, column: Option<&String>, reason: String| PiRnnError::Csv {
            row,
            column: column.cloned(),
            reason,
        };
        let mut reader =
            csv::ReaderBuilder::new().trim(csv::Trim::All).from_reader(text.as_bytes());
        let columns: Vec<String> = reader
            .headers()
            .map_err(|e| csv_err(0, None, e.to_string()))?
            .iter()
            .map(str::to_string)
            .collect();
        let ranges: Vec<ColumnRange> = columns.iter().map(|c| ColumnRange::of(c)).collect();
        let time_col = columns.iter().position(|c| *c == Signal::Time.to_string());
        let mut prev_time = None;
        let mut data = Vec::new();
        for (row, record) in reader.records().enumerate() {
            let row = row + 1;
            let record = record.map_err(|e| csv_err(row, None, e.to_string()))?;
            if record.len() != columns.len() {
                let reason = format!("{} fields, header has {}", record.len(), columns.len());
                return Err(csv_err(row, None, reason));
            }
            for (c, (field, name)) in record.iter().zip(&columns).enumerate() {
                match field.parse::<f64>() {
                    Ok(v) if v.is_finite() => {
                        if let Some(expected) = ranges[c].check(v) {
                            let reason = format!("{v:?} is out of range: {expected}");
                            return Err(csv_err(row, Some(name), reason));
                        }
                        if time_col == Some(c) {
                            if let Some(p) = prev_time
                                && v <= p
                            {
                                let reason = format!(
                                    "{v:?} is not larger than the previous row's {p:?} (time \
                                     must increase strictly)"
                                );
                                return Err(csv_err(row, Some(name), reason));
                            }
                            prev_time = Some(v);
                        }
                        data.push(v);
                    }
                    _ => {
                        let reason = format!("`{field}` is not a finite number");
                        return Err(csv_err(row, Some(name), reason));
                    }
                }
            }
        }
        if data.is_empty() {
            return Err(csv_err(1, None, "no data rows".into()));
        }
        Table::new(columns, data)
    }

    /// Takes the columns and the values (row-major) apart again, without copying.
    pub fn into_parts(self) -> (Vec<String>, Vec<f64>) {
        (self.columns, self.data)
    }

    /// The sample time τs from the `time_s` column: at least two rows, strictly increasing
    /// and uniformly spaced (to 1e-6 relative); anything else is an error naming the row.
    pub fn tau_s(&self) -> Result<f64, PiRnnError> {
        let time = Signal::Time.to_string();
        let t = self.signal(&time, 0..self.n_rows())?;
        if t.len() < 2 {
            return Err(PiRnnError::Data {
                reason: format!("{} row(s): the sample time needs at least 2", t.len()),
            });
        }
        let tau = t[1] - t[0];
        for (k, w) in t.windows(2).enumerate() {
            let dt = w[1] - w[0];
            if !(dt > 0.0 && (dt - tau).abs() <= 1e-6 * tau) {
                return Err(PiRnnError::Csv {
                    row: k + 2,
                    column: Some(time),
                    reason: format!(
                        "step {dt} s after the previous row, the first step is {tau} s \
                         (samples must be strictly increasing and uniformly spaced)"
                    ),
                });
            }
        }
        Ok(tau)
    }

    /// Column names.
    pub fn columns(&self) -> &[String] {
        &self.columns
    }

    /// Number of rows.
    pub fn n_rows(&self) -> usize {
        self.data.len() / self.columns.len()
    }

    /// Values of a named signal over `rows`: a column, or `Ptot_<id>` = the sum of every
    /// demand column `P_<j>`, j ≠ id (`remark:pci`; `P0` and `P_loss` are not demands).
    pub fn signal(&self, name: &str, rows: Range<usize>) -> Result<Vec<f64>, PiRnnError> {
        let n = self.columns.len();
        let col = |c: &str| {
            self.columns
                .iter()
                .position(|x| x == c)
                .ok_or_else(|| PiRnnError::MissingColumn { name: c.to_string() })
        };
        if let Ok(j) = col(name) {
            return Ok(rows.map(|r| self.data[r * n + j]).collect());
        }
        if let Some(Signal::Ptot(id)) = Signal::parse(name) {
            col(&Signal::P(id).to_string())?;
            let others: Vec<usize> = (0..n)
                .filter(|&j| Signal::demand_id(&self.columns[j]).is_some_and(|other| other != id))
                .collect();
            return Ok(rows.map(|r| others.iter().map(|&j| self.data[r * n + j]).sum()).collect());
        }
        Err(PiRnnError::MissingColumn { name: name.to_string() })
    }

    /// The named signals over `rows`, row-major `rows × names`.
    pub fn select(&self, names: &[String], rows: Range<usize>) -> Result<Vec<f64>, PiRnnError> {
        let t = rows.len();
        let cols: Vec<Vec<f64>> =
            names.iter().map(|n| self.signal(n, rows.clone())).collect::<Result<_, _>>()?;
        let mut out = vec![0.0; t * names.len()];
        for (j, c) in cols.iter().enumerate() {
            for (r, v) in c.iter().enumerate() {
                out[r * names.len() + j] = *v;
            }
        }
        Ok(out)
    }
}

/// Mean and population std of each named signal over `rows` (the training split), into
/// `file.signals`.
pub fn fill_signals(
    file: &mut ModelFile,
    names: &[String],
    table: &Table,
    rows: Range<usize>,
) -> Result<(), PiRnnError> {
    let mut data = table.select(names, rows)?;
    if table.has_missing() {
        // The statistics of the rows the model may use (every named signal present).
        let n = names.len().max(1);
        data =
            data.chunks(n).filter(|r| r.iter().all(|v| v.is_finite())).flatten().copied().collect();
        if data.is_empty() {
            return Err(PiRnnError::Data {
                reason: "the training block has no row without a missing value".into(),
            });
        }
    }
    let norm = Normalization::from_data(&data, names.len())?;
    file.set_signals(names, &norm)?;
    Ok(())
}

/// Model inputs and outputs over `rows`, normalised with `file`'s statistics, row-major.
pub fn normalised_io(
    file: &ModelFile,
    table: &Table,
    rows: Range<usize>,
) -> Result<(Vec<f64>, Vec<f64>), PiRnnError> {
    let mut u = table.select(&file.inputs, rows.clone())?;
    let mut y = table.select(&file.outputs, rows)?;
    file.normalization(&file.inputs)?.normalize_in_place(&mut u);
    file.normalization(&file.outputs)?.normalize_in_place(&mut y);
    Ok((u, y))
}

/// A metric as written to JSON: a number, or `null` for a non-finite value (read back as NaN).
fn metric<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// FIT and R² of one output, %.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OutputMetrics {
    /// FIT of this output alone (`eq:fit` with n_y = 1).
    #[serde(deserialize_with = "metric")]
    pub fit: f64,
    /// R² (`eq:r2`).
    #[serde(deserialize_with = "metric")]
    pub r2: f64,
}

/// The metrics JSON of `docs/formats.md` §6.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// FIT of all outputs stacked (normalised with the training statistics), %.
    #[serde(deserialize_with = "metric")]
    pub fit_mean: f64,
    /// Smallest per-output R², %.
    #[serde(deserialize_with = "metric")]
    pub r2_min: f64,
    /// Largest per-output R², %.
    #[serde(deserialize_with = "metric")]
    pub r2_max: f64,
    /// Per-output FIT and R².
    pub per_output: BTreeMap<String, OutputMetrics>,
    /// Data with gaps only: how much of the block the gaps left out (`crate::mask`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub masked: Option<crate::mask::MaskReport>,
}

/// The free run of `model` from a zero state over `u` (row-major `T × n_u`), after checking
/// that `u` and `y` fit the model and that more than `washout + 1` samples remain: the
/// predictions, `T × n_y`.
pub(crate) fn free_run<M: SequenceModel + ?Sized>(
    model: &M,
    u: &[f64],
    y: &[f64],
    washout: usize,
) -> Result<Vec<f64>, PiRnnError> {
    let d = model.dims();
    if !u.len().is_multiple_of(d.n_u) || y.len() != u.len() / d.n_u * d.n_y {
        return Err(PiRnnError::Data { reason: "inputs/outputs do not match the model".into() });
    }
    let t = u.len() / d.n_u;
    if t <= washout + 1 {
        return Err(PiRnnError::Data {
            reason: format!("{t} samples, need more than the washout {washout} + 1"),
        });
    }
    let mut pred = vec![0.0; y.len()];
    let mut x_final = vec![0.0; d.n_x];
    model.simulate(&vec![0.0; d.n_x], u, &mut pred, &mut x_final);
    Ok(pred)
}

/// Free run of a normalised model from a zero state over `u` (row-major `T × n_u`); the
/// metrics compare its outputs with `y` (normalised) after the first `washout` steps.
/// Returns the metrics and the predictions (normalised, `T × n_y`).
pub fn free_run_metrics<M: SequenceModel>(
    model: &M,
    names: &[String],
    u: &[f64],
    y: &[f64],
    washout: usize,
) -> Result<(Metrics, Vec<f64>), PiRnnError> {
    let d = model.dims();
    if names.len() != d.n_y {
        return Err(PiRnnError::Data { reason: "inputs/outputs do not match the model".into() });
    }
    let pred = free_run(model, u, y, washout)?;
    let metrics = metrics(names, &y[washout * d.n_y..], &pred[washout * d.n_y..])?;
    Ok((metrics, pred))
}

/// The metrics of the predictions `pt` against the targets `yt` (row-major, one column per
/// name), without a mask report.
pub(crate) fn metrics(names: &[String], yt: &[f64], pt: &[f64]) -> Result<Metrics, PiRnnError> {
    let n_y = names.len();
    let fit_mean = fit(yt, pt, n_y)?;
    let r2s = r2(yt, pt, n_y)?;
    let mut per_output = BTreeMap::new();
    for (j, name) in names.iter().enumerate() {
        let yj: Vec<f64> = yt.iter().skip(j).step_by(n_y).copied().collect();
        let pj: Vec<f64> = pt.iter().skip(j).step_by(n_y).copied().collect();
        per_output.insert(name.clone(), OutputMetrics { fit: fit(&yj, &pj, 1)?, r2: r2s[j] });
    }
    let r2_min = r2s.iter().copied().fold(f64::INFINITY, f64::min);
    let r2_max = r2s.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    Ok(Metrics { fit_mean, r2_min, r2_max, per_output, masked: None })
}

/// The physical range of a time-series column, from its name (`docs/formats.md` §4): water
/// temperatures (`T0s`, `T0r`, `Ts_<id>`, `Tc_<id>`) in [0, 200] °C, load demands (`P_<id>`)
/// in [0, 1e7] kW, `time_s` any finite value, every other column within ±1e12.
#[derive(Debug, Clone, Copy)]
enum ColumnRange {
    Water,
    Demand,
    Time,
    Other,
}

impl ColumnRange {
    fn of(name: &str) -> ColumnRange {
        let id_after = |prefix: &str| {
            name.strip_prefix(prefix)
                .is_some_and(|id| !id.is_empty() && id.bytes().all(|b| b.is_ascii_digit()))
        };
        if name == Signal::Time.to_string() {
            ColumnRange::Time
        } else if name == "T0s" || name == "T0r" || id_after("Ts_") || id_after("Tc_") {
            ColumnRange::Water
        } else if id_after("P_") {
            ColumnRange::Demand
        } else {
            ColumnRange::Other
        }
    }

    /// `None` if `v` is in range, else the range.
    fn check(self, v: f64) -> Option<&'static str> {
        match self {
            ColumnRange::Water if !(0.0..=200.0).contains(&v) => {
                Some("a water temperature must be in [0, 200] °C (liquid at 16 bar)")
            }
            ColumnRange::Demand if !(0.0..=1e7).contains(&v) => {
                Some("a load's demand must be in [0, 1e7] kW")
            }
            ColumnRange::Other if v.abs() > 1e12 => Some("values must be within ±1e12"),
            _ => None,
        }
    }
}
