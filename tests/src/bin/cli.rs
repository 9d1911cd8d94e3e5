//! The `cargo xtask` command line (`xtask::cli_main`, as `xtask/src/main.rs` runs it) as a
//! binary of this crate, so that the tests of `it/` run the real command line in a process of
//! its own (`CARGO_BIN_EXE_cli`): exit codes, stderr and panics as a user sees them.

fn main() -> std::process::ExitCode {
    xtask::cli_main()
}
