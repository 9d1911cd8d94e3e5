//! Historian data: a time-series CSV as a utility's historian exports it (`docs/formats.md`
//! §16, the operating history CSV), with ISO 8601 `time` stamps or `time_s` seconds, irregular sampling,
//! missing rows and empty cells, parsed from text ([`History::from_csv_str`]) and resampled
//! onto the uniform grid of a model's sample time τ ([`History::resample`]). No file I/O.
//!
//! **Which files are histories** ([`is_history`]): a header with a `time` column, or a file
//! with an empty cell, or a `time_s` column whose steps are not uniform (to 1e-6 of the first
//! step). Every other file is the regular data CSV of `docs/formats.md` §4 and is read as
//! before.
//!
//! **Time stamps.** `time` is ISO 8601, `YYYY-MM-DD[T| ]HH:MM[:SS[.fff]]` followed by `Z`,
//! `±HH:MM`, `±HHMM`, `±HH` or nothing; every stamp is converted to seconds since
//! 1970-01-01T00:00Z with its own offset (so a daylight-saving switch of the offset is
//! fine), and a stamp without an offset is read as UTC, which is why a file may not mix
//! stamps with and without one. `time_s` is seconds on any origin. Stamps must increase
//! strictly from row to row.
//!
//! **Resampling rule.** Bin k covers `[k τ, (k + 1) τ)` on the time axis (origin 1970-01-01Z
//! for `time`, 0 for `time_s`), from the bin of the first stamp to the bin of the last. A
//! column's value in a bin is the arithmetic mean of its non-empty samples whose stamps lie in
//! the bin; a bin with none is empty. A run of at most `max_gap_bins = floor(max_gap_s / τ)`
//! empty bins of a column with filled bins on both sides is filled by linear interpolation
//! between those two bins; a longer run, or one at the start or the end of the record, stays
//! missing (NaN in [`Resampled::values`]), and the consumer masks every window that contains a
//! missing value. The resampled `time_s` of bin k is its start, `k τ`. A regular file sampled
//! at τ on the grid resamples to itself (each bin holds one sample).
//!
//! Columns: `time` or `time_s` (exactly one), then signal names of [`crate::Signal`] (except
//! `time_s`) or the weather columns `T_out`, `T_ground`; any other name is
//! [`HistoryError::UnknownColumn`].

use crate::Signal;

/// Default longest gap filled by interpolation, s (three samples at τ = 300 s).
pub const DEFAULT_MAX_GAP_S: f64 = 900.0;

/// Columns that a history may carry beside the signals of [`Signal`] (°C).
pub const EXTRA_COLUMNS: [&str; 2] = ["T_out", "T_ground"];

/// An invalid history CSV or resampling request. `row` is the 1-based data row (the header
/// is row 0).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum HistoryError {
    /// The text has no header line.
    #[error("no header line")]
    Empty,
    /// A header name that is neither a time column, a signal nor a weather column.
    #[error(
        "column `{column}`: unknown column (a history has `time` or `time_s`, signal names \
         T0s, P_<id>, T0r, q0, P0, P_loss, Ts_<id>, Tc_<id>, qc_<id>, and T_out, T_ground)"
    )]
    UnknownColumn {
        /// The header name.
        column: String,
    },
    /// A column named twice, no time column, or both time columns.
    #[error("column `{column}`: {reason}")]
    Header {
        /// The column.
        column: String,
        /// What is wrong.
        reason: String,
    },
    /// A row with another number of fields than the header.
    #[error("row {row}: {found} fields, the header has {expected}")]
    FieldCount {
        /// The data row.
        row: usize,
        /// Fields in the row.
        found: usize,
        /// Fields in the header.
        expected: usize,
    },
    /// A time stamp that cannot be read.
    #[error("row {row}, column `{column}`: {value:?}: {reason}")]
    Time {
        /// The data row.
        row: usize,
        /// `time` or `time_s`.
        column: &'static str,
        /// The field as written.
        value: String,
        /// What is wrong.
        reason: String,
    },
    /// A time stamp at or before the previous row's.
    #[error(
        "row {row}, column `{column}`: {value} is not after the previous row's {previous} \
         (time stamps must increase strictly)"
    )]
    NonMonotone {
        /// The data row.
        row: usize,
        /// `time` or `time_s`.
        column: &'static str,
        /// This row's stamp as written.
        value: String,
        /// The previous row's stamp as written.
        previous: String,
    },
    /// A non-empty cell that is not a finite number.
    #[error(
        "row {row}, column `{column}`: {value:?} is not a finite number (leave it empty if missing)"
    )]
    Cell {
        /// The data row.
        row: usize,
        /// The column.
        column: String,
        /// The field as written.
        value: String,
    },
    /// A header without data rows.
    #[error("no data rows")]
    NoRows,
    /// A resampling parameter out of range.
    #[error("resampling: {reason}")]
    Resample {
        /// What is wrong.
        reason: String,
    },
}

/// Which column carries the time stamps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimeColumn {
    /// `time`: ISO 8601.
    Iso,
    /// `time_s`: seconds.
    Seconds,
}

impl TimeColumn {
    fn name(self) -> &'static str {
        match self {
            TimeColumn::Iso => "time",
            TimeColumn::Seconds => "time_s",
        }
    }
}

/// A parsed history: time stamps in seconds and the value columns, NaN for an empty cell.
#[derive(Debug, Clone, PartialEq)]
pub struct History {
    time_column: TimeColumn,
    columns: Vec<String>,
    time_s: Vec<f64>,
    /// Row-major `rows × columns`, NaN where the cell is empty.
    values: Vec<f64>,
}

/// What resampling did, counted over the value columns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ResampleReport {
    /// Data rows of the source.
    pub source_rows: usize,
    /// Bins of the resampled series (its rows).
    pub bins: usize,
    /// Cells (bin × column) without a sample.
    pub empty_cells: usize,
    /// Of those, cells filled by interpolation over a short gap.
    pub interpolated_cells: usize,
    /// Cells left missing (longer gaps, the ends of the record).
    pub missing_cells: usize,
    /// Bins with at least one missing cell.
    pub rows_with_missing: usize,
}

/// A history on the uniform grid: `time_s` (bin starts) first, then the value columns.
#[derive(Debug, Clone, PartialEq)]
pub struct Resampled {
    /// `time_s` then the history's value columns.
    pub columns: Vec<String>,
    /// Row-major `bins × columns`; NaN marks a missing value (never in `time_s`).
    pub values: Vec<f64>,
    /// The sample time τ, s.
    pub tau_s: f64,
    /// What resampling did.
    pub report: ResampleReport,
}

/// Whether `text` is to be read as a history (module doc): a `time` column, an empty cell,
/// or uneven `time_s` steps. Unreadable numbers do not make a history (the regular reader
/// reports them).
pub fn is_history(text: &str) -> bool {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let Some(header) = lines.next() else {
        return false;
    };
    let header: Vec<&str> = header.split(',').map(str::trim).collect();
    if header.contains(&TimeColumn::Iso.name()) {
        return true;
    }
    let time_col = header.iter().position(|h| *h == TimeColumn::Seconds.name());
    let (mut prev, mut step): (Option<f64>, Option<f64>) = (None, None);
    for line in lines {
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.iter().any(|f| f.is_empty()) {
            return true;
        }
        let Some(c) = time_col else { continue };
        let Some(t) = fields.get(c).and_then(|f| f.parse::<f64>().ok()) else { continue };
        if let Some(p) = prev {
            let dt = t - p;
            match step {
                None => step = Some(dt),
                Some(s) => {
                    if dt > 0.0 && s > 0.0 && (dt - s).abs() > 1e-6 * s {
                        return true;
                    }
                }
            }
        }
        prev = Some(t);
    }
    false
}

impl History {
    /// Parses the history CSV text (module doc). Fields are trimmed; empty lines and a
    /// leading byte-order mark are skipped; an empty field is a missing sample.
    pub fn from_csv_str(text: &str) -> Result<History, HistoryError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut lines = text.lines().filter(|l| !l.trim().is_empty());
        let Some(header) = lines.next() else {
            return Err(HistoryError::Empty);
        };
        let header: Vec<&str> = header.split(',').map(str::trim).collect();
        let header_err = |column: &str, reason: &str| HistoryError::Header {
            column: column.to_string(),
            reason: reason.to_string(),
        };
        let mut time = None;
        for (i, h) in header.iter().enumerate() {
            if header[..i].contains(h) {
                return Err(header_err(h, "appears twice"));
            }
            let kind = match *h {
                "time" => Some(TimeColumn::Iso),
                "time_s" => Some(TimeColumn::Seconds),
                _ => None,
            };
            if let Some(k) = kind {
                if time.is_some() {
                    return Err(header_err(h, "a history has one time column, `time` or `time_s`"));
                }
                time = Some((i, k));
                continue;
            }
            let known = Signal::parse(h).is_some() || EXTRA_COLUMNS.contains(h);
            if !known {
                return Err(HistoryError::UnknownColumn { column: h.to_string() });
            }
        }
        let Some((c_time, time_column)) = time else {
            return Err(header_err(
                "time",
                "missing: a history needs `time` (ISO 8601) or `time_s` (s)",
            ));
        };
        let tname = time_column.name();
        let columns: Vec<String> = header
            .iter()
            .enumerate()
            .filter(|&(i, _)| i != c_time)
            .map(|(_, h)| h.to_string())
            .collect();
        let mut time_s = Vec::new();
        let mut values = Vec::new();
        let mut prev: Option<(f64, String)> = None;
        let mut with_offset = None;
        for (row, line) in lines.enumerate().map(|(r, l)| (r + 1, l)) {
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            if fields.len() != header.len() {
                return Err(HistoryError::FieldCount {
                    row,
                    found: fields.len(),
                    expected: header.len(),
                });
            }
            let stamp = fields[c_time];
            let time_err = |reason: String| HistoryError::Time {
                row,
                column: tname,
                value: stamp.to_string(),
                reason,
            };
            let t = match time_column {
                TimeColumn::Iso => {
                    let (t, off) = parse_iso_time(stamp).map_err(time_err)?;
                    match with_offset {
                        None => with_offset = Some(off.is_some()),
                        Some(w) if w != off.is_some() => {
                            return Err(time_err(
                                "stamps with and without a UTC offset are mixed (one without is \
                                 read as UTC)"
                                    .into(),
                            ));
                        }
                        Some(_) => {}
                    }
                    t
                }
                TimeColumn::Seconds => match stamp.parse::<f64>() {
                    Ok(t) if t.is_finite() => t,
                    _ => return Err(time_err("not a finite number of seconds".into())),
                },
            };
            if let Some((p, p_text)) = &prev
                && t <= *p
            {
                return Err(HistoryError::NonMonotone {
                    row,
                    column: tname,
                    value: stamp.to_string(),
                    previous: p_text.clone(),
                });
            }
            prev = Some((t, stamp.to_string()));
            time_s.push(t);
            for (i, f) in fields.iter().enumerate() {
                if i == c_time {
                    continue;
                }
                if f.is_empty() {
                    values.push(f64::NAN);
                    continue;
                }
                match f.parse::<f64>() {
                    Ok(v) if v.is_finite() => values.push(v),
                    _ => {
                        return Err(HistoryError::Cell {
                            row,
                            column: header[i].to_string(),
                            value: f.to_string(),
                        });
                    }
                }
            }
        }
        if time_s.is_empty() {
            return Err(HistoryError::NoRows);
        }
        Ok(History { time_column, columns, time_s, values })
    }

    /// The time column the file used.
    pub fn time_column(&self) -> TimeColumn {
        self.time_column
    }

    /// The value columns (without the time column), in file order.
    pub fn columns(&self) -> &[String] {
        &self.columns
    }

    /// The time stamps, s (since 1970-01-01T00:00Z for `time`).
    pub fn time_s(&self) -> &[f64] {
        &self.time_s
    }

    /// The values, row-major `rows × columns`, NaN for an empty cell.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// Number of data rows.
    pub fn n_rows(&self) -> usize {
        self.time_s.len()
    }

    /// Resamples onto the grid of `tau_s` by the rule of the module doc, interpolating
    /// gaps of at most `max_gap_s` seconds (`floor(max_gap_s / tau_s)` bins; 0 interpolates
    /// nothing).
    pub fn resample(&self, tau_s: f64, max_gap_s: f64) -> Result<Resampled, HistoryError> {
        if !(tau_s > 0.0 && tau_s.is_finite()) {
            return Err(HistoryError::Resample {
                reason: format!("sample time {tau_s} s must be positive and finite"),
            });
        }
        if !(max_gap_s >= 0.0 && max_gap_s.is_finite()) {
            return Err(HistoryError::Resample {
                reason: format!("longest interpolated gap {max_gap_s} s must be finite and >= 0"),
            });
        }
        let bin_of = |t: f64| (t / tau_s).floor();
        let (k0, k1) = (bin_of(self.time_s[0]), bin_of(self.time_s[self.n_rows() - 1]));
        let n_bins = (k1 - k0) as usize + 1;
        const MAX_BINS: usize = 10_000_000;
        if n_bins > MAX_BINS {
            return Err(HistoryError::Resample {
                reason: format!(
                    "{n_bins} samples of {tau_s} s between the first and the last stamp, above \
                     the limit {MAX_BINS}"
                ),
            });
        }
        let n_c = self.columns.len();
        let mut sum = vec![0.0; n_bins * n_c];
        let mut count = vec![0u32; n_bins * n_c];
        for (r, &t) in self.time_s.iter().enumerate() {
            let b = ((bin_of(t) - k0) as usize).min(n_bins - 1);
            for c in 0..n_c {
                let v = self.values[r * n_c + c];
                if !v.is_nan() {
                    sum[b * n_c + c] += v;
                    count[b * n_c + c] += 1;
                }
            }
        }
        let mut binned: Vec<f64> = sum
            .iter()
            .zip(&count)
            .map(|(&s, &n)| if n == 0 { f64::NAN } else { s / f64::from(n) })
            .collect();
        let max_gap_bins = (max_gap_s / tau_s).floor() as usize;
        let mut report =
            ResampleReport { source_rows: self.n_rows(), bins: n_bins, ..Default::default() };
        for c in 0..n_c {
            let mut b = 0;
            while b < n_bins {
                if !binned[b * n_c + c].is_nan() {
                    b += 1;
                    continue;
                }
                let start = b;
                while b < n_bins && binned[b * n_c + c].is_nan() {
                    b += 1;
                }
                let len = b - start;
                report.empty_cells += len;
                if start > 0 && b < n_bins && len <= max_gap_bins {
                    let (lo, hi) = (binned[(start - 1) * n_c + c], binned[b * n_c + c]);
                    for (i, k) in (start..b).enumerate() {
                        let w = (i + 1) as f64 / (len + 1) as f64;
                        binned[k * n_c + c] = lo + w * (hi - lo);
                    }
                    report.interpolated_cells += len;
                } else {
                    report.missing_cells += len;
                }
            }
        }
        let mut columns = vec![Signal::Time.to_string()];
        columns.extend(self.columns.iter().cloned());
        let mut values = Vec::with_capacity(n_bins * (n_c + 1));
        for b in 0..n_bins {
            let row = &binned[b * n_c..(b + 1) * n_c];
            if row.iter().any(|v| v.is_nan()) {
                report.rows_with_missing += 1;
            }
            values.push((k0 + b as f64) * tau_s);
            values.extend_from_slice(row);
        }
        Ok(Resampled { columns, values, tau_s, report })
    }
}

/// Parses an ISO 8601 date and time (module doc): seconds since 1970-01-01T00:00Z and the
/// UTC offset in minutes (`None` when the stamp has none; read as UTC).
pub fn parse_iso_time(s: &str) -> Result<(f64, Option<i32>), String> {
    const FORM: &str = "not an ISO 8601 time `YYYY-MM-DDTHH:MM[:SS[.fff]][Z|±HH:MM]`";
    let b = s.as_bytes();
    if b.len() < 16
        || b[4] != b'-'
        || b[7] != b'-'
        || !(b[10] == b'T' || b[10] == b' ')
        || b[13] != b':'
    {
        return Err(FORM.into());
    }
    let num = |r: std::ops::Range<usize>| -> Result<i64, String> {
        let t = s.get(r).ok_or(FORM)?;
        if t.is_empty() || !t.bytes().all(|c| c.is_ascii_digit()) {
            return Err(FORM.into());
        }
        t.parse::<i64>().map_err(|_| FORM.into())
    };
    let (year, month, day, hour, minute) =
        (num(0..4)?, num(5..7)?, num(8..10)?, num(11..13)?, num(14..16)?);
    let mut pos = 16;
    let mut second = 0.0;
    if b.get(pos) == Some(&b':') {
        let whole = num(pos + 1..pos + 3)?;
        pos += 3;
        let mut frac = 0.0;
        if matches!(b.get(pos), Some(b'.') | Some(b',')) {
            let digits = b[pos + 1..].iter().take_while(|c| c.is_ascii_digit()).count();
            if digits == 0 {
                return Err(FORM.into());
            }
            let text = format!("0.{}", &s[pos + 1..pos + 1 + digits]);
            frac = text.parse::<f64>().map_err(|_| FORM.to_string())?;
            pos += 1 + digits;
        }
        second = whole as f64 + frac;
    }
    let rest = &s[pos..];
    let offset = match rest {
        "" => None,
        "Z" | "z" => Some(0),
        _ => {
            let sign = match rest.as_bytes()[0] {
                b'+' => 1,
                b'-' => -1,
                _ => return Err(FORM.into()),
            };
            let o = pos + 1;
            let (oh, om) = match rest.len() {
                3 => (num(o..o + 2)?, 0),
                5 => (num(o..o + 2)?, num(o + 2..o + 4)?),
                6 if rest.as_bytes()[3] == b':' => (num(o..o + 2)?, num(o + 3..o + 5)?),
                _ => return Err(FORM.into()),
            };
            if oh > 14 || om > 59 {
                return Err("UTC offset out of range".into());
            }
            Some(sign * (oh * 60 + om) as i32)
        }
    };
    if !(1..=12).contains(&month) {
        return Err(format!("month {month} out of range"));
    }
    let (y, m) = (year as i32, month as u32);
    if day < 1 || day > i64::from(crate::weather::days_in_month(y, m)) {
        return Err(format!("day {day} out of range for {year:04}-{month:02}"));
    }
    if hour > 23 || minute > 59 || second >= 60.0 {
        return Err(format!("time of day {hour:02}:{minute:02} out of range"));
    }
    let local =
        crate::weather::days_from_civil(y, m, day as u32) * 86400 + hour * 3600 + minute * 60;
    let utc = local - i64::from(offset.unwrap_or(0)) * 60;
    Ok((utc as f64 + second, offset))
}

/// Formats seconds since 1970-01-01T00:00Z as ISO 8601 in the offset `offset_min`
/// (`YYYY-MM-DDTHH:MM:SS±HH:MM`, `Z` for offset 0), whole seconds.
pub fn format_iso_time(utc_s: i64, offset_min: i32) -> String {
    let local = utc_s + i64::from(offset_min) * 60;
    let (y, m, d) = crate::weather::civil_from_days(local.div_euclid(86400));
    let sod = local.rem_euclid(86400);
    let mut s =
        format!("{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}", sod / 3600, (sod % 3600) / 60, sod % 60);
    if offset_min == 0 {
        s.push('Z');
    } else {
        let sign = if offset_min < 0 { '-' } else { '+' };
        let a = offset_min.abs();
        s.push_str(&format!("{sign}{:02}:{:02}", a / 60, a % 60));
    }
    s
}

#[cfg(test)]
mod tests;
