//! The scenario TOML of `cargo xtask control` (`configs/control/*.toml`) and the control day
//! (`day.csv`: hourly price and per-load demand fractions), expanded to one value per sample.

use anyhow::{Context, bail};
use dhs_sim::SimConfig;
use nmpc::NmpcConfig;
use serde::Deserialize;

/// A closed-loop scenario. Unknown fields are errors.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Scenario {
    /// Path of the day profile CSV, relative to the scenario file.
    pub(crate) day: String,
    /// Closed-loop samples of the test day.
    pub(crate) steps: usize,
    /// Sample time, s (plant, model and controller).
    pub(crate) tau_s: f64,
    /// Seed of every random choice (forecast error).
    pub(crate) seed: u64,
    /// The rule-based day before the test day.
    pub(crate) prerun: Prerun,
    /// Demand forecast.
    pub(crate) forecast: Forecast,
    /// State observer of the NMPC.
    pub(crate) observer: ObserverConfig,
    /// The rule-based policy.
    pub(crate) rule: Rule,
    /// The NMPC problem and solver.
    pub(crate) nmpc: NmpcConfig,
    /// Plant simulator parameters (defaults: `dhs_sim::SimConfig::default`).
    #[serde(default)]
    pub(crate) sim: SimConfig,
}

/// The pre-run: rule-based operation before the test day.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Prerun {
    /// Samples of the pre-run (0: start the test day from the steady state of its first sample).
    pub(crate) steps: usize,
    /// Constant T0s of the pre-run, °C.
    pub(crate) t0s_c: f64,
}

/// Kind of demand forecast.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum ForecastKind {
    /// The true demands.
    Perfect,
    /// True demand times `1 + e`, `e ~ N(0, relative_std²)`.
    Multiplicative,
}

/// The demand forecast.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Forecast {
    /// Perfect or multiplicative error.
    pub(crate) kind: ForecastKind,
    /// Standard deviation of the relative error (multiplicative only).
    #[serde(default)]
    pub(crate) relative_std: f64,
}

/// Kind of state observer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum ObserverKind {
    /// The model driven by the applied inputs (the paper).
    OpenLoop,
    /// Extended Kalman filter on the measured outputs.
    Ekf,
}

/// The observer and the EKF's noise levels.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ObserverConfig {
    /// Open loop or EKF.
    pub(crate) kind: ObserverKind,
    /// Measurement noise std as a fraction of each output's training std.
    #[serde(default = "default_meas")]
    pub(crate) ekf_measurement_std: f64,
    /// Process noise std per state and step, in state units.
    #[serde(default = "default_proc")]
    pub(crate) ekf_process_std: f64,
    /// Initial state std, in state units.
    #[serde(default = "default_init")]
    pub(crate) ekf_initial_std: f64,
}

fn default_meas() -> f64 {
    0.05
}
fn default_proc() -> f64 {
    0.01
}
fn default_init() -> f64 {
    0.1
}

/// The rule-based policy.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Rule {
    /// Constant station supply temperature, °C.
    pub(crate) t0s_c: f64,
}

impl Scenario {
    /// Parses and validates a scenario; errors name the file and the field.
    pub(crate) fn parse(path: &std::path::Path, text: &str) -> anyhow::Result<Scenario> {
        let sc: Scenario = crate::csvio::parse_toml(path, text)?;
        sc.validate().with_context(|| format!("{}", path.display()))?;
        Ok(sc)
    }

    /// Range and consistency checks of the fields.
    pub(crate) fn validate(&self) -> anyhow::Result<()> {
        if self.steps == 0 {
            bail!("field `steps`: must be >= 1");
        }
        if !(self.tau_s.is_finite() && self.tau_s > 0.0) {
            bail!("field `tau_s`: must be finite and > 0, got {}", self.tau_s);
        }
        let per_hour = 3600.0 / self.tau_s;
        if (per_hour - per_hour.round()).abs() > 1e-9 || per_hour < 1.0 {
            bail!("field `tau_s`: must divide an hour, got {}", self.tau_s);
        }
        if self.nmpc.tau_s != self.tau_s {
            bail!("field `nmpc.tau_s` = {} differs from `tau_s` = {}", self.nmpc.tau_s, self.tau_s);
        }
        if self.sim.tau_s != self.tau_s {
            bail!("field `sim.tau_s` = {} differs from `tau_s` = {}", self.sim.tau_s, self.tau_s);
        }
        self.nmpc.validate().context("[nmpc]")?;
        self.sim.validate().context("[sim]")?;
        if !self.prerun.t0s_c.is_finite() {
            bail!("field `prerun.t0s_c`: must be finite");
        }
        if !self.rule.t0s_c.is_finite() {
            bail!("field `rule.t0s_c`: must be finite");
        }
        let f = &self.forecast;
        if !(f.relative_std.is_finite() && (0.0..1.0).contains(&f.relative_std)) {
            bail!("field `forecast.relative_std`: must be in [0, 1), got {}", f.relative_std);
        }
        let o = &self.observer;
        for (name, v) in [
            ("observer.ekf_measurement_std", o.ekf_measurement_std),
            ("observer.ekf_process_std", o.ekf_process_std),
            ("observer.ekf_initial_std", o.ekf_initial_std),
        ] {
            if !(v.is_finite() && v > 0.0) {
                bail!("field `{name}`: must be finite and > 0, got {v}");
            }
        }
        Ok(())
    }

    /// Samples per hour of the day profile.
    pub(crate) fn steps_per_hour(&self) -> usize {
        (3600.0 / self.tau_s).round() as usize
    }
}

/// The control day expanded to samples: price and per-load demand (kW) of every sample.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct DayProfile {
    /// Price per sample, €/MWh.
    pub(crate) price_eur_mwh: Vec<f64>,
    /// Demand per sample, row-major `samples × loads` (loads in ascending id), kW.
    pub(crate) demand_kw: Vec<f64>,
    /// Number of loads.
    pub(crate) n_loads: usize,
}

impl DayProfile {
    /// Parses `day.csv` (`hour, price_eur_mwh, demand_frac_<id>` for every load; hours
    /// 0, 1, ... in order) and scales the fractions by the design powers. `load_ids` and
    /// `design_kw` are in ascending id order. Errors name the column or the data row (1-based).
    pub(crate) fn parse(
        text: &str,
        load_ids: &[u32],
        design_kw: &[f64],
        steps_per_hour: usize,
    ) -> anyhow::Result<DayProfile> {
        let mut reader =
            csv::ReaderBuilder::new().trim(csv::Trim::All).from_reader(text.as_bytes());
        let header: Vec<String> =
            reader.headers().context("header")?.iter().map(str::to_string).collect();
        let col = |name: &str| -> anyhow::Result<usize> {
            header
                .iter()
                .position(|h| h == name)
                .with_context(|| format!("missing column `{name}`"))
        };
        let c_hour = col("hour")?;
        let c_price = col("price_eur_mwh")?;
        let c_load: Vec<usize> = load_ids
            .iter()
            .map(|id| col(&format!("demand_frac_{id}")))
            .collect::<anyhow::Result<_>>()?;
        for h in &header {
            if let Some(id) = h.strip_prefix("demand_frac_")
                && !load_ids.iter().any(|l| l.to_string() == id)
            {
                bail!("column `{h}`: not a load of the network");
            }
        }
        let n = load_ids.len();
        let mut price = Vec::new();
        let mut demand = Vec::new();
        for (r, rec) in reader.records().enumerate() {
            let row = r + 1;
            let rec = rec.with_context(|| format!("row {row}"))?;
            let num = |c: usize, what: &str| -> anyhow::Result<f64> {
                let s = rec.get(c).with_context(|| format!("row {row}: missing `{what}`"))?;
                let v: f64 = s
                    .parse()
                    .with_context(|| format!("row {row}: `{what}` = {s:?} is not a number"))?;
                if !v.is_finite() {
                    bail!("row {row}: `{what}` is not finite");
                }
                Ok(v)
            };
            let hour = num(c_hour, "hour")?;
            if hour != r as f64 {
                bail!("row {row}: `hour` = {hour}, expected {r} (consecutive hours from 0)");
            }
            let p = num(c_price, "price_eur_mwh")?;
            let mut fr = Vec::with_capacity(n);
            for (i, &c) in c_load.iter().enumerate() {
                let name = format!("demand_frac_{}", load_ids[i]);
                let f = num(c, &name)?;
                if f < 0.0 {
                    bail!("row {row}: `{name}` = {f} is negative");
                }
                fr.push(f * design_kw[i]);
            }
            for _ in 0..steps_per_hour {
                price.push(p);
                demand.extend_from_slice(&fr);
            }
        }
        if price.is_empty() {
            bail!("no data rows");
        }
        Ok(DayProfile { price_eur_mwh: price, demand_kw: demand, n_loads: n })
    }

    /// Samples in the day.
    pub(crate) fn len(&self) -> usize {
        self.price_eur_mwh.len()
    }

    /// Price of sample `k` (wrapping around the day), €/MWh.
    pub(crate) fn price(&self, k: usize) -> f64 {
        self.price_eur_mwh[k % self.len()]
    }

    /// Demands of sample `k` (wrapping), kW, ascending load id.
    pub(crate) fn demand(&self, k: usize) -> &[f64] {
        let k = k % self.len();
        &self.demand_kw[k * self.n_loads..(k + 1) * self.n_loads]
    }

    /// Mean price over the day, €/MWh.
    pub(crate) fn mean_price(&self) -> f64 {
        self.price_eur_mwh.iter().sum::<f64>() / self.len() as f64
    }
}
