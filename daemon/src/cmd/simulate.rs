//! `starfix simulate`.

use std::process::ExitCode;

/// Arguments of `starfix simulate`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `starfix simulate`.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("starfix simulate: not built yet")
}
