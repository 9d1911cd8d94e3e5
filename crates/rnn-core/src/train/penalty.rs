//! The physics-informed loss term: the order penalty on supply/return pairs of outputs.

use serde::{Deserialize, Serialize};

use crate::error::{RnnError, shape_err};

/// The physics-informed loss term (`[train] physics_loss = { weight = … }`; module doc).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhysicsLossConfig {
    /// Weight `w` of the mean squared order violation, per physical unit squared (1/K² for
    /// temperatures); ≥ 0, 0 switches the term off.
    pub weight: f64,
}

impl PhysicsLossConfig {
    pub(super) fn validate(&self) -> Result<(), RnnError> {
        if !(self.weight >= 0.0 && self.weight.is_finite()) {
            return Err(RnnError::InvalidConfig {
                field: "physics_loss.weight",
                reason: format!("{} must be finite and non-negative", self.weight),
            });
        }
        Ok(())
    }
}

/// Pairs of outputs that must be ordered, `y_upper ≥ y_lower` in physical units, with the
/// output statistics that undo the normalisation (`y = mean + std · ŷ`): the penalty of the
/// module doc, as the constant matrix and row of its one product on the tape.
#[derive(Debug, Clone, PartialEq)]
pub struct OrderPenalty {
    pub(super) n_y: usize,
    pub(super) pairs: Vec<(usize, usize)>,
    /// `n_y × n_pairs`, row-major.
    pub(super) matrix: Vec<f64>,
    /// `1 × n_pairs`.
    pub(super) offset: Vec<f64>,
}

impl OrderPenalty {
    /// `pairs` as `(upper, lower)` output indexes; `mean`, `std` of every output (length
    /// `n_y`, std > 0). Errors on an empty list, an index ≥ `n_y`, `upper == lower` or bad
    /// statistics.
    pub fn new(
        pairs: &[(usize, usize)],
        mean: &[f64],
        std: &[f64],
    ) -> Result<OrderPenalty, RnnError> {
        let n_y = mean.len();
        if std.len() != n_y {
            return Err(shape_err("OrderPenalty std", n_y, std.len()));
        }
        let bad = |reason: String| Err(RnnError::InvalidConfig { field: "physics_loss", reason });
        if pairs.is_empty() {
            return bad("no output pairs to order".into());
        }
        if let Some(j) =
            (0..n_y).find(|&j| !(mean[j].is_finite() && std[j] > 0.0 && std[j].is_finite()))
        {
            return bad(format!("output {j}: mean {} and std {} (need std > 0)", mean[j], std[j]));
        }
        let n_p = pairs.len();
        let mut matrix = vec![0.0; n_y * n_p];
        let mut offset = vec![0.0; n_p];
        for (p, &(upper, lower)) in pairs.iter().enumerate() {
            if upper >= n_y || lower >= n_y || upper == lower {
                return bad(format!("pair ({upper}, {lower}): need distinct indexes below {n_y}"));
            }
            matrix[lower * n_p + p] = std[lower];
            matrix[upper * n_p + p] = -std[upper];
            offset[p] = mean[lower] - mean[upper];
        }
        Ok(OrderPenalty { n_y, pairs: pairs.to_vec(), matrix, offset })
    }

    /// The pairs `(upper, lower)`.
    pub fn pairs(&self) -> &[(usize, usize)] {
        &self.pairs
    }

    /// The penalty `Σ relu(v)² / (T n_pairs)` of normalised outputs `y_norm` (row-major
    /// `T × n_y`), computed directly in f64 (the trainer's term, without the weight).
    pub fn value(&self, y_norm: &[f64]) -> Result<f64, RnnError> {
        if y_norm.is_empty() || !y_norm.len().is_multiple_of(self.n_y) {
            return Err(shape_err(
                "OrderPenalty::value",
                format!("T x {}", self.n_y),
                y_norm.len(),
            ));
        }
        let n_p = self.pairs.len();
        let mut acc = 0.0;
        for row in y_norm.chunks_exact(self.n_y) {
            for p in 0..n_p {
                let v = self.offset[p]
                    + row
                        .iter()
                        .enumerate()
                        .map(|(j, y)| y * self.matrix[j * n_p + p])
                        .sum::<f64>();
                acc += v.max(0.0).powi(2);
            }
        }
        Ok(acc / (y_norm.len() / self.n_y * n_p) as f64)
    }
}
