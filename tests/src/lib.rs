//! End-to-end tests of the workspace live in `tests/it/`; this library is empty on purpose.
//!
//! Closed loops (plant simulator + identified model + controller) are assembled only here and
//! in `xtask`, never inside a library crate (see `ARCHITECTURE.md`).
