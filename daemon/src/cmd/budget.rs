//! `starfix budget`.

use std::process::ExitCode;

/// Arguments of `starfix budget`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `starfix budget`.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("starfix budget: not built yet")
}
