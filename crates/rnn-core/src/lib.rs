//! `rnn-core`: recurrent state-space models that know nothing of heating networks.
//!
//! It trains recurrent models on sequences by truncated back-propagation through time and
//! hands the controller exact step Jacobians. Conventions are PyTorch's, so a model trained
//! here loads into `torch.nn.GRU`/`torch.nn.LSTM` (`docs/formats.md` §5 names) and gives the same
//! outputs; this is tested against golden values produced by PyTorch
//! (`tests/golden/make_golden.py`).
//!
//! # Entry types
//!
//! - [`Tape`]: reverse-mode autodiff over dense row-major f64 matrices (`[batch, features]`).
//! - [`Cell`] (GRU or LSTM layer) and [`Linear`] (read-out): usable on the tape (training)
//!   and in f64 with analytic Jacobians (control); parameters in a [`ParamStore`] under
//!   PyTorch names, serialised with [`ParamStore::to_safetensors_bytes`].
//! - [`TrainableModel`]: a model whose forward pass over a mini-batch of windows is built on a
//!   tape; [`Trainer`]/[`train`] run TBPTT with [`TrainConfig`] on [`SeqData`], optionally
//!   with the order penalty of [`OrderPenalty`] ([`Trainer::with_order_penalty`]).
//! - [`SequenceModel`]: the controller's view, `x(k+1) = f(x, u)`, `y = g(x, u)` with
//!   Jacobians [`StepJacobians`]; [`Scaled`] exposes a normalised model in physical units.
//! - [`StackedRnn`]: the standard stacked GRU/LSTM + linear head, implementing both traits.
//! - [`Normalization`], [`fit`] and [`r2`] (the `model.json` description of a model is
//!   `pi-rnn`'s, which builds every model kind from it).
//! - The linear baselines of the paper's comparison (`sec:results`): [`LagModel`] (ARX
//!   fitted by least squares, [`fit_arx`], with the order search [`identify_arx`]; OE from
//!   its equation-error estimate [`LagModel::oe_init`]) and [`LinearSs`] ([`LinearSs::init`]);
//!   OE and SS are trained on the simulation error by the same TBPTT trainer
//!   ([`refine`]). Both implement [`TrainableModel`] and [`SequenceModel`] with exact
//!   (constant) step Jacobians.
//!
//! # Equations
//!
//! GRU (`torch.nn.GRU`, gate rows r, z, n of `weight_ih_l{k}` `[3H, I]`, `weight_hh_l{k}` `[3H, H]`):
//!
//! ```text
//! r  = σ(W_ir u + b_ir + W_hr h + b_hr)
//! z  = σ(W_iz u + b_iz + W_hz h + b_hz)
//! n  = tanh(W_in u + b_in + r ⊙ (W_hn h + b_hn))
//! h' = (1 - z) ⊙ n + z ⊙ h
//! ```
//!
//! LSTM (`torch.nn.LSTM`, gate rows i, f, g, o, `[4H, ·]`), state `[h | c]`:
//!
//! ```text
//! (i, f, g, o) = (σ, σ, tanh, σ)(W_ih u + b_ih + W_hh h + b_hh)
//! c' = f ⊙ c + i ⊙ g,   h' = o ⊙ tanh(c')
//! ```
//!
//! Training loss on a mini-batch of B windows of T steps, over the steps after the washout,
//! with the optional physics-informed term (weight `w` = [`TrainConfig::physics_loss`], pairs
//! `(upper, lower)` of outputs that must satisfy `y_upper ≥ y_lower` in physical units,
//! `y = mean + std · ŷ` with the caller's statistics; absent or `w = 0`: the plain MSE):
//!
//! ```text
//! L = Σ (ŷ - ŷ_data)² / (B (T - washout) n_y) + w Σ relu(y_lower - y_upper)² / (B (T - washout) n_pairs)
//! ```
//!
//! Stacked: layer l > 0 takes `h'` of layer l-1 of the same step; `y_k = W_o h'_L + b_o`.
//! Initialisation as PyTorch: every cell parameter from U(-1/√H, 1/√H), the head from
//! U(-1/√H, 1/√H) (kaiming-uniform with a = √5), drawn from a seeded `ChaCha8Rng`.
//! As a state-space model the state before step k is `h_{k-1}` of all layers, so
//! `D = dy/du ≠ 0`.
//!
//! Linear baselines (signals normalised as for the RNNs; `m = nk + nb − 1`):
//!
//! ```text
//! ARX:  y(k) = Σ_{i=1..na} A_i y(k−i) + Σ_{j=nk..nk+nb−1} B_j u(k−j) + c
//! OE:   w_j(k) = −Σ_{l=1..nf} f_jl w_j(k−l) + Σ_i Σ_{m=nk..nk+nb−1} b_jim u_i(k−m),
//!       y_j(k) = w_j(k) + c_j          (y_j = Σ_i B_ji(q)/F_j(q) u_i + c_j, one per output)
//! SS:   x(k+1) = A x(k) + B u(k) + b_x,   y(k) = C x(k) + D u(k) + b_y
//! ```
//!
//! ARX and OE take the companion state `x(k) = [v(k−1); …; v(k−na); u(k−1); …; u(k−m)]`
//! (`v = y` for ARX, `w` for OE), so their step Jacobians are their coefficients. The ARX
//! least squares and the ridge are documented in the `linear` module ([`fit_arx`]).
//!
//! # Tape design
//!
//! An arena `Vec<Node>` indexed by [`NodeId`] (`u32`), one flat value buffer and one flat
//! gradient buffer; a closed `Op` enum (matmul, matmul by a transpose, linear, add/sub/mul with
//! row broadcasting, one-minus, sigmoid, tanh, relu, concat, slice, sum, masked MSE, and fused
//! GRU and LSTM steps with hand-written backward); each op's adjoint rule beside its forward,
//! in the tape's module of its family, with its derivative in its doc, and
//! [`Tape::backward`] one `match` that dispatches on the op. Parameters are leaves `0..n`
//! ([`Tape::begin`]), so the parameter gradient is one contiguous slice in the
//! [`ParamStore`]'s layout ([`Tape::param_grads`]). Values a fused op saves for its backward
//! pass live in a separate arena, so zeroing gradients touches values only. [`Tape::reset`]
//! truncates without freeing, so a reused tape stops allocating after its largest window.
//! No second-order gradients.
//!
//! Precision is f64 throughout: one code path for training and Jacobians, and the golden
//! tests agree with PyTorch float64 to 1e-12. Matrix products go through faer (`Par::Seq`);
//! a hand-written blocked loop was faster in isolation on 16×27×9 but not over a whole epoch,
//! see the `kernels` module. `tanh` is evaluated as `1 - 2/(e^{2x}+1)` (libm's `tanh` was a
//! fifth of the epoch in a profile); the golden tests bound its error.
//!
//! # Speed
//!
//! `cargo bench -p rnn-core --bench main -- epoch` runs one epoch of `cargo xtask train` with
//! the committed GRU54 and GRU30 configs on the AROMA data; `docs/training.md` ("Epoch
//! benchmarks and training") has its numbers and the PyTorch comparison
//! (`crates/rnn-core/examples/pytorch_gru_epoch.py`).
//!
//! Parallelism: the trainer is single-threaded. Splitting a mini-batch of 16 across two
//! threads would halve the already tiny products (16 × 9 by 9 × 27) and add a gradient
//! reduction per batch; independent trainings are embarrassingly parallel instead, so the
//! caller runs seeds in parallel (one [`Trainer`] per thread; bench `epoch_2seeds_2threads`).
//!
//! # Example
//!
//! ```
//! use rnn_core::{CellKind, SeqData, SequenceModel, StackedDims, StackedRnn, StepJacobians, TrainConfig, train};
//!
//! // y(k) = 0.5 u(k) + 0.5 y(k-1)-like data, 1 input, 1 output.
//! let u: Vec<f64> = (0..400).map(|k| if (k / 20) % 2 == 0 { 1.0 } else { -1.0 }).collect();
//! let mut y = vec![0.0; 400];
//! for k in 1..400 { y[k] = 0.5 * y[k - 1] + 0.5 * u[k - 1]; }
//! let tr = SeqData::new("train", &u[..300], &y[..300], 1, 1)?;
//! let va = SeqData::new("val", &u[300..], &y[300..], 1, 1)?;
//! let mut model = StackedRnn::new(CellKind::Gru, StackedDims { n_u: 1, hidden: 4, layers: 1, n_y: 1 }, 7)?;
//! let cfg = TrainConfig { epochs: 3, window_len: 50, washout: 5, batch_size: 4, ..TrainConfig::default() };
//! let report = train(&mut model, &tr, &va, &cfg, &mut |_epoch| {})?;
//! assert_eq!(report.history.len(), 3);
//! let csv = report.history_csv();
//! assert!(csv.starts_with("epoch,train_loss"));
//!
//! // The controller's view: one step with its Jacobians A, B, C, D.
//! let dims = model.dims();
//! let (x, mut x_next, mut out) = (vec![0.0; dims.n_x], vec![0.0; dims.n_x], vec![0.0; dims.n_y]);
//! let mut jac = StepJacobians::zeros(dims);
//! let mut scratch = vec![0.0; model.scratch_len()];
//! model.step_jacobians(&x, &[1.0], &mut x_next, &mut out, &mut jac, &mut scratch);
//! assert_eq!(jac.a.nrows(), 4);
//! # Ok::<(), rnn_core::RnnError>(())
//! ```

#[cfg(any(test, feature = "bench"))]
pub mod bench_support;
mod cells;
mod error;
mod kernels;
mod linear;
mod metrics;
mod model;
mod norm;
mod params;
mod stacked;
mod tape;
mod train;

pub use cells::{Cell, CellKind, Linear};
pub use error::RnnError;
pub use linear::{
    ArxGrid, ArxOrders, ArxTrial, LagKind, LagModel, LinearSs, OeOrders, SsOrder, fit_arx,
    free_run_fit, identify_arx, refine,
};
pub use metrics::{fit, r2};
pub use model::{
    ModelDims, SequenceModel, StepJacobians, Tangents, axpy, madd_rows, tangent_mismatch,
};
pub use norm::{Normalization, Scaled};
pub use params::{ParamId, ParamStore};
pub use stacked::{StackedDims, StackedRnn};
pub use tape::{NodeId, Tape};
pub use train::{
    EpochRecord, Optimizer, OptimizerConfig, OrderPenalty, PhysicsLossConfig, SeqData, StopReason,
    TrainConfig, TrainReport, TrainableModel, Trainer, WindowInputs, clip_grad_norm, train,
};

#[cfg(test)]
mod tests;
