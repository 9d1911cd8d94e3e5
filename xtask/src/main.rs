//! `cargo xtask`: the single orchestrator of the workspace (CONTRACT §3).
//!
//! Only this crate reads and writes files; the library crates take text and data and return
//! values. Each command lives in its own module with a `run` function. On bad input a
//! command returns an error; `main` prints it as one `error: …` line and exits with code 1.

#![allow(clippy::print_stdout)]

mod ci;
mod figures;
mod fsutil;
mod graph;
mod reproduce;
#[cfg(test)]
mod tidy;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// District heating: network graphs, plant simulation, PI-RNN identification and NMPC.
#[derive(Parser)]
#[command(name = "cargo xtask", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Runs the checks of CI, cheapest first: fmt, clippy, tests, docs.
    Ci(ci::CiArgs),
    /// Validates a network description and prints its nodes, edges, inlet sets, distances and
    /// reduced graph (text, `--json` or `--dot`).
    Graph(graph::GraphArgs),
    /// Every experiment of the paper, `docs/results.md` and `docs/figures/` (resumable).
    ReproducePaper(reproduce::ReproduceArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Ci(args) => ci::run(args),
        Command::Graph(args) => graph::run(args),
        Command::ReproducePaper(args) => reproduce::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            // One line: the causes joined, outermost first.
            let msg = err.chain().map(|c| c.to_string()).collect::<Vec<_>>().join(": ");
            eprintln!("error: {msg}");
            ExitCode::FAILURE
        }
    }
}
