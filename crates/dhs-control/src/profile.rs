//! [`DayProfile`]: the control day (hourly price and per-load demand) expanded to one value per
//! sample, from the `day.csv` text of a scenario or from vectors.

use crate::error::ControlError;

/// The control day: price and per-load demand of every sample. Samples past the end wrap to
/// the day's start (a horizon reaching beyond midnight sees the same day again).
#[derive(Debug, Clone, PartialEq)]
pub struct DayProfile {
    price_eur_mwh: Vec<f64>,
    demand_kw: Vec<f64>,
    n_loads: usize,
}

fn day_err(row: Option<usize>, reason: impl Into<String>) -> ControlError {
    ControlError::Day { row, reason: reason.into() }
}

impl DayProfile {
    /// A profile from per-sample prices (€/MWh) and demands (kW, row-major samples × loads,
    /// loads in ascending id). Values must be finite, demands non-negative.
    pub fn new(
        price_eur_mwh: Vec<f64>,
        demand_kw: Vec<f64>,
        n_loads: usize,
    ) -> Result<DayProfile, ControlError> {
        let n = price_eur_mwh.len();
        if n == 0 || n_loads == 0 {
            return Err(day_err(None, "a day needs at least one sample and one load"));
        }
        if demand_kw.len() != n * n_loads {
            return Err(day_err(
                None,
                format!("{} demands for {n} samples of {n_loads} loads", demand_kw.len()),
            ));
        }
        if let Some(k) = price_eur_mwh.iter().position(|p| !p.is_finite()) {
            return Err(day_err(None, format!("price of sample {k} is not finite")));
        }
        if let Some(i) = demand_kw.iter().position(|p| !(p.is_finite() && *p >= 0.0)) {
            return Err(day_err(
                None,
                format!(
                    "demand of sample {}, load {} is negative or not finite",
                    i / n_loads,
                    i % n_loads
                ),
            ));
        }
        Ok(DayProfile { price_eur_mwh, demand_kw, n_loads })
    }

    /// Parses `day.csv` (`hour, price_eur_mwh, demand_frac_<id>` for every load; hours
    /// 0, 1, ... in order; other columns are errors) and scales the fractions by the design
    /// powers. `load_ids` and `design_kw` are in ascending id order; each hour is held
    /// `steps_per_hour` samples. Errors name the column or the data row (1-based).
    pub fn from_csv_str(
        text: &str,
        load_ids: &[u32],
        design_kw: &[f64],
        steps_per_hour: usize,
    ) -> Result<DayProfile, ControlError> {
        if load_ids.len() != design_kw.len() {
            return Err(day_err(None, "one design power per load"));
        }
        let mut reader =
            csv::ReaderBuilder::new().trim(csv::Trim::All).from_reader(text.as_bytes());
        let header: Vec<String> = reader
            .headers()
            .map_err(|e| day_err(None, format!("header: {e}")))?
            .iter()
            .map(str::to_string)
            .collect();
        let col = |name: &str| -> Result<usize, ControlError> {
            header
                .iter()
                .position(|h| h == name)
                .ok_or_else(|| day_err(None, format!("missing column `{name}`")))
        };
        let c_hour = col("hour")?;
        let c_price = col("price_eur_mwh")?;
        let c_load: Vec<usize> = load_ids
            .iter()
            .map(|id| col(&format!("demand_frac_{id}")))
            .collect::<Result<_, _>>()?;
        for h in &header {
            if let Some(id) = h.strip_prefix("demand_frac_")
                && !load_ids.iter().any(|l| l.to_string() == id)
            {
                return Err(day_err(None, format!("column `{h}`: not a load of the network")));
            }
        }
        let n = load_ids.len();
        let mut price = Vec::new();
        let mut demand = Vec::new();
        for (r, rec) in reader.records().enumerate() {
            let row = r + 1;
            let rec = rec.map_err(|e| day_err(Some(row), e.to_string()))?;
            let num = |c: usize, what: &str| -> Result<f64, ControlError> {
                let s =
                    rec.get(c).ok_or_else(|| day_err(Some(row), format!("missing `{what}`")))?;
                let v: f64 = s
                    .parse()
                    .map_err(|_| day_err(Some(row), format!("`{what}` = {s:?} is not a number")))?;
                if !v.is_finite() {
                    return Err(day_err(Some(row), format!("`{what}` is not finite")));
                }
                Ok(v)
            };
            let hour = num(c_hour, "hour")?;
            if hour != r as f64 {
                return Err(day_err(
                    Some(row),
                    format!("`hour` = {hour}, expected {r} (consecutive hours from 0)"),
                ));
            }
            let p = num(c_price, "price_eur_mwh")?;
            if p.abs() > 1e5 {
                return Err(day_err(
                    Some(row),
                    format!("`price_eur_mwh` = {p}: must be within ±1e5 EUR/MWh"),
                ));
            }
            let mut fr = Vec::with_capacity(n);
            for (i, &c) in c_load.iter().enumerate() {
                let name = format!("demand_frac_{}", load_ids[i]);
                let f = num(c, &name)?;
                if !(0.0..=10.0).contains(&f) {
                    return Err(day_err(
                        Some(row),
                        format!("`{name}` = {f}: must be in [0, 10] (times the design power)"),
                    ));
                }
                fr.push(f * design_kw[i]);
            }
            for _ in 0..steps_per_hour {
                price.push(p);
                demand.extend_from_slice(&fr);
            }
        }
        if price.is_empty() {
            return Err(day_err(None, "no data rows"));
        }
        DayProfile::new(price, demand, n)
    }

    /// [`DayProfile::from_csv_str`] for the loads of `network` (ids and design powers in
    /// ascending id).
    pub fn from_csv_for_network(
        text: &str,
        network: &dhs_graph::Network,
        steps_per_hour: usize,
    ) -> Result<DayProfile, ControlError> {
        let load_ids: Vec<u32> = network.load_ids().iter().map(|id| id.0).collect();
        let design: Vec<f64> = network.loads().map(|(_, s)| s.design_power_kw).collect();
        DayProfile::from_csv_str(text, &load_ids, &design, steps_per_hour)
    }

    /// Samples in the day.
    pub fn len(&self) -> usize {
        self.price_eur_mwh.len()
    }

    /// Never true: a profile has at least one sample.
    pub fn is_empty(&self) -> bool {
        self.price_eur_mwh.is_empty()
    }

    /// Number of loads.
    pub fn n_loads(&self) -> usize {
        self.n_loads
    }

    /// Price of sample `k` (wrapping around the day), €/MWh.
    pub fn price(&self, k: usize) -> f64 {
        self.price_eur_mwh[k % self.len()]
    }

    /// Demands of sample `k` (wrapping), kW, ascending load id.
    pub fn demand(&self, k: usize) -> &[f64] {
        let k = k % self.len();
        &self.demand_kw[k * self.n_loads..(k + 1) * self.n_loads]
    }

    /// Mean price over the day, €/MWh.
    pub fn mean_price(&self) -> f64 {
        self.price_eur_mwh.iter().sum::<f64>() / self.len() as f64
    }
}
