//! Files shared by `simulate` and `generate-data`: the network TOML, the input CSV of
//! `docs/formats.md` §4 (validated row by row), the output CSV and atomic writes.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, bail};
use dhs_graph::Network;
use dhs_sim::{Dataset, OutputSelection, input_columns};

pub(crate) use crate::fsutil::write_atomic;

/// `--outputs` of `simulate` and `generate-data`: which output columns are written
/// (`docs/formats.md` §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub(crate) enum OutputsArg {
    /// The input columns, `T0r, q0, P0, P_loss` and `Ts_<id>, Tc_<id>, qc_<id>` per load.
    #[default]
    Standard,
    /// The standard columns, then pump head, per-load pressures and delivered and unmet
    /// heat, per-pipe heat loss and junction temperatures.
    Full,
}

impl OutputsArg {
    /// The simulator's selection.
    pub(crate) fn selection(self) -> OutputSelection {
        match self {
            OutputsArg::Standard => OutputSelection::Standard,
            OutputsArg::Full => OutputSelection::Full,
        }
    }
}

/// Total unmet heat of a data set and its worst load: `"<total> kWh unmet (worst: load <id>,
/// <kWh> kWh)"`, or `"no unmet heat"`.
pub(crate) fn unmet_summary(network: &Network, ds: &Dataset) -> String {
    let worst = network
        .load_ids()
        .into_iter()
        .zip(ds.unmet_kwh_by_load.iter().copied())
        .max_by(|a, b| a.1.total_cmp(&b.1));
    match worst {
        Some((id, kwh)) if ds.unmet_kwh > 0.0 && kwh > 0.0 => {
            format!("{:.3} kWh unmet (worst: load {id}, {kwh:.3} kWh)", ds.unmet_kwh)
        }
        _ => "no unmet heat".to_string(),
    }
}

/// Reads and validates a network description.
pub fn read_network(path: &Path) -> anyhow::Result<Network> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    Network::from_toml_str(&text)
        .map_err(|e| anyhow::anyhow!("{}: {}", path.display(), one_line(&e.to_string())))
}

/// A multi-line parser message (TOML errors draw the offending line) as one line.
pub(crate) fn one_line(message: &str) -> String {
    message
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.chars().all(|c| matches!(c, '|' | '^' | ' ')))
        .filter(|l| !l.contains(" | ") && !l.starts_with('|'))
        .collect::<Vec<_>>()
        .join(": ")
}

/// Parses a TOML config; the error is one line with the file, line and column.
pub fn parse_toml<T: serde::de::DeserializeOwned>(path: &Path, text: &str) -> anyhow::Result<T> {
    toml::from_str(text).map_err(|e: toml::de::Error| {
        let at = e.span().map_or(String::new(), |span| {
            let line = text[..span.start].matches('\n').count() + 1;
            format!(" (line {line})")
        });
        anyhow::anyhow!("{}{at}: {}", path.display(), one_line(e.message()))
    })
}

/// The inputs of a plant simulation: times, supply temperatures, demands (row-major by load).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct InputTable {
    pub(crate) times_s: Vec<f64>,
    pub(crate) t0s_c: Vec<f64>,
    pub(crate) demand_kw: Vec<f64>,
}

/// Parses an input CSV (`time_s, T0s, P_<id>` for every load, any column order). Errors name
/// the column or the data row (1-based, as counted below the header).
pub(crate) fn parse_inputs(text: &str, network: &Network) -> anyhow::Result<InputTable> {
    let expected = input_columns(network);
    let mut reader = csv::ReaderBuilder::new().trim(csv::Trim::All).from_reader(text.as_bytes());
    let header: Vec<String> =
        reader.headers().context("header")?.iter().map(str::to_string).collect();
    let mut position = vec![usize::MAX; expected.len()];
    for (col, name) in header.iter().enumerate() {
        match expected.iter().position(|e| e == name) {
            Some(k) if position[k] != usize::MAX => bail!("column `{name}` appears twice"),
            Some(k) => position[k] = col,
            None if dhs_signals::Signal::demand_id(name).is_some() => {
                bail!(
                    "column `{name}`: unknown load (the network's loads are {})",
                    expected[2..].join(", ")
                )
            }
            None => bail!("unknown column `{name}` (expected {})", expected.join(", ")),
        }
    }
    for (k, name) in expected.iter().enumerate() {
        if position[k] == usize::MAX {
            bail!("missing column `{name}`");
        }
    }
    let n_loads = expected.len() - 2;
    let capacity_kw = network.demand_limits_kw();
    let mut table = InputTable { times_s: Vec::new(), t0s_c: Vec::new(), demand_kw: Vec::new() };
    for (row, record) in reader.records().enumerate() {
        let row = row + 1;
        let record = record.with_context(|| format!("row {row}"))?;
        let mut values = vec![0.0; expected.len()];
        for (k, name) in expected.iter().enumerate() {
            let field = record.get(position[k]).unwrap_or("");
            let v: f64 = field.parse().map_err(|_| {
                anyhow::anyhow!("row {row}: column `{name}`: `{field}` is not a number")
            })?;
            if !v.is_finite() {
                bail!("row {row}: column `{name}`: value {v} is not finite");
            }
            if k >= 2 && v < 0.0 {
                bail!("row {row}: column `{name}`: negative demand {v} kW");
            }
            if k >= 2 && v > capacity_kw[k - 2] {
                bail!(
                    "row {row}: column `{name}`: demand {v:?} kW is more than the load's widest pipe \
                     carries ({:.0} kW at 10 m/s and 200 K cooling)",
                    capacity_kw[k - 2]
                );
            }
            if k == 1 && !dhs_graph::limits::is_water_temperature(v) {
                bail!(
                    "row {row}: column `{name}`: {v:?} °C is not a water temperature (must be in \
                     [0, 200] °C, liquid at 16 bar)"
                );
            }
            values[k] = v;
        }
        if let Some(&prev) = table.times_s.last()
            && values[0] <= prev
        {
            bail!(
                "row {row}: column `time_s`: {} is not larger than the previous row's {prev}",
                values[0]
            );
        }
        table.times_s.push(values[0]);
        table.t0s_c.push(values[1]);
        table.demand_kw.extend_from_slice(&values[2..2 + n_loads]);
    }
    if table.times_s.is_empty() {
        bail!("no data rows");
    }
    Ok(table)
}

/// The CSV text of a data set: `time_s` with its shortest exact representation, every other
/// value with 4 decimals (0.1 mK, 0.1 W, 0.1 g/s). Deterministic.
pub fn format_dataset(ds: &Dataset) -> String {
    let n = ds.columns.len();
    let mut out = String::with_capacity(ds.n_rows() * n * 10 + 256);
    out.push_str(&ds.columns.join(","));
    out.push('\n');
    for k in 0..ds.n_rows() {
        let row = ds.row(k);
        let _ = write!(out, "{}", row[0]);
        for v in &row[1..] {
            // Avoid "-0.0000" for tiny negative values.
            let v = if v.abs() < 5e-5 { 0.0 } else { *v };
            out.push(',');
            push_fixed4(&mut out, v);
        }
        out.push('\n');
    }
    out
}

/// Appends `v` as `format!("{v:.4}")` does, byte for byte, without its general algorithm.
///
/// A finite f64 is m · 2^e exactly (m < 2^53), so v · 10⁴ = m · 10⁴ · 2^e with m · 10⁴ below
/// 2^67: a u128 holds it, and a shift by −e with the remainder compared against half rounds it
/// exactly, ties to even, as `core::fmt` rounds the exact decimal expansion. Values of
/// magnitude 2^49 or more, and non-finite ones, go through `format!`.
pub(crate) fn push_fixed4(out: &mut String, v: f64) {
    const SCALE: u128 = 10_000;
    if !v.is_finite() || v.abs() >= (1u64 << 49) as f64 {
        let _ = write!(out, "{v:.4}");
        return;
    }
    let bits = v.to_bits();
    let biased = ((bits >> 52) & 0x7ff) as i32;
    let frac = bits & ((1u64 << 52) - 1);
    // v = m · 2^e; subnormals have no implicit bit and the exponent of the smallest normal.
    let (m, e) = if biased == 0 { (frac, -1074) } else { (frac | (1u64 << 52), biased - 1075) };
    let prod = u128::from(m) * SCALE;
    let n: u128 = if e >= 0 {
        prod << e
    } else {
        let s = (-e) as u32;
        if s >= 127 {
            0 // prod < 2^67, so v · 10⁴ < 2^-60: rounds to zero
        } else {
            let q = prod >> s;
            let r = prod - (q << s);
            let half = 1u128 << (s - 1);
            if r > half || (r == half && q & 1 == 1) { q + 1 } else { q }
        }
    };
    if v.is_sign_negative() {
        out.push('-');
    }
    let (int, dec) = ((n / SCALE) as u64, (n % SCALE) as u32);
    let _ = write!(out, "{int}.{dec:04}");
}

/// Refuses a data set with a value that is not finite; the error names `out`, the row and
/// the column.
pub(crate) fn check_dataset_finite(ds: &Dataset, out: &Path) -> anyhow::Result<()> {
    let n = ds.columns.len().max(1);
    crate::fsutil::check_finite(
        |k| format!("{}: row {}, column `{}`", out.display(), k / n + 1, ds.columns[k % n]),
        &ds.values,
    )
}

/// Mean, standard deviation (population), minimum and maximum of every column.
pub fn column_stats(ds: &Dataset) -> Vec<(String, [f64; 4])> {
    ds.columns
        .iter()
        .enumerate()
        .map(|(c, name)| {
            let n = ds.n_rows().max(1) as f64;
            let mean = ds.column(c).sum::<f64>() / n;
            let var = ds.column(c).map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
            let min = ds.column(c).fold(f64::INFINITY, f64::min);
            let max = ds.column(c).fold(f64::NEG_INFINITY, f64::max);
            (name.clone(), [mean, var.sqrt(), min, max])
        })
        .collect()
}

#[cfg(test)]
mod tests;
