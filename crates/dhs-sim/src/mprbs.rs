//! Multilevel pseudo-random binary sequences (MPRBS) for identification experiments.
//!
//! Each signal holds a level for a random number of samples, drawn uniformly in
//! `[hold_min_samples, hold_max_samples]`, then jumps to a different level drawn uniformly
//! among `levels` equally spaced values in `[min, max]`. One seeded `ChaCha8Rng` drives all
//! signals in a fixed order (supply temperature, then the loads by ascending id), so the same
//! seed gives the same sequence on every platform.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::{SimConfig, SimError};

/// One multilevel signal: levels and hold times.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Multilevel {
    /// Lowest level (unit of the signal).
    pub min: f64,
    /// Highest level (unit of the signal).
    pub max: f64,
    /// Number of equally spaced levels in [min, max] (>= 2, or 1 when min == max).
    pub levels: u32,
    /// Shortest hold time, samples (>= 1).
    pub hold_min_samples: u32,
    /// Longest hold time, samples (>= hold_min_samples).
    pub hold_max_samples: u32,
}

/// The MPRBS experiment (`configs/data/*.toml`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MprbsConfig {
    /// Samples simulated before recording starts (discarded warm-up), after the steady-state
    /// initialisation at the first input.
    pub warmup_samples: u32,
    /// Supply temperature T0s, C.
    pub supply_temperature_c: Multilevel,
    /// Heat demand of each load as a fraction of its `design_power_kw`.
    pub demand_fraction: Multilevel,
    /// Simulator parameters (any field may be omitted: [`SimConfig::default`]).
    #[serde(default)]
    pub sim: SimConfig,
}

impl MprbsConfig {
    /// The paper's MPRBS experiment on AROMA (`configs/data/aroma_mprbs.toml`): one day of
    /// warm-up; T0s on 9 levels in 65-85 °C held 6-36 samples (30 min to 3 h); demands on 8
    /// levels in 0.3-1.0 of the design power held 3-24 samples; the default simulator.
    pub fn aroma() -> MprbsConfig {
        MprbsConfig {
            warmup_samples: 288,
            supply_temperature_c: Multilevel {
                min: 65.0,
                max: 85.0,
                levels: 9,
                hold_min_samples: 6,
                hold_max_samples: 36,
            },
            demand_fraction: Multilevel {
                min: 0.3,
                max: 1.0,
                levels: 8,
                hold_min_samples: 3,
                hold_max_samples: 24,
            },
            sim: SimConfig::default(),
        }
    }
}

fn invalid(field: &'static str, value: f64, expected: &'static str) -> SimError {
    SimError::InvalidConfig { field, value, expected }
}

impl Multilevel {
    fn validate(&self, name: [&'static str; 4]) -> Result<(), SimError> {
        if !self.min.is_finite() {
            return Err(invalid(name[0], self.min, "must be finite"));
        }
        if !(self.max.is_finite() && self.max >= self.min) {
            return Err(invalid(name[1], self.max, "must be finite and >= min"));
        }
        if self.levels == 0 || (self.levels == 1 && self.max > self.min) {
            return Err(invalid(
                name[2],
                f64::from(self.levels),
                "must be >= 2 (1 only if min == max)",
            ));
        }
        if self.hold_min_samples == 0 {
            return Err(invalid(name[3], 0.0, "hold_min_samples must be >= 1"));
        }
        if self.hold_max_samples < self.hold_min_samples {
            return Err(invalid(
                name[3],
                f64::from(self.hold_max_samples),
                "hold_max_samples must be >= hold_min_samples",
            ));
        }
        Ok(())
    }

    fn level(&self, j: u32) -> f64 {
        if self.levels <= 1 {
            self.min
        } else {
            self.min + (self.max - self.min) * f64::from(j) / f64::from(self.levels - 1)
        }
    }
}

impl MprbsConfig {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), SimError> {
        self.supply_temperature_c.validate([
            "supply_temperature_c.min",
            "supply_temperature_c.max",
            "supply_temperature_c.levels",
            "supply_temperature_c.hold",
        ])?;
        self.demand_fraction.validate([
            "demand_fraction.min",
            "demand_fraction.max",
            "demand_fraction.levels",
            "demand_fraction.hold",
        ])?;
        if self.demand_fraction.min < 0.0 {
            return Err(invalid("demand_fraction.min", self.demand_fraction.min, "must be >= 0"));
        }
        if self.demand_fraction.max > 10.0 {
            return Err(invalid("demand_fraction.max", self.demand_fraction.max, "must be <= 10"));
        }
        let water = "must be a water temperature in [0, 200] C";
        let t = self.supply_temperature_c;
        for (name, v) in [("supply_temperature_c.min", t.min), ("supply_temperature_c.max", t.max)]
        {
            if !dhs_graph::limits::is_water_temperature(v) {
                return Err(invalid(name, v, water));
            }
        }
        if self.warmup_samples > crate::limits::MAX_SAMPLES as u32 {
            let w = f64::from(self.warmup_samples);
            return Err(invalid("warmup_samples", w, "must be at most 1e7 samples"));
        }
        if !self.sim.input_interpolation.is_hold() {
            return Err(SimError::HeldInputsOnly { context: "the MPRBS data set" });
        }
        self.sim.validate()
    }
}

#[derive(Debug, Clone, Copy)]
struct Channel {
    level: u32,
    remaining: u32,
    spec: Multilevel,
    scale: f64,
}

/// The MPRBS input generator: T0s and every load's demand, one sample per call.
#[derive(Debug, Clone)]
pub struct MprbsGenerator {
    rng: ChaCha8Rng,
    channels: Vec<Channel>,
}

impl MprbsGenerator {
    /// A generator for loads with the given design powers (kW, ascending load id).
    pub fn new(
        config: &MprbsConfig,
        design_power_kw: &[f64],
        seed: u64,
    ) -> Result<MprbsGenerator, SimError> {
        config.validate()?;
        let mut channels =
            vec![Channel { level: 0, remaining: 0, spec: config.supply_temperature_c, scale: 1.0 }];
        for &p in design_power_kw {
            channels.push(Channel {
                level: 0,
                remaining: 0,
                spec: config.demand_fraction,
                scale: p,
            });
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for ch in &mut channels {
            ch.level = rng.random_range(0..ch.spec.levels);
        }
        Ok(MprbsGenerator { rng, channels })
    }

    /// The next sample: returns T0s (C) and writes the demands (kW) into `demand_kw`
    /// (length = number of loads; panics otherwise, a programming error).
    pub fn next_sample(&mut self, demand_kw: &mut [f64]) -> f64 {
        assert_eq!(demand_kw.len() + 1, self.channels.len(), "one demand per load");
        for ch in &mut self.channels {
            if ch.remaining == 0 {
                if ch.spec.levels > 1 {
                    // A different level: a step at every switch.
                    let shift = self.rng.random_range(1..ch.spec.levels);
                    ch.level = (ch.level + shift) % ch.spec.levels;
                }
                ch.remaining =
                    self.rng.random_range(ch.spec.hold_min_samples..=ch.spec.hold_max_samples);
            }
            ch.remaining -= 1;
        }
        for (d, ch) in demand_kw.iter_mut().zip(&self.channels[1..]) {
            *d = ch.scale * ch.spec.level(ch.level);
        }
        let ch = &self.channels[0];
        ch.scale * ch.spec.level(ch.level)
    }
}
