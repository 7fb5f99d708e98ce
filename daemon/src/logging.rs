//! Logging through `tracing`: to the journal when run by systemd (`JOURNAL_STREAM` set and
//! the journald socket reachable), plain text on stderr otherwise. Never on stdout, which
//! carries fixes. The level comes from `RUST_LOG` (default `info`).

use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::EnvFilter;

/// Where logs went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sink {
    /// systemd's journal (structured fields).
    Journald,
    /// Plain text on stderr.
    Stderr,
}

/// Installs the global subscriber; a second call does nothing.
pub fn init() -> Sink {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    if std::env::var_os("JOURNAL_STREAM").is_some() {
        match tracing_journald::layer() {
            Ok(layer) => {
                let _ = tracing_subscriber::registry()
                    .with(filter)
                    .with(layer.with_syslog_identifier("starfixd".into()))
                    .try_init();
                return Sink::Journald;
            }
            Err(e) => eprintln!("starfixd: journald unavailable ({e}); logging to stderr"),
        }
    }
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
    Sink::Stderr
}
