//! Measurement noise on the plant's outputs as the observer sees them.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::scenario::MeasurementNoise;
use crate::wiring::{ModelWiring, PlantSignal};

/// Gaussian noise per model output (its std by the output's kind), from a `ChaCha8Rng` seeded
/// by the scenario's seed on a stream of its own (stream 1; the demand forecast uses 0), so
/// that switching the noise on does not change the forecast's draws.
#[derive(Debug, Clone)]
pub(crate) struct NoiseSource {
    rng: ChaCha8Rng,
    std: Vec<f64>,
}

impl NoiseSource {
    /// The noise of `wiring`'s outputs; `None` when every std is zero.
    pub(crate) fn new(
        noise: &MeasurementNoise,
        wiring: &ModelWiring,
        seed: u64,
    ) -> Option<NoiseSource> {
        if noise.is_zero() {
            return None;
        }
        let std = wiring
            .output_signals()
            .iter()
            .map(|s| match s {
                PlantSignal::T0r | PlantSignal::Ts(_) | PlantSignal::Tc(_) => {
                    noise.temperature_std_k
                }
                PlantSignal::Q0 | PlantSignal::Qc(_) => noise.flow_std_kg_s,
                PlantSignal::P0 | PlantSignal::PLoss => noise.power_std_kw,
            })
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(1);
        Some(NoiseSource { rng, std })
    }

    /// Adds one draw to every output of `y` (model order).
    /// Words drawn from the generator so far (its position in its stream).
    pub(crate) fn words_drawn(&self) -> u128 {
        self.rng.get_word_pos()
    }

    /// Moves the generator to `words` words into its stream.
    pub(crate) fn set_words_drawn(&mut self, words: u128) {
        self.rng.set_word_pos(words);
    }

    pub(crate) fn apply(&mut self, y: &mut [f64]) {
        for (v, s) in y.iter_mut().zip(&self.std) {
            let e: f64 = StandardNormal.sample(&mut self.rng);
            *v += s * e;
        }
    }
}
