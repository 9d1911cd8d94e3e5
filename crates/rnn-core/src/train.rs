//! Truncated back-propagation through time: the [`TrainableModel`] trait, optimizers and the
//! epoch loop.
//!
//! Per epoch (the paper's and ssnet's recipe; `crates/rnn-core/examples/pytorch_gru_epoch.py`
//! is its PyTorch counterpart): draw `windows_per_epoch` random window starts in the
//! training split, cut windows of `window_len` steps, process them in mini-batches of
//! `batch_size` from a zero initial state, take the mean squared error over all steps after
//! the first `washout` ones, back-propagate, clip the gradient norm, take an optimizer step.
//! Then simulate the validation split in free run from a zero state and compute its loss and
//! FIT after the washout. The parameters of the best validation FIT are kept; training stops
//! after `patience` epochs without improvement.
//!
//! Data with gaps carry a mask of their valid samples ([`SeqData::with_valid`]): the window
//! starts are drawn among those whose whole window is valid ([`SeqData::window_starts`]; a
//! window over a missing sample is refused, never trained on), and validation runs free on
//! each run of valid samples longer than the washout from a zero state, its samples after
//! the washout stacked into one MSE and one FIT. Without a mask, or with an all-valid one,
//! training is the same as before, draw for draw.
//!
//! An optional physics-informed term (Karpatne et al., the remark after the paper's
//! "Sensitivity analysis") penalises outputs that break a known order: for pairs
//! `(upper, lower)` of outputs that must satisfy `y_upper ≥ y_lower` in physical units, with
//! `y = mean + std · ŷ` (ŷ the normalised output the model predicts), the violation is
//! `v = y_lower − y_upper`, and the mini-batch loss becomes
//!
//! ```text
//! L = MSE(ŷ, ŷ_data) + w · Σ relu(v)² / (B · (T − washout) · n_pairs)
//! ```
//!
//! over the same steps after the washout as the MSE (units of the second term: physical
//! units squared, so `w` is per unit squared, for temperatures 1/K²). The pairs and the
//! statistics are the caller's ([`OrderPenalty`], given to [`Trainer::with_order_penalty`]);
//! the weight is [`TrainConfig::physics_loss`]. On the tape `v = ŷ M + c` is one product
//! with a constant `n_y × n_pairs` matrix `M` (`M[lower, p] = std_lower`,
//! `M[upper, p] = −std_upper`) plus the constant row `c_p = mean_lower − mean_upper`, so the
//! de-normalisation is exact and the gradient is the tape's. Without `physics_loss` (or with
//! `weight = 0`) the trainer builds no penalty node and the loss is the plain MSE, bit for bit.
//! Validation and the best-epoch choice stay on the free-run FIT.
//!
//! Frozen parameters ([`Trainer::with_frozen`], a mask over the flat parameter vector) get a
//! zero gradient before the clipping and the optimizer step. Adam's and RMSProp's moments of
//! a parameter whose gradient has always been zero stay zero and its step is `0 / eps = 0`,
//! so a frozen parameter keeps its value to the bit, and the clipped norm is that of the
//! trained parameters alone.
//!
//! The trainer is single-threaded: on 2 cores the per-step work (a 16 × 9 by 9 × 27 product)
//! is far too small to split, so parallelism belongs to the caller, across seeds or models
//! (see the crate doc for the measurement).

use std::fmt::Write as _;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{RnnError, shape_err};
use crate::metrics::fit;
use crate::params::ParamStore;
use crate::tape::{NodeId, Tape};

mod data;
mod optim;
mod penalty;

pub use data::{SeqData, WindowInputs};
pub use optim::{Optimizer, OptimizerConfig, clip_grad_norm};
pub use penalty::{OrderPenalty, PhysicsLossConfig};

/// A model whose forward pass over a mini-batch of windows is built on a [`Tape`].
///
/// The trainer calls [`Tape::begin`] with [`TrainableModel::params`] before
/// [`TrainableModel::forward_window`], so the model gets its parameter leaves with
/// [`Tape::param`]. Signals are in normalised units.
pub trait TrainableModel {
    /// Number of inputs n_u per step.
    fn n_inputs(&self) -> usize;
    /// Number of outputs n_y per step.
    fn n_outputs(&self) -> usize;
    /// The parameters.
    fn params(&self) -> &ParamStore;
    /// The parameters, mutable (the trainer writes optimizer steps and the best epoch here).
    fn params_mut(&mut self) -> &mut ParamStore;
    /// Builds the forward pass of a batch of windows from a zero initial state: for every
    /// step `k` of `window` it pushes one output node `[B, n_y]` to `outputs` (cleared first).
    fn forward_window(
        &self,
        tape: &mut Tape,
        window: &WindowInputs<'_>,
        outputs: &mut Vec<NodeId>,
    ) -> Result<(), RnnError>;
}

/// Most epochs of one training run.
const MAX_EPOCHS: usize = 1_000_000;
/// Longest training window, samples (one tape per window).
const MAX_WINDOW_LEN: usize = 100_000;
/// Most windows per epoch (their start indexes are drawn at once).
const MAX_WINDOWS_PER_EPOCH: usize = 1_000_000;
/// Largest batch of windows.
const MAX_BATCH_SIZE: usize = 100_000;

/// Hyperparameters of [`train`]. Defaults are the paper's and the anchor's values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Maximum number of epochs (paper: 1500).
    pub epochs: usize,
    /// Length of each random training window, in samples (300).
    pub window_len: usize,
    /// Windows per epoch; `None` = `train_len / window_len` as ssnet (36 for the paper's split).
    pub windows_per_epoch: Option<usize>,
    /// First steps of each window (and of the validation run) excluded from the loss (36).
    pub washout: usize,
    /// Windows per mini-batch (16).
    pub batch_size: usize,
    /// Optimizer (Adam, lr 0.003).
    pub optimizer: OptimizerConfig,
    /// Gradient-norm clipping threshold; `None` disables clipping.
    pub grad_clip_norm: Option<f64>,
    /// Stop after this many epochs without a better validation FIT; `None` never stops early.
    pub patience: Option<usize>,
    /// Seed of every random choice of the trainer (window starts).
    pub seed: u64,
    /// The physics-informed order penalty of the module doc; `None` (default) = plain MSE.
    /// A positive weight needs the pairs of [`Trainer::with_order_penalty`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub physics_loss: Option<PhysicsLossConfig>,
}

impl Default for TrainConfig {
    fn default() -> TrainConfig {
        TrainConfig {
            epochs: 1500,
            window_len: 300,
            windows_per_epoch: None,
            washout: 36,
            batch_size: 16,
            optimizer: OptimizerConfig::adam(),
            grad_clip_norm: None,
            patience: None,
            seed: 0,
            physics_loss: None,
        }
    }
}

impl TrainConfig {
    /// Checks ranges: positive sizes, `washout < window_len`, a valid optimizer.
    pub fn validate(&self) -> Result<(), RnnError> {
        let bad = |field, reason: String| Err(RnnError::InvalidConfig { field, reason });
        if self.epochs == 0 {
            return bad("epochs", "must be positive".into());
        }
        if self.window_len == 0 {
            return bad("window_len", "must be positive".into());
        }
        if self.washout >= self.window_len {
            return bad(
                "washout",
                format!("{} must be below window_len {}", self.washout, self.window_len),
            );
        }
        if self.batch_size == 0 {
            return bad("batch_size", "must be positive".into());
        }
        if self.windows_per_epoch == Some(0) {
            return bad("windows_per_epoch", "must be positive".into());
        }
        // Sizes that set memory and time (`docs/formats.md` §5): the windows of an epoch are
        // drawn and held at once, a window's tape grows with its length.
        for (field, value, limit) in [
            ("epochs", self.epochs, MAX_EPOCHS),
            ("window_len", self.window_len, MAX_WINDOW_LEN),
            ("windows_per_epoch", self.windows_per_epoch.unwrap_or(0), MAX_WINDOWS_PER_EPOCH),
            ("batch_size", self.batch_size, MAX_BATCH_SIZE),
        ] {
            if value > limit {
                return bad(field, format!("{value} is above the limit {limit}"));
            }
        }
        if let Some(c) = self.grad_clip_norm
            && !(c > 0.0 && c.is_finite())
        {
            return bad("grad_clip_norm", format!("{c} must be positive and finite"));
        }
        if let Some(p) = &self.physics_loss {
            p.validate()?;
        }
        self.optimizer.validate()
    }
}

/// One row of the training history.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EpochRecord {
    /// Epoch number, from 1.
    pub epoch: usize,
    /// Mean training loss (MSE after the washout, normalised units, plus the weighted
    /// physics-informed penalty when configured) over the epoch's batches.
    pub train_loss: f64,
    /// Free-run validation MSE after the washout.
    pub val_loss: f64,
    /// Free-run validation FIT (`eq:fit`, %) after the washout.
    pub val_fit: f64,
    /// Wall time of this epoch including validation, s.
    pub wall_s: f64,
    /// Wall time since the start of training, s.
    pub elapsed_s: f64,
}

/// Why training ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// All epochs were run.
    MaxEpochs,
    /// `patience` epochs passed without improvement.
    EarlyStopped,
    /// The training loss became NaN or infinite; the best parameters so far are kept.
    NonFiniteLoss,
}

/// The result of [`train`]; the model holds the best epoch's parameters.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrainReport {
    /// One record per epoch run.
    pub history: Vec<EpochRecord>,
    /// Epoch (from 1) with the best validation FIT; 0 if no epoch produced a finite FIT.
    pub best_epoch: usize,
    /// Its validation FIT, %.
    pub best_val_fit: f64,
    /// Why training ended.
    pub stop: StopReason,
}

impl TrainReport {
    /// The history as CSV text with header `epoch,train_loss,val_loss,val_fit,wall_s,elapsed_s`.
    pub fn history_csv(&self) -> String {
        let mut s = String::from("epoch,train_loss,val_loss,val_fit,wall_s,elapsed_s\n");
        for r in &self.history {
            let _ = writeln!(
                s,
                "{},{},{},{},{},{}",
                r.epoch, r.train_loss, r.val_loss, r.val_fit, r.wall_s, r.elapsed_s
            );
        }
        s
    }
}

/// Reusable buffers of the trainer (a tape, batch buffers, gradient); allocate once, train
/// many epochs without allocating.
#[derive(Debug, Default)]
pub struct Trainer {
    tape: Tape,
    outputs: Vec<NodeId>,
    u_buf: Vec<f64>,
    y_buf: Vec<f64>,
    grads: Vec<f64>,
    starts: Vec<usize>,
    penalty: Option<OrderPenalty>,
    hinges: Vec<NodeId>,
    zeros: Vec<f64>,
    /// Parameters (flat positions) held at their value; empty: all are trained.
    frozen: Vec<bool>,
}

impl Trainer {
    /// Empty buffers.
    pub fn new() -> Trainer {
        Trainer::default()
    }

    /// Empty buffers and the output pairs of the physics-informed penalty; the penalty is
    /// applied when the [`TrainConfig`] sets a positive `physics_loss.weight`.
    pub fn with_order_penalty(penalty: OrderPenalty) -> Trainer {
        Trainer { penalty: Some(penalty), ..Trainer::default() }
    }

    /// The same trainer with the parameters at the `true` positions of `mask` (one entry per
    /// value of the model's [`ParamStore`], flat storage order) frozen: they keep their
    /// value (module doc). A mask of another length is an error at training time.
    pub fn with_frozen(self, mask: Vec<bool>) -> Trainer {
        Trainer { frozen: mask, ..self }
    }

    /// An error when a frozen mask is set and its length is not the model's parameter count.
    fn check_frozen(&self, n_values: usize) -> Result<(), RnnError> {
        if !self.frozen.is_empty() && self.frozen.len() != n_values {
            return Err(shape_err("frozen parameter mask", n_values, self.frozen.len()));
        }
        Ok(())
    }

    /// The penalty and its weight when `cfg` switches it on; an error when it does but the
    /// trainer has no pairs, or they do not fit the model's outputs.
    fn active_penalty(&self, cfg: &TrainConfig, n_y: usize) -> Result<Option<f64>, RnnError> {
        let Some(w) = cfg.physics_loss.map(|p| p.weight).filter(|&w| w != 0.0) else {
            return Ok(None);
        };
        match &self.penalty {
            None => Err(RnnError::InvalidConfig {
                field: "physics_loss",
                reason: "a positive weight needs the output pairs (Trainer::with_order_penalty)"
                    .into(),
            }),
            Some(p) if p.n_y != n_y => Err(shape_err("OrderPenalty outputs", n_y, p.n_y)),
            Some(_) => Ok(Some(w)),
        }
    }

    /// One optimizer step on the windows starting at `starts` of `data` (length `window_len`);
    /// returns the mini-batch loss.
    pub fn train_batch<M: TrainableModel>(
        &mut self,
        model: &mut M,
        optimizer: &mut Optimizer,
        data: &SeqData<'_>,
        starts: &[usize],
        cfg: &TrainConfig,
    ) -> Result<f64, RnnError> {
        let loss = self.batch_loss(model, data, starts, cfg)?;
        let loss_value = self.tape.value(loss)[0];
        self.tape.backward(loss)?;
        self.grads.clear();
        self.grads.extend_from_slice(self.tape.param_grads());
        self.check_frozen(self.grads.len())?;
        for (g, _) in self.grads.iter_mut().zip(&self.frozen).filter(|(_, f)| **f) {
            *g = 0.0;
        }
        if let Some(c) = cfg.grad_clip_norm {
            clip_grad_norm(&mut self.grads, c);
        }
        optimizer.step(model.params_mut().values_mut(), &self.grads);
        Ok(loss_value)
    }

    /// Builds the mini-batch loss of the module doc on the tape (forward pass, MSE after the
    /// washout, the penalty when configured) and returns its node.
    pub(crate) fn batch_loss<M: TrainableModel>(
        &mut self,
        model: &M,
        data: &SeqData<'_>,
        starts: &[usize],
        cfg: &TrainConfig,
    ) -> Result<NodeId, RnnError> {
        let (n_u, n_y, t) = (model.n_inputs(), model.n_outputs(), cfg.window_len);
        check_dims(model, data)?;
        let bsz = starts.len();
        self.u_buf.clear();
        self.y_buf.clear();
        for k in 0..t {
            for &s in starts {
                if s + t > data.len() {
                    return Err(RnnError::TooShort {
                        what: "training window",
                        len: data.len(),
                        needed: s + t,
                    });
                }
                if !data.is_valid(s + k) {
                    return Err(RnnError::InvalidConfig {
                        field: "window start",
                        reason: format!("the window from {s} holds the missing sample {}", s + k),
                    });
                }
                self.u_buf.extend_from_slice(&data.u()[(s + k) * n_u..(s + k + 1) * n_u]);
                if k >= cfg.washout {
                    self.y_buf.extend_from_slice(&data.y()[(s + k) * n_y..(s + k + 1) * n_y]);
                }
            }
        }
        let window = WindowInputs::new(&self.u_buf, bsz, t, n_u)?;
        self.tape.begin(model.params());
        model.forward_window(&mut self.tape, &window, &mut self.outputs)?;
        if self.outputs.len() != t {
            return Err(shape_err("forward_window outputs", t, self.outputs.len()));
        }
        let mut loss = self.tape.mse(&self.outputs[cfg.washout..], &self.y_buf, None)?;
        if let (Some(w), Some(pen)) = (self.active_penalty(cfg, n_y)?, &self.penalty) {
            let n_p = pen.pairs.len();
            let m = self.tape.constant(n_y, n_p, &pen.matrix)?;
            let c = self.tape.constant(1, n_p, &pen.offset)?;
            self.hinges.clear();
            for &o in &self.outputs[cfg.washout..] {
                let v = self.tape.matmul(o, m)?;
                let v = self.tape.add(v, c)?;
                self.hinges.push(self.tape.relu(v)?);
            }
            self.zeros.clear();
            self.zeros.resize(self.hinges.len() * bsz * n_p, 0.0);
            let penalty = self.tape.mse(&self.hinges, &self.zeros, None)?;
            let w = self.tape.constant(1, 1, &[w])?;
            let weighted = self.tape.mul(penalty, w)?;
            loss = self.tape.add(loss, weighted)?;
        }
        Ok(loss)
    }

    /// The tape of the last mini-batch or evaluation.
    #[cfg(test)]
    pub(crate) fn tape(&self) -> &Tape {
        &self.tape
    }

    /// The mutable tape (tests run backward on a built loss).
    #[cfg(test)]
    pub(crate) fn tape_mut(&mut self) -> &mut Tape {
        &mut self.tape
    }

    /// The output nodes of the last forward pass, one per step.
    #[cfg(test)]
    pub(crate) fn outputs(&self) -> &[NodeId] {
        &self.outputs
    }

    /// Free-run simulation from a zero state over `data`; returns `(mse, fit)` over the steps
    /// after `washout` and leaves the predictions (row-major `T × n_y`) in `pred`.
    pub fn evaluate<M: TrainableModel>(
        &mut self,
        model: &M,
        data: &SeqData<'_>,
        washout: usize,
        pred: &mut Vec<f64>,
    ) -> Result<(f64, f64), RnnError> {
        check_dims(model, data)?;
        let n_y = model.n_outputs();
        if data.valid().is_some() {
            return self.evaluate_segments(model, data, washout, pred);
        }
        if data.len() <= washout {
            return Err(RnnError::TooShort {
                what: "validation data",
                len: data.len(),
                needed: washout + 1,
            });
        }
        self.free_run(model, data, pred)?;
        let (p, y) = (&pred[washout * n_y..], &data.y()[washout * n_y..]);
        Ok((mse(p, y), fit(y, p, n_y)?))
    }

    /// One free run of `model` from a zero state over the whole of `data`: the predictions
    /// (row-major `T × n_y`) replace the contents of `pred`.
    fn free_run<M: TrainableModel>(
        &mut self,
        model: &M,
        data: &SeqData<'_>,
        pred: &mut Vec<f64>,
    ) -> Result<(), RnnError> {
        let window = WindowInputs::new(data.u(), 1, data.len(), model.n_inputs())?;
        self.tape.begin(model.params());
        model.forward_window(&mut self.tape, &window, &mut self.outputs)?;
        pred.clear();
        for &o in &self.outputs {
            pred.extend_from_slice(self.tape.value(o));
        }
        if pred.len() != data.y().len() {
            return Err(shape_err("forward_window outputs", data.y().len(), pred.len()));
        }
        Ok(())
    }

    /// [`Trainer::evaluate`] on data with a mask: every run of valid samples longer than
    /// `washout` ([`SeqData::segments`]) runs free from a zero state; the MSE and the FIT are
    /// those of every run's samples after its washout, stacked. `pred` is `T × n_y` with NaN
    /// where nothing was predicted.
    fn evaluate_segments<M: TrainableModel>(
        &mut self,
        model: &M,
        data: &SeqData<'_>,
        washout: usize,
        pred: &mut Vec<f64>,
    ) -> Result<(f64, f64), RnnError> {
        let n_y = model.n_outputs();
        pred.clear();
        pred.resize(data.y().len(), f64::NAN);
        let (mut ys, mut ps) = (Vec::new(), Vec::new());
        let mut seg_pred = Vec::new();
        for r in data.segments().into_iter().filter(|r| r.len() > washout) {
            let part = data.slice(r.clone());
            self.free_run(model, &part, &mut seg_pred)?;
            pred[r.start * n_y..r.end * n_y].copy_from_slice(&seg_pred);
            ys.extend_from_slice(&part.y()[washout * n_y..]);
            ps.extend_from_slice(&seg_pred[washout * n_y..]);
        }
        if ys.is_empty() {
            return Err(RnnError::TooShort {
                what: "validation data without a missing sample (run)",
                len: data.segments().iter().map(|r| r.len()).max().unwrap_or(0),
                needed: washout + 1,
            });
        }
        Ok((mse(&ps, &ys), fit(&ys, &ps, n_y)?))
    }

    /// Trains `model` on `train`, validating on `val` each epoch; see the module doc.
    /// `progress` is called after every epoch. The model ends with the best epoch's
    /// parameters.
    pub fn train<M: TrainableModel>(
        &mut self,
        model: &mut M,
        train: &SeqData<'_>,
        val: &SeqData<'_>,
        cfg: &TrainConfig,
        progress: &mut dyn FnMut(&EpochRecord),
    ) -> Result<TrainReport, RnnError> {
        cfg.validate()?;
        check_dims(model, train)?;
        check_dims(model, val)?;
        self.active_penalty(cfg, model.n_outputs())?;
        self.check_frozen(model.params().n_values())?;
        if train.len() <= cfg.window_len {
            return Err(RnnError::TooShort {
                what: "training data",
                len: train.len(),
                needed: cfg.window_len + 1,
            });
        }
        if val.valid().is_none() && val.len() <= cfg.washout {
            return Err(RnnError::TooShort {
                what: "validation data",
                len: val.len(),
                needed: cfg.washout + 1,
            });
        }
        // Windows of valid samples only: without a mask these are all of 0..T - window_len,
        // and index i of the list is start i (the draws of unmasked data are unchanged).
        let admissible = train.window_starts(cfg.window_len);
        if admissible.is_empty() {
            return Err(RnnError::TooShort {
                what: "training data without a missing sample (window)",
                len: train.segments().iter().map(|r| r.len()).max().unwrap_or(0),
                needed: cfg.window_len + 1,
            });
        }
        let n_windows = cfg.windows_per_epoch.unwrap_or(train.len() / cfg.window_len).max(1);
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        let mut optimizer = Optimizer::new(cfg.optimizer, model.params().n_values());
        let mut best_params = model.params().values().to_vec();
        let (mut best_epoch, mut best_fit) = (0, f64::NEG_INFINITY);
        let mut history = Vec::with_capacity(cfg.epochs);
        let mut pred = Vec::new();
        let t_start = Instant::now();
        let mut stop = StopReason::MaxEpochs;
        for epoch in 1..=cfg.epochs {
            let t0 = Instant::now();
            let mut starts = std::mem::take(&mut self.starts);
            starts.clear();
            starts
                .extend((0..n_windows).map(|_| admissible[rng.random_range(0..admissible.len())]));
            let (mut loss_sum, mut weight) = (0.0, 0usize);
            for chunk in starts.chunks(cfg.batch_size) {
                let l = self.train_batch(model, &mut optimizer, train, chunk, cfg)?;
                loss_sum += l * chunk.len() as f64;
                weight += chunk.len();
            }
            self.starts = starts;
            let train_loss = loss_sum / weight as f64;
            if !train_loss.is_finite() {
                stop = StopReason::NonFiniteLoss;
                break;
            }
            let (val_loss, val_fit) = self.evaluate(model, val, cfg.washout, &mut pred)?;
            if val_fit > best_fit {
                best_fit = val_fit;
                best_epoch = epoch;
                best_params.copy_from_slice(model.params().values());
            }
            let rec = EpochRecord {
                epoch,
                train_loss,
                val_loss,
                val_fit,
                wall_s: t0.elapsed().as_secs_f64(),
                elapsed_s: t_start.elapsed().as_secs_f64(),
            };
            history.push(rec);
            progress(&rec);
            if let Some(p) = cfg.patience
                && epoch - best_epoch > p
            {
                stop = StopReason::EarlyStopped;
                break;
            }
        }
        if best_epoch > 0 {
            model.params_mut().values_mut().copy_from_slice(&best_params);
        }
        Ok(TrainReport { history, best_epoch, best_val_fit: best_fit, stop })
    }
}

/// [`Trainer::train`] with fresh buffers.
pub fn train<M: TrainableModel>(
    model: &mut M,
    train: &SeqData<'_>,
    val: &SeqData<'_>,
    cfg: &TrainConfig,
    progress: &mut dyn FnMut(&EpochRecord),
) -> Result<TrainReport, RnnError> {
    Trainer::new().train(model, train, val, cfg, progress)
}

/// The mean squared difference of the predictions `p` and the targets `y` (same length).
fn mse(p: &[f64], y: &[f64]) -> f64 {
    p.iter().zip(y).map(|(a, b)| (a - b) * (a - b)).sum::<f64>() / p.len() as f64
}

fn check_dims<M: TrainableModel>(model: &M, data: &SeqData<'_>) -> Result<(), RnnError> {
    if data.n_u != model.n_inputs() {
        return Err(shape_err("data inputs vs model", model.n_inputs(), data.n_u));
    }
    if data.n_y != model.n_outputs() {
        return Err(shape_err("data outputs vs model", model.n_outputs(), data.n_y));
    }
    Ok(())
}

#[cfg(test)]
mod frozen_tests;
#[cfg(test)]
mod mask_tests;
