//! The one content hash of the runner level: SHA-256 over length-prefixed fields, from the
//! study engine (`study_runner::hash_hex`), which also keys the units of `reproduce-paper`.

pub use study_runner::hash_hex;
