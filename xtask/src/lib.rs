//! `cargo xtask`: the single orchestrator of the workspace (`docs/formats.md` §3).
//!
//! Only the runner level reads and writes files; the library crates take text and data and
//! return values. Each user command lives in its own module of `dhs_cli` with its options and
//! a `run` function, the studies (`reproduce-paper`, `merge`) are `dhs_study`'s; the runtime
//! commands and `ci` are this crate's. On bad input a command returns an error; [`cli_main`] prints it as
//! one `error: …` line and exits with code 1. The binary (`main.rs`) only calls
//! [`cli_main`]; the library exists so that the end-to-end tests of `tests/` can run the
//! command line and [`reproduce_paper`] on their own study.

#![allow(clippy::print_stdout)]

mod ci;
mod runtime_day;
mod serve;
#[cfg(test)]
mod tidy;

// The user commands and their file helpers are `dhs_cli`'s; imported under their module
// names, they are `crate::csvio`, `crate::control`, … to the study and the runtime commands.
use dhs_cli::{
    control, csvio, demand, evaluate, export, forecast, fsutil, generate_data, generate_network,
    graph, import, predict, simulate, train,
};

use std::process::ExitCode;

use clap::{Parser, Subcommand};

use dhs_study as reproduce;
pub use dhs_study::{ReproduceArgs, Shard, StalePolicy, merge_results, reproduce_paper};

/// District heating: network graphs, plant simulation, PI-RNN identification and NMPC.
#[derive(Parser)]
#[command(name = "cargo xtask", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Validates a network description and prints its nodes, edges, inlet sets, distances and
    /// reduced graph (text, `--json` or `--dot`).
    Graph(graph::GraphArgs),
    /// A network TOML from a DHNx CSV folder or a GeoJSON file, assumptions commented
    /// (`docs/formats.md` §3).
    Import(import::ImportArgs),
    /// The network as GeoJSON for a GIS viewer, optionally with a steady state of the plant
    /// (`docs/formats.md` §3).
    Export(export::ExportArgs),
    /// Plant simulation driven by an input CSV (`docs/formats.md` §3, §4).
    Simulate(simulate::SimulateArgs),
    /// A synthetic district network (trunk, streets, service pipes, rings), sized by design
    /// flow (`docs/formats.md` §3).
    GenerateNetwork(generate_network::GenerateNetworkArgs),
    /// Hourly heat demand of every load over days of a weather file (BDEW standard load
    /// profiles), as a multi-day profile with `T_out` and `T_ground`, and `<out>.meta.json`.
    Demand(demand::DemandArgs),
    /// Backtest of the day-ahead demand forecaster on an hourly history (or a `demand`
    /// profile): MAPE of the network total per lead hour and per load, with and without
    /// weather input (`docs/formats.md` §15).
    Forecast(forecast::ForecastArgs),
    /// MPRBS identification data set, its summary and `<out>.meta.json`.
    GenerateData(generate_data::GenerateDataArgs),
    /// Trains a PI-GRU/PI-LSTM or a standard GRU/LSTM (`docs/formats.md` §3, §5); several seeds in
    /// parallel.
    Train(train::TrainArgs),
    /// Prints the free-run metrics JSON of a trained model on a data split (`docs/formats.md` §6).
    Evaluate(evaluate::EvaluateArgs),
    /// Free-run model simulation over an input CSV (`docs/formats.md` §3, §4).
    Predict(predict::PredictArgs),
    /// The closed-loop day: rule-based or NMPC on the plant (`docs/formats.md` §3, §6).
    Control(control::ControlArgs),
    /// Every experiment of the paper, its results document and figures (resumable; the full
    /// profile writes `docs/`, the quick one `OUT/docs/`).
    ReproducePaper(reproduce::ReproduceArgs),
    /// The runtime beside a SCADA in lock-step with the in-memory plant emulator, with
    /// injected faults or the built-in fault matrix (docs/runtime.md).
    RuntimeDay(runtime_day::RuntimeDayArgs),
    /// The runtime as a long-running process: OPC UA client, JSON-lines log, state file,
    /// `/health` and `/metrics` (docs/runtime.md).
    Serve(serve::ServeArgs),
    /// The plant as an OPC UA server with the runtime's tag map, faster than real time, with
    /// injected faults (docs/runtime.md).
    Emulate(serve::EmulateArgs),
    /// Combines the results directories of `reproduce-paper --shard i/n` runs.
    Merge(reproduce::merge::MergeArgs),
    /// Runs the checks of CI (the command lines of `.ci/run`), cheapest first: fmt, clippy,
    /// tests, docs, the library example, the quick profiles.
    Ci(ci::CiArgs),
}

/// Parses the command line, runs the command and turns an error into one `error: …` line on
/// stderr and exit code 1.
pub fn cli_main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Graph(args) => graph::run(args),
        Command::Import(args) => import::run(args),
        Command::Export(args) => export::run(args),
        Command::Control(args) => control::run(args),
        Command::Simulate(args) => simulate::run(args),
        Command::Demand(args) => demand::run(args),
        Command::Forecast(args) => forecast::run(args),
        Command::GenerateData(args) => generate_data::run(args),
        Command::GenerateNetwork(args) => generate_network::run(args),
        Command::Train(args) => train::run(args),
        Command::Evaluate(args) => evaluate::run(args),
        Command::Predict(args) => predict::run(args),
        Command::ReproducePaper(args) => reproduce::reproduce_paper(args),
        Command::Merge(args) => reproduce::merge::run(args),
        Command::RuntimeDay(args) => runtime_day::run(args),
        Command::Serve(args) => serve::run_serve(args),
        Command::Emulate(args) => serve::run_emulate(args),
        Command::Ci(args) => ci::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {}", fsutil::error_line(&err));
            ExitCode::FAILURE
        }
    }
}
