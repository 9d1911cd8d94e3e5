//! [`NmpcError`]: invalid configuration or per-solve data. Solver outcomes (iteration limit,
//! failed QP, time budget) are statuses ([`crate::SolveStatus`]), not errors.

/// An invalid configuration, signal map or per-solve data.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum NmpcError {
    /// A configuration field is out of range.
    #[error("invalid config field `{field}`: {reason}")]
    InvalidConfig {
        /// The offending field.
        field: &'static str,
        /// Why it is invalid.
        reason: String,
    },
    /// A vector or the model has the wrong size.
    #[error("dimension mismatch in {what}: expected {expected}, got {got}")]
    DimensionMismatch {
        /// What was measured.
        what: &'static str,
        /// Expected size.
        expected: usize,
        /// Actual size.
        got: usize,
    },
    /// A value is NaN or infinite.
    #[error("non-finite value in {what} at index {index}")]
    NonFinite {
        /// The offending input.
        what: &'static str,
        /// Flat index of the first non-finite entry.
        index: usize,
    },
    /// A signal index is outside the model's input or output vector.
    #[error("signal index {what} = {index} out of range (length {len})")]
    SignalIndex {
        /// The signal.
        what: &'static str,
        /// The index.
        index: usize,
        /// The vector length.
        len: usize,
    },
    /// Two signals share one input.
    #[error("signal index {what} = {index} used twice")]
    DuplicateSignal {
        /// The signal.
        what: &'static str,
        /// The index.
        index: usize,
    },
    /// A signal the problem needs is not among the model's names.
    #[error("signal `{name}` not found among the model's inputs/outputs")]
    MissingSignal {
        /// The missing name.
        name: String,
    },
    /// A model input name that is neither `T0s` nor `P_<id>`.
    #[error("model input `{name}` is neither T0s nor a demand P_<id>")]
    UnknownSignal {
        /// The name.
        name: String,
    },
}
