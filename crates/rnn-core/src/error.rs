//! The error type of `rnn-core`.

/// Errors of `rnn-core`: bad shapes, bad data, bad configurations and bad parameter files.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RnnError {
    /// Two shapes that must agree do not.
    #[error("{op}: shape mismatch, expected {expected}, got {got}")]
    ShapeMismatch {
        /// The operation or entry point that found the mismatch.
        op: &'static str,
        /// The expected shape or length, written out.
        expected: String,
        /// The shape or length that was given.
        got: String,
    },
    /// A data value is NaN or infinite.
    #[error("{what}: non-finite value at row {row}, column {col}")]
    NonFinite {
        /// Which data set (for example "train.u").
        what: &'static str,
        /// Row (time step) of the bad value.
        row: usize,
        /// Column (signal) of the bad value.
        col: usize,
    },
    /// A configuration field is out of range.
    #[error("invalid config field `{field}`: {reason}")]
    InvalidConfig {
        /// Field name.
        field: &'static str,
        /// Why it is invalid.
        reason: String,
    },
    /// A data set is too short for the requested operation.
    #[error("{what}: {len} samples is too short, need at least {needed}")]
    TooShort {
        /// Which data set.
        what: &'static str,
        /// Its length in samples.
        len: usize,
        /// The minimum length.
        needed: usize,
    },
    /// A parameter that should be present is missing, or an unexpected one is present.
    #[error("parameter `{name}`: {reason}")]
    Param {
        /// PyTorch-style parameter name.
        name: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The safetensors container could not be read or written.
    #[error("safetensors: {0}")]
    SafeTensors(#[from] safetensors::SafeTensorError),
}

/// Builds a [`RnnError::ShapeMismatch`].
pub(crate) fn shape_err(
    op: &'static str,
    expected: impl std::fmt::Display,
    got: impl std::fmt::Display,
) -> RnnError {
    RnnError::ShapeMismatch { op, expected: expected.to_string(), got: got.to_string() }
}
