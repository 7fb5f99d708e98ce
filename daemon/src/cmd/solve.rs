//! `starfix solve`.

use std::process::ExitCode;

/// Arguments of `starfix solve`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `starfix solve`.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("starfix solve: not built yet")
}
