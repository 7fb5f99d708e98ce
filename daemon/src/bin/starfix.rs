//! `starfix`: the offline tools.

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use daemon::cmd;

/// starfix tools: solve recordings, budget errors, decode, simulate, replay, and watch a
/// running starfixd (pipe, monitor).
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
    /// A session (faces adjusted, the tilt bias estimated) from logged fixes.
    Session(cmd::session::Args),
    /// Print a running starfixd's stream as NDJSON on stdout (like gpspipe).
    Pipe(cmd::pipe::Args),
    /// A live terminal view of a running starfixd (like cgps).
    Monitor(cmd::monitor::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Solve(a) => cmd::solve::run(a),
        Command::Budget(a) => cmd::budget::run(a),
        Command::Decode(a) => cmd::decode::run(a),
        Command::Simulate(a) => cmd::simulate::run(a),
        Command::Replay(a) => cmd::replay::run(a),
        Command::Session(a) => cmd::session::run(a),
        Command::Pipe(a) => cmd::pipe::run(a),
        Command::Monitor(a) => cmd::monitor::run(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => daemon::exit::report("starfix", &e),
    }
}
