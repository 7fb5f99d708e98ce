//! Exit codes (sysexits.h, as docs/interface.md requires) and the mapping from errors to them: a
//! [`ConfigError`] anywhere in the chain is exit 78.

use std::process::ExitCode;

use pipeline::ConfigError;

/// EX_CONFIG: a configuration error.
pub const EX_CONFIG: u8 = 78;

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
