//! `[publish]`: where the service publishes (TCP, Unix socket, stdout, the fix log).

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use toml::Table;

use super::reader::Reader;
use crate::ConfigError;

/// When the fix log file is flushed to disk.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fsync {
    /// After every line.
    Always,
    /// At most every this many seconds while something is unsynced (`fsync = "interval"`,
    /// `fsync_interval_s`): bounds the fixes a power cut can lose, for slow flash.
    Interval(f64),
    /// Left to the operating system.
    Never,
}

/// `[publish]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Publish {
    /// gpsd-style TCP service address.
    pub tcp: Option<SocketAddr>,
    /// Unix socket path.
    pub unix: Option<PathBuf>,
    /// Fixes on stdout.
    pub stdout: bool,
    /// NDJSON log file.
    pub file: Option<PathBuf>,
    /// Flush policy of `file`.
    pub fsync: Fsync,
    /// `client_idle_s`: a TCP/Unix client that neither sends a request nor is sent anything
    /// for this long is closed (0: never). Default [`CLIENT_IDLE_S_DEFAULT`].
    pub client_idle_s: f64,
    /// `max_clients`: TCP and Unix clients served at once; one more is answered with an
    /// ERROR object and closed. Default [`MAX_CLIENTS_DEFAULT`].
    pub max_clients: usize,
}

/// Default `[publish] client_idle_s`: ten minutes. A watching client is sent a STATUS every
/// 10 s and so never idles; a poller asking at least every few minutes neither; a
/// connection that sends nothing and watches nothing holds a task and a socket for nothing.
pub const CLIENT_IDLE_S_DEFAULT: f64 = 600.0;

/// Default `[publish] max_clients`: far more than a rig's monitors and loggers (the client
/// test connects 100 at once), far fewer
/// than the 1024 file descriptors systemd's default `LimitNOFILE` soft limit allows.
pub const MAX_CLIENTS_DEFAULT: usize = 256;

pub(super) fn parse_publish(file: &str, t: Table, dir: &Path) -> Result<Publish, ConfigError> {
    let mut r = Reader::new(file, "publish", t);
    let tcp: Option<String> = r.opt("tcp")?;
    let tcp = match tcp {
        None => None,
        Some(s) => Some(s.parse::<SocketAddr>().map_err(|e| {
            r.err(
                "tcp",
                format!("{s:?} is not an address:port like \"127.0.0.1:2949\" ({e})"),
            )
        })?),
    };
    let unix = r.path("unix", dir)?;
    let stdout: bool = r.or("stdout", false)?;
    let fpath = r.path("file", dir)?;
    let fsync_key: Option<String> = r.opt("fsync")?;
    let interval: Option<f64> = r.opt("fsync_interval_s")?;
    if fsync_key.is_some() && fpath.is_none() {
        return Err(r.err("fsync", "only meaningful with file = \"…\""));
    }
    let fsync = match (fsync_key.as_deref(), interval) {
        (None | Some("always"), None) => Some(Fsync::Always),
        (Some("never"), None) => Some(Fsync::Never),
        (Some("interval"), Some(s)) if s.is_finite() && s > 0.0 && s <= 3600.0 => {
            Some(Fsync::Interval(s))
        }
        (Some("interval"), Some(s)) => {
            return Err(r.err(
                "fsync_interval_s",
                format!("{s} is not a number of seconds in (0, 3600]"),
            ))
        }
        (Some("interval"), None) => {
            return Err(r.err("fsync_interval_s", "required with fsync = \"interval\""))
        }
        (_, Some(_)) => {
            return Err(r.err(
                "fsync_interval_s",
                "only meaningful with fsync = \"interval\"",
            ))
        }
        (Some(other), None) => {
            return Err(r.err(
                "fsync",
                format!("{other:?} is not one of \"always\", \"interval\", \"never\""),
            ))
        }
    };
    let client_idle_s = r.f64_in("client_idle_s", CLIENT_IDLE_S_DEFAULT, 0.0, 86_400.0)?;
    let max_clients: usize = r.or("max_clients", MAX_CLIENTS_DEFAULT)?;
    if max_clients == 0 {
        return Err(r.err("max_clients", "0 would refuse every client; at least 1"));
    }
    r.finish()?;
    Ok(Publish {
        tcp,
        unix,
        stdout,
        file: fpath,
        fsync: fsync.unwrap_or(Fsync::Always),
        client_idle_s,
        max_clients,
    })
}
