//! [`ControlError`]: invalid scenario, day profile or model wiring, and errors of the layers
//! below (plant, controller, observer, model file) with the sample they happened at.

/// An invalid input of a closed-loop day, or an error of a layer below.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ControlError {
    /// The scenario TOML does not parse (syntax, unknown or missing field, wrong type).
    #[error("{}{message}", line.map_or(String::new(), |l| format!("line {l}: ")))]
    Toml {
        /// 1-based line of the offending entry, when the parser knows it.
        line: Option<usize>,
        /// The parser's message.
        message: String,
    },
    /// A scenario field is out of range or inconsistent with another.
    #[error("field `{field}`: {reason}")]
    Field {
        /// The field (dotted path, e.g. `nmpc.tau_s`).
        field: String,
        /// Why it is invalid.
        reason: String,
    },
    /// The day profile CSV is malformed; `row` is the 1-based data row (below the header).
    #[error("{}{reason}", row.map_or(String::new(), |r| format!("row {r}: ")))]
    Day {
        /// The offending data row, if any.
        row: Option<usize>,
        /// What is wrong.
        reason: String,
    },
    /// The model does not fit the network or the scenario (signals, sample time).
    #[error("model: {reason}")]
    Model {
        /// What does not fit.
        reason: String,
    },
    /// The plant simulator failed at a sample.
    #[error("plant at {phase} sample {sample}: {source}")]
    Plant {
        /// `pre-run` or `test-day`.
        phase: &'static str,
        /// 0-based sample of that phase.
        sample: usize,
        /// The simulator's error.
        source: dhs_sim::SimError,
    },
    /// The plant could not be built or initialised.
    #[error("plant: {0}")]
    PlantSetup(dhs_sim::SimError),
    /// The controller or observer rejected its data.
    #[error("NMPC{}: {source}", sample.map_or(String::new(), |s| format!(" at sample {s}")))]
    Nmpc {
        /// 0-based sample of the test day, if the error happened during it.
        sample: Option<usize>,
        /// The controller's error.
        source: nmpc::NmpcError,
    },
    /// A policy's decision cannot be applied.
    #[error("policy at sample {sample}: {reason}")]
    Policy {
        /// 0-based sample of the test day.
        sample: usize,
        /// What is wrong with the decision.
        reason: String,
    },
    /// A saved controller state does not fit the controller (`ControllerState`).
    #[error("controller state: {reason}")]
    State {
        /// What does not fit.
        reason: String,
    },
    /// The demand forecaster of `forecast.kind = "model"` could not be fitted or issue a
    /// forecast.
    #[error("demand forecaster: {0}")]
    Forecast(#[from] crate::forecaster::ForecastError),
    /// The model directory could not be read.
    #[error("model file: {0}")]
    ModelFile(#[from] pi_rnn::PiRnnError),
}

pub(crate) fn field_err(field: impl Into<String>, reason: impl Into<String>) -> ControlError {
    ControlError::Field { field: field.into(), reason: reason.into() }
}
