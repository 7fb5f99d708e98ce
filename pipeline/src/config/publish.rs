//! `[publish]`: where the service publishes (TCP, Unix socket, stdout, the fix log) and
//! `[publish.mqtt]`, a fleet's MQTT broker.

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
    /// `[publish.mqtt]`, when present.
    pub mqtt: Option<Mqtt>,
}

/// Default bound of the MQTT spool on disk, MiB (`spool_max_mb`): about 40 000 FIX objects
/// of 1.5 kB, weeks of fixes at one a minute.
pub const SPOOL_MAX_MB_DEFAULT: f64 = 64.0;

/// `[publish.mqtt]`: a fleet's broker.
#[derive(Debug, Clone, PartialEq)]
pub struct Mqtt {
    /// `mqtts://` (TLS) rather than `mqtt://`.
    pub tls: bool,
    /// Broker host name or address.
    pub host: String,
    /// Broker port (default 1883, 8883 with TLS).
    pub port: u16,
    /// MQTT client identifier.
    pub client_id: String,
    /// Prefix of every topic (`<prefix>/fix`, …), without a trailing `/`.
    pub topic_prefix: String,
    /// 0 (at most once) or 1 (at least once, acknowledged).
    pub qos: u8,
    /// User name, with `password_file`.
    pub username: Option<String>,
    /// File whose first line is the password.
    pub password_file: Option<PathBuf>,
    /// PEM file of the CA certificates to trust for `mqtts://` (default: none but these;
    /// required with TLS).
    pub ca_file: Option<PathBuf>,
    /// Where messages wait, on disk, until the broker acknowledges them.
    pub spool_dir: PathBuf,
    /// Bound of the spool, bytes (`spool_max_mb`): past it the oldest are dropped and counted.
    pub spool_max_bytes: u64,
    /// MQTT keep-alive, seconds.
    pub keepalive_s: u16,
}

fn parse_mqtt(file: &str, t: Table, dir: &Path) -> Result<Mqtt, ConfigError> {
    let mut r = Reader::new(file, "publish.mqtt", t);
    let url: String = r.req("url")?;
    let (tls, rest) = if let Some(rest) = url.strip_prefix("mqtts://") {
        (true, rest)
    } else if let Some(rest) = url.strip_prefix("mqtt://") {
        (false, rest)
    } else {
        return Err(r.err(
            "url",
            format!("{url:?} must start with mqtt:// or mqtts:// (e.g. \"mqtt://127.0.0.1:1883\")"),
        ));
    };
    let rest = rest.trim_end_matches('/');
    let default_port = if tls { 8883 } else { 1883 };
    // host, host:port, [v6]:port
    let (host, port) = if let Some(v6) = rest.strip_prefix('[') {
        match v6.split_once(']') {
            Some((h, "")) => (h.to_string(), Some(default_port)),
            Some((h, p)) => (
                h.to_string(),
                p.strip_prefix(':').and_then(|p| p.parse().ok()),
            ),
            None => (String::new(), None),
        }
    } else {
        match rest.rsplit_once(':') {
            Some((h, p)) => (h.to_string(), p.parse::<u16>().ok()),
            None => (rest.to_string(), Some(default_port)),
        }
    };
    let port = match port {
        Some(p) if p > 0 && !host.is_empty() && !host.contains('/') => p,
        _ => return Err(r.err("url", format!("{url:?} is not scheme://host[:port]"))),
    };
    let client_id: String = r.req("client_id")?;
    if client_id.is_empty() || client_id.len() > 65535 {
        return Err(r.err("client_id", "must be a non-empty string"));
    }
    let topic_prefix: String = r.req("topic_prefix")?;
    let topic_prefix = topic_prefix.trim_end_matches('/').to_string();
    if topic_prefix.is_empty() || topic_prefix.contains(['+', '#', '\0']) {
        return Err(r.err(
            "topic_prefix",
            format!("{topic_prefix:?} must be a non-empty topic without wildcards (+, #)"),
        ));
    }
    let qos: i64 = r.or("qos", 1)?;
    if !(0..=1).contains(&qos) {
        return Err(r.err("qos", format!("{qos} is not 0 or 1")));
    }
    let username: Option<String> = r.opt("username")?;
    let password_file = r.path("password_file", dir)?;
    if password_file.is_some() != username.is_some() {
        return Err(r.err(
            if username.is_some() {
                "password_file"
            } else {
                "username"
            },
            "username and password_file go together",
        ));
    }
    let ca_file = r.path("ca_file", dir)?;
    if ca_file.is_some() && !tls {
        return Err(r.err("ca_file", "only meaningful with an mqtts:// url"));
    }
    if tls && ca_file.is_none() {
        return Err(r.err(
            "ca_file",
            "required with an mqtts:// url (the CA to trust, PEM)",
        ));
    }
    let Some(spool_dir) = r.path("spool_dir", dir)? else {
        return Err(r.err(
            "spool_dir",
            "required: where messages wait while the broker is away",
        ));
    };
    let mb: f64 = r.or("spool_max_mb", SPOOL_MAX_MB_DEFAULT)?;
    if !(mb.is_finite() && (0.01..=1_048_576.0).contains(&mb)) {
        return Err(r.err(
            "spool_max_mb",
            format!("{mb} is not a size in MiB in [0.01, 1048576]"),
        ));
    }
    let keepalive: i64 = r.or("keepalive_s", 30)?;
    if !(5..=3600).contains(&keepalive) {
        return Err(r.err(
            "keepalive_s",
            format!("{keepalive} is not a number of seconds in [5, 3600]"),
        ));
    }
    r.finish()?;
    Ok(Mqtt {
        tls,
        host,
        port,
        client_id,
        topic_prefix,
        qos: qos as u8,
        username,
        password_file,
        ca_file,
        spool_dir,
        spool_max_bytes: (mb * 1_048_576.0) as u64,
        keepalive_s: keepalive as u16,
    })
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
    let mqtt = match r.opt::<Table>("mqtt")? {
        None => None,
        Some(t) => Some(parse_mqtt(file, t, dir)?),
    };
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
        mqtt,
    })
}
