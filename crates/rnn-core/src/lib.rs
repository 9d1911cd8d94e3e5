//! `rnn-core`: recurrent state-space models that know nothing of heating networks.
//!
//! CRATE_DOC_PLACEHOLDER

mod cells;
mod error;
mod kernels;
mod metrics;
mod model;
mod model_file;
mod norm;
mod params;
mod stacked;
mod tape;
mod train;

pub use cells::{Cell, CellKind, Linear};
pub use error::RnnError;
pub use metrics::{fit, r2};
pub use model::{ModelDims, SequenceModel, StepJacobians};
pub use model_file::{MODEL_FORMAT, ModelFile, ModelKind, SubnetSpec, load_standard};
pub use norm::{Normalization, Scaled};
pub use params::{ParamId, ParamStore};
pub use stacked::{StackedDims, StackedRnn};
pub use tape::{NodeId, Tape};
pub use train::{
    EpochRecord, OptimizerConfig, Optimizer, SeqData, StopReason, TrainConfig, TrainReport, TrainableModel, Trainer,
    WindowInputs, clip_grad_norm, train,
};

#[cfg(test)]
mod tests;
