//! `starfix`: the offline tools.

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use daemon::cmd;

/// starfix tools: solve recordings, budget errors, decode, simulate and replay.
#[derive(Debug, Parser)]
#[command(name = "starfix", version = daemon::LONG_VERSION, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Solve fixes from the `replay` recordings of a rig configuration (NDJSON on stdout).
    Solve(cmd::solve::Args),
    /// The error budget per source, analytic and by Monte Carlo.
    Budget(cmd::budget::Args),
    /// Decode a recording of one protocol and print each frame as JSON.
    Decode(cmd::decode::Args),
    /// Simulate a rig and write recordings, `rig.toml` and `truth.json`.
    Simulate(cmd::simulate::Args),
    /// Play recordings onto a CAN interface, pty or serial port, paced.
    Replay(cmd::replay::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Solve(a) => cmd::solve::run(a),
        Command::Budget(a) => cmd::budget::run(a),
        Command::Decode(a) => cmd::decode::run(a),
        Command::Simulate(a) => cmd::simulate::run(a),
        Command::Replay(a) => cmd::replay::run(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => daemon::exit::report("starfix", &e),
    }
}
