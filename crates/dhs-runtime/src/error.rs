//! [`RuntimeError`]: what stops the runtime (an invalid tag map, a model that does not fit the
//! tags, a state store that cannot persist); faults of a cycle are not errors but statuses of
//! the cycle's record.

/// An error that stops the runtime. Faults of the plant's data, of the connection or of a solve
/// are handled inside a cycle and reported in its [`crate::CycleRecord`].
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RuntimeError {
    /// The runtime TOML does not parse (syntax, unknown or missing field, wrong type).
    #[error("{}{message}", line.map_or(String::new(), |l| format!("line {l}: ")))]
    Toml {
        /// 1-based line of the offending entry, when the parser knows it.
        line: Option<usize>,
        /// The parser's message.
        message: String,
    },
    /// A field of the runtime TOML is out of range or inconsistent.
    #[error("field `{field}`: {reason}")]
    Field {
        /// The field (dotted path, e.g. `modes.hold_cycles`).
        field: String,
        /// Why it is invalid.
        reason: String,
    },
    /// The controller, scenario or model could not be set up.
    #[error(transparent)]
    Control(#[from] dhs_control::ControlError),
    /// The state could not be persisted: the runtime stops rather than act on a state it
    /// could not save.
    #[error("state store: {reason}")]
    Store {
        /// What the store reported.
        reason: String,
    },
    /// The plant emulator failed (a simulator error, an invalid fault file).
    #[error("emulator: {reason}")]
    Emulator {
        /// What failed.
        reason: String,
    },
}

pub(crate) fn field_err(field: &str, reason: impl Into<String>) -> RuntimeError {
    RuntimeError::Field { field: field.to_string(), reason: reason.into() }
}
