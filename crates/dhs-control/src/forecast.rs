//! [`DemandForecast`]: the demands the NMPC is told over its horizon.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::profile::DayProfile;
use crate::scenario::{ForecastConfig, ForecastKind};

/// The demand forecast of a closed-loop day: the profile's true demands, or each of them times
/// `1 + e` with `e ~ N(0, σ²)` drawn independently for every solve, horizon step and load
/// (clipped at zero demand), from a `ChaCha8Rng` seeded once per day.
#[derive(Debug, Clone)]
pub struct DemandForecast {
    config: ForecastConfig,
    rng: ChaCha8Rng,
    normal: Normal<f64>,
}

impl DemandForecast {
    /// A forecast with the scenario's kind and error level and its seed. The config must
    /// have been validated (`relative_std` in [0, 1)).
    pub fn new(config: ForecastConfig, seed: u64) -> DemandForecast {
        let sigma =
            if config.relative_std.is_finite() { config.relative_std.max(0.0) } else { 0.0 };
        DemandForecast {
            config,
            rng: ChaCha8Rng::seed_from_u64(seed),
            normal: Normal::new(0.0, sigma).unwrap_or_else(|_| unreachable!("σ >= 0 is finite")),
        }
    }

    /// Writes the forecast of samples `k..k + horizon` of `profile` into `out` (row-major
    /// horizon × slots): slot s holds the demand of plant load `slot_load[s]`.
    pub fn fill(
        &mut self,
        profile: &DayProfile,
        k: usize,
        horizon: usize,
        slot_load: &[usize],
        out: &mut [f64],
    ) {
        let n = slot_load.len();
        for j in 0..horizon {
            let d = profile.demand(k + j);
            for (slot, &i) in slot_load.iter().enumerate() {
                let e = match self.config.kind {
                    ForecastKind::Perfect => 0.0,
                    ForecastKind::Multiplicative => self.normal.sample(&mut self.rng),
                };
                out[j * n + slot] = (d[i] * (1.0 + e)).max(0.0);
            }
        }
    }
}
