//! `rnn-core`: recurrent state-space models that know nothing of heating networks.
//!
//! It will hold (issue "rnn-core"): a reverse-mode autodiff tape, GRU and LSTM cells with the
//! conventions of `torch.nn.GRU` / `torch.nn.LSTM`, Adam and RMSProp, the truncated-BPTT
//! trainer, safetensors I/O, and analytic step Jacobians. Its public contract with the
//! controller is the [`SequenceModel`] trait.

mod model;

pub use model::{ModelDims, SequenceModel, StepJacobians};
