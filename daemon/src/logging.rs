//! Logging through `tracing`: to the journal when run by systemd (`JOURNAL_STREAM` set and
//! the journald socket reachable), text on stderr otherwise. Never on stdout, which carries
//! fixes. The level comes from `RUST_LOG` (default `info`).
//!
//! On stderr, colour (ANSI escapes) only when stderr is a terminal, and never when `NO_COLOR`
//! is set to a non-empty value (<https://no-color.org>) or `TERM` is `dumb`: a log redirected
//! to a file or a pipe, or read by a tool, is plain text.

use std::ffi::OsStr;
use std::io::IsTerminal;

use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::EnvFilter;

/// Where logs went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sink {
    /// systemd's journal (structured fields).
    Journald,
    /// Text on stderr; `colour` says whether it carries ANSI colour.
    Stderr {
        /// ANSI colour escapes on.
        colour: bool,
    },
}

/// Whether to colour the log: only on a terminal, and not when `NO_COLOR` is non-empty
/// (no-color.org: "when present and not an empty string") or `TERM=dumb`.
pub fn colour(stderr_is_terminal: bool, no_color: Option<&OsStr>, term: Option<&OsStr>) -> bool {
    stderr_is_terminal && no_color.is_none_or(OsStr::is_empty) && term.is_none_or(|t| t != "dumb")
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
    let colour = colour(
        std::io::stderr().is_terminal(),
        std::env::var_os("NO_COLOR").as_deref(),
        std::env::var_os("TERM").as_deref(),
    );
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(colour)
        .with_target(false)
        .try_init();
    Sink::Stderr { colour }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colour_only_on_a_terminal_without_no_color() {
        let s = |v: &'static str| Some(OsStr::new(v));
        assert!(colour(true, None, s("xterm-256color")));
        assert!(colour(true, None, None));
        // Off a terminal (a file, a pipe, the journal's stream): never.
        assert!(!colour(false, None, s("xterm")));
        // NO_COLOR present and non-empty, whatever its value.
        assert!(!colour(true, s("1"), s("xterm")));
        assert!(!colour(true, s("0"), s("xterm")));
        // NO_COLOR="" is "not set" by the convention's wording.
        assert!(colour(true, s(""), s("xterm")));
        assert!(!colour(true, None, s("dumb")));
    }
}
