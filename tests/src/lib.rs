//! End-to-end tests of the workspace live in `tests/it/`; this library is empty on purpose.
//!
//! Closed loops (plant simulator + identified model + controller) are assembled by the
//! `dhs-control` crate; the tests here call it (see `ARCHITECTURE.md`).
