//! `starfix replay`.

use std::process::ExitCode;

/// Arguments of `starfix replay`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `starfix replay`.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("starfix replay: not built yet")
}
