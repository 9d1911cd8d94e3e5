//! The `cargo xtask` binary: everything lives in the library (`lib.rs`), see [`xtask::cli_main`].

fn main() -> std::process::ExitCode {
    xtask::cli_main()
}
