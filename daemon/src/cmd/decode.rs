//! `starfix decode`.

use std::process::ExitCode;

/// Arguments of `starfix decode`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `starfix decode`.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("starfix decode: not built yet")
}
