//! [`DayProfile`]: the control day, or several days (hourly price, per-load demand and optionally
//! the outdoor and ground temperatures) expanded to one value per sample, from the `day.csv`
//! text of a scenario or from vectors.

use crate::error::ControlError;

/// The control day (or days): price and per-load demand of every sample, and optionally the
/// outdoor and ground temperature of every sample. Samples past the end wrap to the start (a
/// horizon reaching beyond midnight of a one-day profile sees the same day again).
#[derive(Debug, Clone, PartialEq)]
pub struct DayProfile {
    price_eur_mwh: Vec<f64>,
    demand_kw: Vec<f64>,
    n_loads: usize,
    t_out_c: Option<Vec<f64>>,
    t_ground_c: Option<Vec<f64>>,
}

/// Valid range of the optional `T_out` column, °C (the weather format's range).
pub const T_OUT_RANGE_C: (f64, f64) = (-60.0, 60.0);
/// Valid range of the optional `T_ground` column, °C.
pub const T_GROUND_RANGE_C: (f64, f64) = (-30.0, 50.0);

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
        Ok(DayProfile { price_eur_mwh, demand_kw, n_loads, t_out_c: None, t_ground_c: None })
    }

    /// This profile with an outdoor temperature per sample (°C, one per sample, within
    /// [`T_OUT_RANGE_C`]).
    pub fn with_t_out(mut self, t_out_c: Vec<f64>) -> Result<DayProfile, ControlError> {
        check_temperature_series(&t_out_c, self.len(), "T_out", T_OUT_RANGE_C)?;
        self.t_out_c = Some(t_out_c);
        Ok(self)
    }

    /// This profile with a ground temperature per sample (°C, one per sample, within
    /// [`T_GROUND_RANGE_C`]).
    pub fn with_t_ground(mut self, t_ground_c: Vec<f64>) -> Result<DayProfile, ControlError> {
        check_temperature_series(&t_ground_c, self.len(), "T_ground", T_GROUND_RANGE_C)?;
        self.t_ground_c = Some(t_ground_c);
        Ok(self)
    }

    /// Parses `day.csv` (`hour, price_eur_mwh, demand_frac_<id>` for every load, optionally
    /// `T_out` and `T_ground` in °C; hours 0, 1, ... in order, as many as the profile has
    /// hours, e.g. 0 … 24·D − 1 for D days; a `demand_frac_` column of no load is an error) and
    /// scales the fractions by the design powers. `load_ids` and `design_kw` are in ascending id order; each hour is held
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
        let c_t_out = header.iter().position(|h| h == "T_out");
        let c_t_ground = header.iter().position(|h| h == "T_ground");
        let n = load_ids.len();
        let mut price = Vec::new();
        let mut demand = Vec::new();
        let mut t_out = Vec::new();
        let mut t_ground = Vec::new();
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
            let temperature = |c: Option<usize>, what: &str, (lo, hi): (f64, f64)| {
                c.map(|c| {
                    let v = num(c, what)?;
                    if !(lo..=hi).contains(&v) {
                        return Err(day_err(
                            Some(row),
                            format!("`{what}` = {v}: must be in [{lo}, {hi}] °C"),
                        ));
                    }
                    Ok(v)
                })
                .transpose()
            };
            let to = temperature(c_t_out, "T_out", T_OUT_RANGE_C)?;
            let tg = temperature(c_t_ground, "T_ground", T_GROUND_RANGE_C)?;
            for _ in 0..steps_per_hour {
                price.push(p);
                demand.extend_from_slice(&fr);
                t_out.extend(to);
                t_ground.extend(tg);
            }
        }
        if price.is_empty() {
            return Err(day_err(None, "no data rows"));
        }
        let mut profile = DayProfile::new(price, demand, n)?;
        if c_t_out.is_some() {
            profile = profile.with_t_out(t_out)?;
        }
        if c_t_ground.is_some() {
            profile = profile.with_t_ground(t_ground)?;
        }
        Ok(profile)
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

    /// Outdoor temperature of sample `k` (wrapping like [`DayProfile::price`]), °C; `None`
    /// when the profile has no `T_out`.
    pub fn t_out_c(&self, k: usize) -> Option<f64> {
        self.t_out_c.as_ref().map(|t| t[k % t.len()])
    }

    /// Ground temperature of sample `k` (wrapping), °C; `None` when the profile has no
    /// `T_ground`.
    pub fn t_ground_c(&self, k: usize) -> Option<f64> {
        self.t_ground_c.as_ref().map(|t| t[k % t.len()])
    }

    /// Whole days of `steps_per_day` samples in the profile; `None` when its length is not a
    /// positive multiple of `steps_per_day`.
    pub fn days(&self, steps_per_day: usize) -> Option<usize> {
        (steps_per_day > 0 && self.len().is_multiple_of(steps_per_day))
            .then(|| self.len() / steps_per_day)
    }

    /// Day `d` (0-based) of a profile of whole days of `steps_per_day` samples, as a profile
    /// of its own (with its temperatures, if any); `None` when there is no such day.
    pub fn day(&self, d: usize, steps_per_day: usize) -> Option<DayProfile> {
        if d >= self.days(steps_per_day)? {
            return None;
        }
        let r = d * steps_per_day..(d + 1) * steps_per_day;
        let n = self.n_loads;
        Some(DayProfile {
            price_eur_mwh: self.price_eur_mwh[r.clone()].to_vec(),
            demand_kw: self.demand_kw[r.start * n..r.end * n].to_vec(),
            n_loads: n,
            t_out_c: self.t_out_c.as_ref().map(|t| t[r.clone()].to_vec()),
            t_ground_c: self.t_ground_c.as_ref().map(|t| t[r.clone()].to_vec()),
        })
    }

    /// Mean price over the day, €/MWh.
    pub fn mean_price(&self) -> f64 {
        self.price_eur_mwh.iter().sum::<f64>() / self.len() as f64
    }
}

fn check_temperature_series(
    t: &[f64],
    n: usize,
    what: &str,
    (lo, hi): (f64, f64),
) -> Result<(), ControlError> {
    if t.len() != n {
        return Err(day_err(None, format!("{} `{what}` values for {n} samples", t.len())));
    }
    if let Some(k) = t.iter().position(|v| !(lo..=hi).contains(v)) {
        return Err(day_err(
            None,
            format!("`{what}` of sample {k} = {}: must be in [{lo}, {hi}] °C", t[k]),
        ));
    }
    Ok(())
}
