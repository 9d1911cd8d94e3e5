//! The user commands of `cargo xtask` (`docs/formats.md` §3) and the file I/O they share.
//!
//! A runner-level crate: it reads and writes files, and only the runner (`xtask`, which holds
//! the command line and the paper's study) and the test crates depend on it. Each command is a
//! module with its clap `Args` type and a `run` function that returns an error on bad input;
//! the runner's `cli_main` dispatches to them and prints the error as one `error: …` line
//! ([`fsutil::error_line`]). The library crates below do the work on values: this crate turns
//! files into their inputs and their results into files (atomically, [`fsutil::write_atomic`]).

#![allow(clippy::print_stdout)]

pub mod control;
pub mod csvio;
pub mod demand;
pub mod evaluate;
pub mod export;
pub mod figures;
pub mod forecast;
pub mod fsutil;
pub mod generate_data;
pub mod generate_network;
pub mod graph;
pub mod hash;
pub mod history;
pub mod import;
pub mod predict;
pub mod simulate;
#[cfg(any(test, feature = "test-support"))]
pub mod test_support;
pub mod train;
