//! A mild identification experiment a utility can afford: a pseudo-random binary sequence
//! (PRBS) of ±`amplitude_k` added to the supply temperature of any policy (in practice the
//! heating curve) over the first samples of a run, the customers' demand untouched
//! ([`PrbsExcitation`]).
//!
//! The sequence: the sign is drawn (a fair coin from `ChaCha8Rng::seed_from_u64(seed)`) at
//! samples 0, `hold_steps`, 2 `hold_steps`, … and held in between, for the first
//! `excited_steps` samples of the test period; afterwards the offset is zero and the run is
//! the inner policy's normal operation. The excited T0s is clamped to the station's bounds
//! `[t0s_min_c, t0s_max_c]`.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{ControlError, field_err};
use crate::step::{Decision, Observation, StepInput, StepPolicy};

/// Settings of the excitation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrbsConfig {
    /// Offset magnitude, K (> 0).
    pub amplitude_k: f64,
    /// Samples a sign is held (≥ 1).
    pub hold_steps: usize,
    /// Samples of the run that are excited, from its first.
    pub excited_steps: usize,
    /// Seed of the signs.
    pub seed: u64,
    /// Station bounds of the excited T0s, °C.
    pub t0s_min_c: f64,
    /// Upper bound, °C.
    pub t0s_max_c: f64,
}

/// The inner policy with the PRBS offset of the module doc added to its T0s.
pub struct PrbsExcitation<P> {
    inner: P,
    offsets_k: Vec<f64>,
    bounds: (f64, f64),
    name: String,
}

impl<P: StepPolicy> PrbsExcitation<P> {
    /// Wraps `inner`; an error for a non-positive amplitude or hold or bounds out of order.
    pub fn new(inner: P, cfg: &PrbsConfig) -> Result<PrbsExcitation<P>, ControlError> {
        let bad = |reason: String| field_err("excitation", reason);
        if !(cfg.amplitude_k > 0.0 && cfg.amplitude_k.is_finite()) {
            return Err(bad(format!("amplitude {} K must be positive", cfg.amplitude_k)));
        }
        if cfg.hold_steps == 0 {
            return Err(bad("a sign is held at least one sample".into()));
        }
        if cfg.t0s_min_c.partial_cmp(&cfg.t0s_max_c) != Some(std::cmp::Ordering::Less) {
            return Err(bad(format!("bounds [{}, {}] °C", cfg.t0s_min_c, cfg.t0s_max_c)));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        let mut sign = 1.0;
        let offsets_k = (0..cfg.excited_steps)
            .map(|k| {
                if k % cfg.hold_steps == 0 {
                    sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
                }
                sign * cfg.amplitude_k
            })
            .collect();
        let name = format!("{}+prbs", inner.name());
        Ok(PrbsExcitation { inner, offsets_k, bounds: (cfg.t0s_min_c, cfg.t0s_max_c), name })
    }

    /// The offset of every excited sample, K.
    pub fn offsets_k(&self) -> &[f64] {
        &self.offsets_k
    }
}

impl<P: StepPolicy> StepPolicy for PrbsExcitation<P> {
    fn name(&self) -> &str {
        &self.name
    }

    fn horizon_steps(&self) -> usize {
        self.inner.horizon_steps()
    }

    fn decide(&mut self, input: &StepInput<'_>) -> Result<Decision, ControlError> {
        let mut d = self.inner.decide(input)?;
        if let Some(off) = self.offsets_k.get(input.sample) {
            d.t0s_c = (d.t0s_c + off).clamp(self.bounds.0, self.bounds.1);
        }
        Ok(d)
    }

    fn observe(&mut self, obs: &Observation<'_>) -> Result<(), ControlError> {
        self.inner.observe(obs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{RulePolicy, StepStatus};

    fn input(sample: usize) -> StepInput<'static> {
        StepInput { sample, price_eur_mwh: &[], demand_kw: &[], ts_min_c: &[], t_out_c: None }
    }

    /// ±2 K about a constant 75 °C, held 12 samples, for 36 samples; then 75 °C; clamped at
    /// 76 °C above.
    #[test]
    fn offsets_are_held_signs_then_zero() {
        let cfg = PrbsConfig {
            amplitude_k: 2.0,
            hold_steps: 12,
            excited_steps: 36,
            seed: 4,
            t0s_min_c: 60.0,
            t0s_max_c: 76.0,
        };
        let mut p = PrbsExcitation::new(RulePolicy { t0s_c: 75.0 }, &cfg).unwrap();
        assert_eq!(p.name(), "rule+prbs");
        let off = p.offsets_k().to_vec();
        assert_eq!(off.len(), 36);
        for block in off.chunks(12) {
            assert!(block.iter().all(|&o| o == block[0] && o.abs() == 2.0), "{block:?}");
        }
        for k in 0..48 {
            let d = p.decide(&input(k)).unwrap();
            let expected = off.get(k).map_or(75.0, |o| (75.0 + o).min(76.0));
            assert_eq!(d.t0s_c, expected, "sample {k}");
            assert_eq!(d.status, StepStatus::Rule);
        }
        // Another seed, another sequence (over 36 blocks both signs appear).
        let long = PrbsConfig { excited_steps: 36 * 12, ..cfg };
        let a = PrbsExcitation::new(RulePolicy { t0s_c: 75.0 }, &long).unwrap();
        let b = PrbsExcitation::new(RulePolicy { t0s_c: 75.0 }, &PrbsConfig { seed: 5, ..long })
            .unwrap();
        assert_ne!(a.offsets_k(), b.offsets_k());
        assert!(a.offsets_k().contains(&2.0) && a.offsets_k().contains(&-2.0));
        assert!(
            PrbsExcitation::new(RulePolicy { t0s_c: 75.0 }, &PrbsConfig { hold_steps: 0, ..cfg })
                .is_err()
        );
    }
}
