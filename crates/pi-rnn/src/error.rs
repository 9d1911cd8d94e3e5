//! The error type of `pi-rnn`.

use rnn_core::RnnError;

/// Errors of `pi-rnn`: bad model configurations, data that do not fit the model or the
/// network, and model files whose wiring is inconsistent.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PiRnnError {
    /// An error of the recurrent-network layer (shapes, parameters, safetensors).
    #[error(transparent)]
    Rnn(#[from] RnnError),
    /// `model.json` could not be parsed or written.
    #[error("model.json: {0}")]
    Json(#[from] serde_json::Error),
    /// `model.json` parsed but a field is invalid.
    #[error("model.json field `{field}`: {reason}")]
    ModelFile {
        /// Field name.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// A model or split configuration field is invalid.
    #[error("invalid config field `{field}`: {reason}")]
    Config {
        /// Field name.
        field: &'static str,
        /// Why it is invalid.
        reason: String,
    },
    /// A signal the model needs is not a column of the data.
    #[error("missing data column `{name}`")]
    MissingColumn {
        /// Column name.
        name: String,
    },
    /// The data table is malformed (ragged rows, non-finite values, too few rows).
    #[error("data: {reason}")]
    Data {
        /// What is wrong.
        reason: String,
    },
    /// A row of the data (CSV text or table) is invalid: unreadable, ragged, not a finite
    /// number, or off the uniform `time_s` grid.
    #[error("{}", csv_message(*row, column.as_deref(), reason))]
    Csv {
        /// Data row, 1-based below the header (0: the header itself).
        row: usize,
        /// The column, when one is at fault.
        column: Option<String>,
        /// What is wrong.
        reason: String,
    },
    /// The loads of the network and the load columns of the data differ.
    #[error("the network's loads {network:?} do not match the data's loads {data:?}")]
    LoadMismatch {
        /// Load ids of the network, ascending.
        network: Vec<u32>,
        /// Load ids found in the data columns (`P_<id>`), ascending.
        data: Vec<u32>,
    },
    /// `train --init-from`: the old model cannot start the new one (its kind, or nothing
    /// matches; `adapt` module doc).
    #[error("--init-from: {reason}")]
    Adapt {
        /// Why.
        reason: String,
    },
    /// A sub-network input of `model.json` cannot be resolved.
    #[error("model.json subnet `{prefix}`, input `{input}`: {reason}")]
    Wiring {
        /// Prefix of the sub-network.
        prefix: String,
        /// The input or output signal name.
        input: String,
        /// What is wrong.
        reason: String,
    },
}

fn csv_message(row: usize, column: Option<&str>, reason: &str) -> String {
    let at = if row == 0 { "header".to_string() } else { format!("row {row}") };
    match column {
        Some(c) => format!("{at}: column `{c}`: {reason}"),
        None => format!("{at}: {reason}"),
    }
}

pub(crate) fn config_err(field: &'static str, reason: impl Into<String>) -> PiRnnError {
    PiRnnError::Config { field, reason: reason.into() }
}
