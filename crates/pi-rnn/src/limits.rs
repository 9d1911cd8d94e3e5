//! The sizes of a model configuration that set memory and time, with their limits
//! (`docs/formats.md` §5): checked by [`crate::ModelConfig::validate`] before any weight is
//! allocated.

use crate::error::{PiRnnError, config_err};

/// Largest hidden width of a GRU/LSTM layer (6 h² + 3 h weights: 6.3 M at 1024, 50 MB of
/// f64 with the optimiser's moments).
pub const MAX_HIDDEN: usize = 1024;
/// Most layers of a standard model.
pub const MAX_LAYERS: usize = 64;
/// Most load clusters of a PI model.
pub const MAX_CLUSTERS: usize = 10_000;
/// Largest order (lags) of an ARX or OE model per signal.
pub const MAX_LINEAR_ORDER: usize = 100;
/// Largest order of a state-space model.
pub const MAX_SS_ORDER: usize = 200;

/// `value` of `field` at most `limit`; `why` says what the size determines.
pub(crate) fn at_most(
    field: &'static str,
    value: usize,
    limit: usize,
    why: &'static str,
) -> Result<(), PiRnnError> {
    if value > limit {
        return Err(config_err(field, format!("{value} is above the limit {limit} ({why})")));
    }
    Ok(())
}
