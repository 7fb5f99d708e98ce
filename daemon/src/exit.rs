//! Exit codes (sysexits.h, as CONTRACT requires) and the mapping from errors to them.

use std::process::ExitCode;

/// EX_CONFIG: a configuration error.
pub const EX_CONFIG: u8 = 78;

/// An error that names a configuration file, a key and what is wrong with it; exits 78.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {key}: {reason}")]
pub struct ConfigError {
    /// The configuration file (or `--option` for command-line values).
    pub file: String,
    /// The dotted key, e.g. `source[1].baud`.
    pub key: String,
    /// What is wrong.
    pub reason: String,
}

/// Prints `err` with its causes on stderr and returns the exit code it maps to.
pub fn report(prog: &str, err: &anyhow::Error) -> ExitCode {
    eprintln!("{prog}: error: {err:#}");
    if err
        .chain()
        .any(|c| c.downcast_ref::<ConfigError>().is_some())
    {
        ExitCode::from(EX_CONFIG)
    } else {
        ExitCode::from(1)
    }
}
