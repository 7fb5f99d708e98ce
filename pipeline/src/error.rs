//! The error every configuration problem becomes: it names the file, the key and what is
//! wrong, and the binaries map it to exit 78 (EX_CONFIG, as docs/interface.md requires).

/// An error that names a configuration file, a key and what is wrong with it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{file}: {key}: {reason}")]
pub struct ConfigError {
    /// The configuration file (or `--option` for command-line values).
    pub file: String,
    /// The dotted key, e.g. `source[1].baud`.
    pub key: String,
    /// What is wrong.
    pub reason: String,
}
