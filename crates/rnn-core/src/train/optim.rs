//! The optimizers (Adam, RMSProp, SGD with PyTorch semantics) and gradient clipping.

use serde::{Deserialize, Serialize};

use crate::error::RnnError;

/// Optimizer and its hyperparameters (PyTorch semantics and defaults).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum OptimizerConfig {
    /// `torch.optim.Adam`: `m = β1 m + (1-β1) g`, `v = β2 v + (1-β2) g²`,
    /// `p -= lr (m / (1-β1^t)) / (sqrt(v / (1-β2^t)) + eps)`.
    Adam {
        /// Learning rate (paper: 0.003).
        lr: f64,
        /// First-moment decay (0.9).
        beta1: f64,
        /// Second-moment decay (0.999).
        beta2: f64,
        /// Denominator offset (1e-8).
        eps: f64,
    },
    /// `torch.optim.RMSprop`: `v = α v + (1-α) g²`, `p -= lr g / (sqrt(v) + eps)`.
    RmsProp {
        /// Learning rate (PyTorch default 0.01).
        lr: f64,
        /// Smoothing constant (0.99).
        alpha: f64,
        /// Denominator offset (1e-8).
        eps: f64,
    },
}

impl OptimizerConfig {
    /// Adam with the paper's learning rate 0.003 and PyTorch's other defaults.
    pub fn adam() -> OptimizerConfig {
        OptimizerConfig::Adam { lr: 0.003, beta1: 0.9, beta2: 0.999, eps: 1e-8 }
    }

    /// RMSProp with PyTorch's defaults (lr 0.01, α 0.99, eps 1e-8).
    pub fn rmsprop() -> OptimizerConfig {
        OptimizerConfig::RmsProp { lr: 0.01, alpha: 0.99, eps: 1e-8 }
    }

    pub(super) fn validate(&self) -> Result<(), RnnError> {
        let bad =
            |field, reason: &str| Err(RnnError::InvalidConfig { field, reason: reason.into() });
        match *self {
            OptimizerConfig::Adam { lr, beta1, beta2, eps } => {
                if !(lr > 0.0 && lr.is_finite()) {
                    return bad("optimizer.lr", "must be positive and finite");
                }
                if !(0.0..1.0).contains(&beta1) || !(0.0..1.0).contains(&beta2) {
                    return bad("optimizer.beta1/beta2", "must be in [0, 1)");
                }
                if eps.is_nan() || eps <= 0.0 {
                    return bad("optimizer.eps", "must be positive");
                }
            }
            OptimizerConfig::RmsProp { lr, alpha, eps } => {
                if !(lr > 0.0 && lr.is_finite()) {
                    return bad("optimizer.lr", "must be positive and finite");
                }
                if !(0.0..1.0).contains(&alpha) {
                    return bad("optimizer.alpha", "must be in [0, 1)");
                }
                if eps.is_nan() || eps <= 0.0 {
                    return bad("optimizer.eps", "must be positive");
                }
            }
        }
        Ok(())
    }
}

/// Optimizer state over a flat parameter vector.
#[derive(Debug, Clone)]
pub struct Optimizer {
    config: OptimizerConfig,
    m: Vec<f64>,
    v: Vec<f64>,
    t: i32,
}

impl Optimizer {
    /// Zero state for `n` parameters.
    pub fn new(config: OptimizerConfig, n: usize) -> Optimizer {
        Optimizer { config, m: vec![0.0; n], v: vec![0.0; n], t: 0 }
    }

    /// One update `params -= step(grads)`. Panics if the lengths differ from `n`.
    pub fn step(&mut self, params: &mut [f64], grads: &[f64]) {
        assert_eq!(params.len(), self.m.len(), "Optimizer::step: params length");
        assert_eq!(grads.len(), self.m.len(), "Optimizer::step: grads length");
        self.t = self.t.saturating_add(1);
        match self.config {
            OptimizerConfig::Adam { lr, beta1, beta2, eps } => {
                let c1 = 1.0 - beta1.powi(self.t);
                let c2 = 1.0 - beta2.powi(self.t);
                for (((p, g), m), v) in
                    params.iter_mut().zip(grads).zip(&mut self.m).zip(&mut self.v)
                {
                    *m = beta1 * *m + (1.0 - beta1) * g;
                    *v = beta2 * *v + (1.0 - beta2) * g * g;
                    *p -= lr * (*m / c1) / ((*v / c2).sqrt() + eps);
                }
            }
            OptimizerConfig::RmsProp { lr, alpha, eps } => {
                for ((p, g), v) in params.iter_mut().zip(grads).zip(&mut self.v) {
                    *v = alpha * *v + (1.0 - alpha) * g * g;
                    *p -= lr * g / (v.sqrt() + eps);
                }
            }
        }
    }
}

/// Scales `grads` so that its Euclidean norm is at most `max_norm`; returns the norm before
/// clipping (as `torch.nn.utils.clip_grad_norm_`).
pub fn clip_grad_norm(grads: &mut [f64], max_norm: f64) -> f64 {
    let norm = grads.iter().map(|g| g * g).sum::<f64>().sqrt();
    if norm > max_norm {
        let s = max_norm / (norm + 1e-6);
        for g in grads {
            *g *= s;
        }
    }
    norm
}
