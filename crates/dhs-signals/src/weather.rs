//! [`Weather`]: an hourly outdoor temperature series parsed and validated from the weather CSV
//! (`docs/formats.md` §14): a `time` column (ISO 8601, one fixed UTC offset, consecutive hours)
//! and a `T_out` column (°C). Every error names the data row and the column ([`WeatherError`]).
//!
//! The calendar helpers (days from the civil date, weekday) follow the proleptic Gregorian
//! calendar; a time stamp's local date and hour are those of its own offset.

use std::fmt;

/// Valid range of `T_out`, °C (the extremes measured on Earth lie within it).
pub const T_OUT_RANGE_C: (f64, f64) = (-60.0, 60.0);

/// The columns of the weather CSV, in any order; every other column is an error.
pub const WEATHER_COLUMNS: [&str; 2] = ["time", "T_out"];

/// An invalid weather CSV. `row` is the 1-based data row (the header is row 0, so the row is
/// the file's line number minus one).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum WeatherError {
    /// The header has a column that is not a weather column.
    #[error("column `{column}`: unknown column (a weather file has the columns `time`, `T_out`)")]
    UnknownColumn {
        /// The offending header name.
        column: String,
    },
    /// A required column is missing, or a column appears twice.
    #[error("column `{column}`: {reason}")]
    Header {
        /// The column.
        column: String,
        /// What is wrong.
        reason: String,
    },
    /// A row has a different number of fields than the header.
    #[error("row {row}: {found} fields, the header has {expected}")]
    FieldCount {
        /// The data row.
        row: usize,
        /// Fields in the row.
        found: usize,
        /// Fields in the header.
        expected: usize,
    },
    /// A `time` that is not an ISO 8601 hour, or whose UTC offset differs from the first row's.
    #[error("row {row}, column `time`: {value:?}: {reason}")]
    Time {
        /// The data row.
        row: usize,
        /// The field as written.
        value: String,
        /// What is wrong.
        reason: String,
    },
    /// A time at or before the previous row's.
    #[error("row {row}, column `time`: {value} is not after the previous row's {previous}")]
    NonMonotone {
        /// The data row.
        row: usize,
        /// This row's time.
        value: String,
        /// The previous row's time.
        previous: String,
    },
    /// A time more than one hour after the previous row's (missing hours).
    #[error("row {row}, column `time`: {value} follows {previous}: {missing} missing hour(s)")]
    Gap {
        /// The data row.
        row: usize,
        /// This row's time.
        value: String,
        /// The previous row's time.
        previous: String,
        /// Hours missing between the two rows.
        missing: i64,
    },
    /// A value that is not a finite number.
    #[error("row {row}, column `{column}`: {value:?} is not a finite number")]
    NotFinite {
        /// The data row.
        row: usize,
        /// The column.
        column: String,
        /// The field as written.
        value: String,
    },
    /// A finite value outside its valid range.
    #[error("row {row}, column `{column}`: {value} outside [{min}, {max}]")]
    OutOfRange {
        /// The data row.
        row: usize,
        /// The column.
        column: String,
        /// The value.
        value: f64,
        /// Lower end of the valid range.
        min: f64,
        /// Upper end of the valid range.
        max: f64,
    },
    /// No data rows.
    #[error("no data rows")]
    Empty,
}

/// A local date and hour (of the series' UTC offset).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct LocalHour {
    /// Year.
    pub year: i32,
    /// Month, 1–12.
    pub month: u32,
    /// Day of the month, 1–31.
    pub day: u32,
    /// Hour of the day, 0–23.
    pub hour: u32,
}

impl LocalHour {
    /// ISO weekday: Monday 1 … Sunday 7.
    pub fn weekday(&self) -> u32 {
        weekday(days_from_civil(self.year, self.month, self.day))
    }

    /// Day of the year, 0 for 1 January.
    pub fn day_of_year(&self) -> u32 {
        (days_from_civil(self.year, self.month, self.day) - days_from_civil(self.year, 1, 1)) as u32
    }
}

/// An hourly weather series: outdoor temperature of consecutive hours from a start time.
#[derive(Debug, Clone, PartialEq)]
pub struct Weather {
    /// Start of the first hour, seconds since 1970-01-01T00:00 UTC.
    start_utc_s: i64,
    /// The UTC offset of every time stamp, minutes (`None`: written without an offset, read as
    /// local time of offset 0).
    offset_min: Option<i32>,
    t_out_c: Vec<f64>,
}

impl Weather {
    /// Parses the weather CSV text (`docs/formats.md` §14). Fields are trimmed (so CRLF line
    /// ends read as LF); empty lines and a leading byte-order mark are skipped.
    pub fn from_csv_str(text: &str) -> Result<Weather, WeatherError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
        let Some((_, header)) = lines.next() else {
            return Err(WeatherError::Empty);
        };
        let header: Vec<&str> = header.split(',').map(str::trim).collect();
        for (i, h) in header.iter().enumerate() {
            if !WEATHER_COLUMNS.contains(h) {
                return Err(WeatherError::UnknownColumn { column: h.to_string() });
            }
            if header[..i].contains(h) {
                return Err(WeatherError::Header {
                    column: h.to_string(),
                    reason: "appears twice".into(),
                });
            }
        }
        let col = |name: &str| {
            header.iter().position(|h| *h == name).ok_or_else(|| WeatherError::Header {
                column: name.to_string(),
                reason: "missing".into(),
            })
        };
        let (c_time, c_t) = (col("time")?, col("T_out")?);
        let mut start = None;
        let mut offset = None;
        let mut prev: Option<(i64, String)> = None;
        let mut t_out = Vec::new();
        for (row, (_, line)) in lines.enumerate().map(|(r, l)| (r + 1, l)) {
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            if fields.len() != header.len() {
                return Err(WeatherError::FieldCount {
                    row,
                    found: fields.len(),
                    expected: header.len(),
                });
            }
            let stamp = fields[c_time];
            let time_err = |reason: &str| WeatherError::Time {
                row,
                value: stamp.to_string(),
                reason: reason.to_string(),
            };
            let (utc_s, off) = parse_time(stamp).map_err(|r| time_err(&r))?;
            match (start, prev.as_ref()) {
                (None, _) => {
                    start = Some(utc_s);
                    offset = Some(off);
                }
                (Some(_), Some((p, p_text))) => {
                    if Some(off) != offset {
                        return Err(time_err(
                            "its UTC offset differs from the first row's (one fixed offset: no \
                             daylight-saving switch)",
                        ));
                    }
                    if utc_s <= *p {
                        return Err(WeatherError::NonMonotone {
                            row,
                            value: stamp.to_string(),
                            previous: p_text.clone(),
                        });
                    }
                    if utc_s != p + 3600 {
                        if (utc_s - p) % 3600 != 0 {
                            return Err(time_err(
                                "not a whole number of hours after the previous row",
                            ));
                        }
                        return Err(WeatherError::Gap {
                            row,
                            value: stamp.to_string(),
                            previous: p_text.clone(),
                            missing: (utc_s - p) / 3600 - 1,
                        });
                    }
                }
                (Some(_), None) => unreachable!("prev is set with start"),
            }
            prev = Some((utc_s, stamp.to_string()));
            let v = fields[c_t];
            let t: f64 = v.parse().ok().filter(|t: &f64| t.is_finite()).ok_or_else(|| {
                WeatherError::NotFinite { row, column: "T_out".into(), value: v.to_string() }
            })?;
            let (lo, hi) = T_OUT_RANGE_C;
            if !(lo..=hi).contains(&t) {
                return Err(WeatherError::OutOfRange {
                    row,
                    column: "T_out".into(),
                    value: t,
                    min: lo,
                    max: hi,
                });
            }
            t_out.push(t);
        }
        let Some(start_utc_s) = start else {
            return Err(WeatherError::Empty);
        };
        Ok(Weather { start_utc_s, offset_min: offset.flatten(), t_out_c: t_out })
    }

    /// A series from its first hour's local time, UTC offset (minutes, `None` for a local
    /// time without offset) and temperatures (each within [`T_OUT_RANGE_C`]; not checked).
    pub fn from_parts(start: LocalHour, offset_min: Option<i32>, t_out_c: Vec<f64>) -> Weather {
        let local = days_from_civil(start.year, start.month, start.day) * 86400
            + i64::from(start.hour) * 3600;
        let start_utc_s = local - i64::from(offset_min.unwrap_or(0)) * 60;
        Weather { start_utc_s, offset_min, t_out_c }
    }

    /// Number of hours.
    pub fn len(&self) -> usize {
        self.t_out_c.len()
    }

    /// Never true for a parsed series.
    pub fn is_empty(&self) -> bool {
        self.t_out_c.is_empty()
    }

    /// Outdoor temperature of every hour, °C.
    pub fn t_out_c(&self) -> &[f64] {
        &self.t_out_c
    }

    /// The UTC offset of the time stamps, minutes (`None`: written without one).
    pub fn offset_min(&self) -> Option<i32> {
        self.offset_min
    }

    /// Local date and hour of hour `k` (also past the end).
    pub fn local_hour(&self, k: usize) -> LocalHour {
        let local =
            self.start_utc_s + i64::from(self.offset_min.unwrap_or(0)) * 60 + k as i64 * 3600;
        let (year, month, day) = civil_from_days(local.div_euclid(86400));
        LocalHour { year, month, day, hour: (local.rem_euclid(86400) / 3600) as u32 }
    }

    /// Hour `k`'s time stamp in the file's form (`YYYY-MM-DDTHH:MM` and the offset, if any).
    pub fn time_string(&self, k: usize) -> String {
        let h = self.local_hour(k);
        let mut s = format!("{:04}-{:02}-{:02}T{:02}:00", h.year, h.month, h.day, h.hour);
        if let Some(off) = self.offset_min {
            if off == 0 {
                s.push('Z');
            } else {
                let sign = if off < 0 { '-' } else { '+' };
                let a = off.abs();
                s.push_str(&format!("{sign}{:02}:{:02}", a / 60, a % 60));
            }
        }
        s
    }
}

impl fmt::Display for LocalHour {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:04}-{:02}-{:02}T{:02}:00", self.year, self.month, self.day, self.hour)
    }
}

/// Parses `YYYY-MM-DDTHH:MM[:SS][Z|±HH:MM]` (a space may replace the `T`; minutes and seconds
/// must be zero): the UTC seconds of the stamp and its offset in minutes (`None` if absent).
fn parse_time(s: &str) -> Result<(i64, Option<i32>), String> {
    const FORM: &str = "not an ISO 8601 hour `YYYY-MM-DDTHH:MM[:SS][Z|±HH:MM]`";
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
        if !t.bytes().all(|c| c.is_ascii_digit()) {
            return Err(FORM.into());
        }
        t.parse::<i64>().map_err(|_| FORM.into())
    };
    let (year, month, day, hour, minute) =
        (num(0..4)?, num(5..7)?, num(8..10)?, num(11..13)?, num(14..16)?);
    let mut rest = &s[16..];
    let mut second = 0;
    if let Some(r) = rest.strip_prefix(':') {
        second = num(17..19)?;
        rest = r.get(2..).ok_or(FORM)?;
    }
    let offset = match rest {
        "" => None,
        "Z" => Some(0),
        _ => {
            let rb = rest.as_bytes();
            if rb.len() != 6 || !(rb[0] == b'+' || rb[0] == b'-') || rb[3] != b':' {
                return Err(FORM.into());
            }
            let base = s.len() - 6;
            let (oh, om) = (num(base + 1..base + 3)?, num(base + 4..base + 6)?);
            if oh > 14 || om > 59 {
                return Err("UTC offset out of range".into());
            }
            let sign = if rb[0] == b'-' { -1 } else { 1 };
            Some(sign * (oh * 60 + om) as i32)
        }
    };
    if !(1..=12).contains(&month) {
        return Err(format!("month {month} out of range"));
    }
    let (y, m) = (year as i32, month as u32);
    if day < 1 || day > i64::from(days_in_month(y, m)) {
        return Err(format!("day {day} out of range for {year:04}-{month:02}"));
    }
    if hour > 23 {
        return Err(format!("hour {hour} out of range"));
    }
    if minute != 0 || second != 0 {
        return Err("not on the hour (minutes and seconds must be 00)".into());
    }
    let local = days_from_civil(y, m, day as u32) * 86400 + hour * 3600;
    Ok((local - i64::from(offset.unwrap_or(0)) * 60, offset))
}

/// Days in a month of the Gregorian calendar.
pub fn days_in_month(year: i32, month: u32) -> u32 {
    match month {
        1 | 3 | 5 | 7 | 8 | 10 | 12 => 31,
        4 | 6 | 9 | 11 => 30,
        _ if (year % 4 == 0 && year % 100 != 0) || year % 400 == 0 => 29,
        _ => 28,
    }
}

/// Days since 1970-01-01 of a civil date (H. Hinnant's algorithm).
pub fn days_from_civil(year: i32, month: u32, day: u32) -> i64 {
    let y = i64::from(year) - i64::from(month <= 2);
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let m = i64::from(month);
    let doy = (153 * (if m > 2 { m - 3 } else { m + 9 }) + 2) / 5 + i64::from(day) - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// The civil date of a day since 1970-01-01 (inverse of [`days_from_civil`]).
pub fn civil_from_days(z: i64) -> (i32, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let month = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let year = (yoe + era * 400 + i64::from(month <= 2)) as i32;
    (year, month, day)
}

/// ISO weekday (Monday 1 … Sunday 7) of a day since 1970-01-01 (a Thursday).
pub fn weekday(days: i64) -> u32 {
    ((days + 3).rem_euclid(7) + 1) as u32
}

#[cfg(test)]
mod tests;
