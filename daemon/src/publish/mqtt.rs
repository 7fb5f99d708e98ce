//! The MQTT sink: every FIX, SESSION and WINDOW to a fleet's broker, nothing lost.
//!
//! ```text
//!  fusion ──try_send──► mpsc<Event> ──► spool (disk) ──► rumqttc ──► broker
//!                                         ▲  head advances on PUBACK (QoS 1)
//! ```
//!
//! Topics under `topic_prefix` (docs/interface.md): `fix`, `session`, `window` by the object's
//! `class` (QoS as configured, not retained); `status` (retained, every status interval and
//! on connect); `online` (retained `true` on connect, `false` on a clean stop and as the
//! broker's will when starfixd dies).
//!
//! The fusion task never waits for the broker: it hands events over a bounded channel with
//! `try_send` (a full channel is counted in `STATUS.sink_dropped`), and this task appends
//! each to the [`Spool`] before anything is sent. Every connection is a fresh rumqttc event
//! loop with a clean session; on connect the spool is sent from its head, at most
//! [`WINDOW`] in flight, and a record leaves the spool only when the broker's PUBACK for it
//! arrives (QoS 0: when it has been written to the connection). A record in flight when the
//! connection drops is sent again on the next one, so a subscriber may see it twice, in
//! order, and never misses one. A refused or unreachable broker is retried with exponential
//! backoff ([`MIN_BACKOFF`]..[`MAX_BACKOFF`]); its state is `STATUS.mqtt`.

use std::collections::{HashMap, VecDeque};
use std::io::BufReader;
use std::sync::Arc;
use std::time::{Duration, SystemTime};

use anyhow::Context;
use pipeline::config::Mqtt;
use rumqttc::{
    AsyncClient, ConnectReturnCode, ConnectionError, Event as MqttEvent, EventLoop, LastWill,
    MqttOptions, Outgoing, Packet, QoS, TlsConfiguration, Transport,
};
use serde_json::json;
use tokio::sync::mpsc;
use tokio_rustls::rustls;

use super::spool::Spool;
use crate::health::HealthBoard;
use crate::messages::Event;

/// Messages in flight (sent, not yet acknowledged) at once.
pub const WINDOW: usize = 32;
/// First retry delay after a failed connection.
pub const MIN_BACKOFF: Duration = Duration::from_millis(500);
/// Longest retry delay.
pub const MAX_BACKOFF: Duration = Duration::from_secs(30);
/// Largest MQTT packet either way (a SESSION with many faces stays well below).
const MAX_PACKET: usize = 1 << 20;
/// How long a clean stop waits to hand `online = false` to the broker.
const STOP_WAIT: Duration = Duration::from_millis(400);

/// The topic suffix for an object of this class, if it goes to the broker as a message.
pub fn topic_for(event: &Event) -> Option<&'static str> {
    let route = |class: &str| match class {
        "FIX" => Some("fix"),
        "SESSION" => Some("session"),
        "WINDOW" => Some("window"),
        _ => None,
    };
    route(event.class).or_else(|| {
        // Objects the fusion task did not name (a new class from the pipeline): by the JSON.
        #[derive(serde::Deserialize)]
        struct Class {
            class: String,
        }
        serde_json::from_str::<Class>(&event.line)
            .ok()
            .and_then(|c| route(&c.class))
    })
}

/// Opens the spool of `cfg` (at start, so a bad `spool_dir` is reported before any device
/// is touched).
pub fn open_spool(cfg: &Mqtt) -> anyhow::Result<Spool> {
    let s = Spool::open(&cfg.spool_dir, cfg.spool_max_bytes).with_context(|| {
        format!(
            "publish.mqtt.spool_dir: cannot open the spool {}",
            cfg.spool_dir.display()
        )
    })?;
    if s.corrupt > 0 {
        tracing::warn!(
            "mqtt spool {}: {} unreadable lines skipped",
            cfg.spool_dir.display(),
            s.corrupt
        );
    }
    Ok(s)
}

/// The rustls configuration trusting the CA certificates in `ca_file` (PEM).
fn tls_config(ca_file: &std::path::Path) -> anyhow::Result<rustls::ClientConfig> {
    let f = std::fs::File::open(ca_file)
        .with_context(|| format!("publish.mqtt.ca_file: cannot read {}", ca_file.display()))?;
    let mut roots = rustls::RootCertStore::empty();
    for cert in rustls_pemfile::certs(&mut BufReader::new(f)) {
        let cert = cert.with_context(|| format!("publish.mqtt.ca_file: {}", ca_file.display()))?;
        roots
            .add(cert)
            .with_context(|| format!("publish.mqtt.ca_file: {}", ca_file.display()))?;
    }
    if roots.is_empty() {
        anyhow::bail!(
            "publish.mqtt.ca_file: no certificate in {}",
            ca_file.display()
        );
    }
    // ring rather than rustls' default aws-lc-rs: no cmake/C build of aws-lc on the rig or in
    // CI. Deprecated only for lacking post-quantum key exchange, which mosquitto does not
    // offer either.
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    Ok(rustls::ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .context("TLS protocol versions")?
        .with_root_certificates(roots)
        .with_no_client_auth())
}

/// The options of one connection attempt: read anew each time, so a corrected password
/// file or CA is picked up without a restart.
fn options(cfg: &Mqtt) -> anyhow::Result<MqttOptions> {
    let mut o = MqttOptions::new(&cfg.client_id, &cfg.host, cfg.port);
    o.set_keep_alive(Duration::from_secs(u64::from(cfg.keepalive_s)));
    o.set_clean_session(true);
    o.set_max_packet_size(MAX_PACKET, MAX_PACKET);
    o.set_last_will(LastWill::new(
        format!("{}/online", cfg.topic_prefix),
        "false",
        QoS::AtLeastOnce,
        true,
    ));
    if let (Some(user), Some(pf)) = (&cfg.username, &cfg.password_file) {
        let text = std::fs::read_to_string(pf)
            .with_context(|| format!("publish.mqtt.password_file: cannot read {}", pf.display()))?;
        let password = text.lines().next().unwrap_or("").to_string();
        o.set_credentials(user, password);
    }
    if cfg.tls {
        let ca = cfg
            .ca_file
            .as_deref()
            .context("publish.mqtt.ca_file: required with mqtts://")?;
        o.set_transport(Transport::tls_with_config(TlsConfiguration::Rustls(
            Arc::new(tls_config(ca)?),
        )));
    }
    Ok(o)
}

/// One connection: the client, and which spooled record each publish carries.
struct Conn {
    client: AsyncClient,
    /// Requests handed to rumqttc, in order, not yet reported written: `Some(seq)` for a
    /// spooled record, `None` for `online` / `status`.
    queued: VecDeque<Option<u64>>,
    /// Packet id → spooled record, written and awaiting its PUBACK.
    inflight: HashMap<u16, u64>,
    connected: bool,
}

/// The sink's state as `STATUS.mqtt` shows it.
struct Sink {
    cfg: Mqtt,
    qos: QoS,
    spool: Spool,
    health: Arc<HealthBoard>,
    state: &'static str,
    since: SystemTime,
    last_error: Option<String>,
    connects: u64,
    spool_errors: u64,
}

impl Sink {
    fn set_state(&mut self, state: &'static str) {
        if self.state != state {
            self.state = state;
            self.since = SystemTime::now();
        }
        self.report();
    }

    fn report(&mut self) {
        let q = self.spool.queue();
        let v = json!({
            "state": self.state,
            "broker": format!("{}://{}:{}", if self.cfg.tls { "mqtts" } else { "mqtt" }, self.cfg.host, self.cfg.port),
            "since": crate::clock::iso(self.since),
            "last_error": self.last_error,
            "spooled": q.len(),
            "spool_bytes": q.bytes(),
            "dropped": q.dropped(),
            "delivered": q.delivered(),
            "connects": self.connects,
            "spool_errors": self.spool_errors,
        });
        self.health.set_mqtt(v);
    }

    /// Appends an event to the spool (if it goes to the broker), then syncs it off-thread.
    fn take(&mut self, e: &Event) {
        let Some(topic) = topic_for(e) else { return };
        match self.spool.append(Arc::from(topic), e.line.clone()) {
            Ok(dropped) => {
                if dropped > 0 {
                    tracing::warn!("mqtt spool full: {dropped} oldest messages dropped");
                }
                if let Some(f) = self.spool.sync_handle() {
                    tokio::task::spawn_blocking(move || f.sync_data());
                }
            }
            Err(err) => {
                self.spool_errors += 1;
                tracing::error!("mqtt spool {}: {err}", self.cfg.spool_dir.display());
            }
        }
    }

    /// Sends from the spool until the window is full.
    fn fill(&mut self, c: &mut Conn) {
        while c.connected && c.queued.len() + c.inflight.len() < WINDOW {
            let Some(r) = self.spool.queue().next_unsent() else {
                break;
            };
            let topic = format!("{}/{}", self.cfg.topic_prefix, r.topic);
            match c
                .client
                .try_publish(topic, self.qos, false, r.payload.as_bytes().to_vec())
            {
                Ok(()) => c.queued.push_back(Some(r.seq)),
                Err(_) => {
                    self.spool.queue().unsend();
                    break;
                }
            }
        }
    }

    fn ack(&mut self, seq: u64) {
        if let Err(err) = self.spool.ack(seq) {
            self.spool_errors += 1;
            tracing::error!("mqtt spool {}: {err}", self.cfg.spool_dir.display());
        }
    }

    /// Publishes a retained object (not spooled: only the latest matters).
    fn retained(&self, c: &mut Conn, topic: &str, payload: Vec<u8>) {
        let topic = format!("{}/{topic}", self.cfg.topic_prefix);
        if c.client
            .try_publish(topic, QoS::AtLeastOnce, true, payload)
            .is_ok()
        {
            c.queued.push_back(None);
        }
    }

    fn status(&mut self, c: &mut Conn) {
        self.report();
        let s = self.health.status();
        self.retained(c, "status", s.line.as_bytes().to_vec());
    }
}

/// Why a connection ended.
enum End {
    /// The event channel closed: starfixd is stopping.
    Stop,
    /// The connection failed or was refused.
    Lost(ConnectionError),
}

/// Runs the sink until `rx` closes (service shutdown).
pub async fn run(
    cfg: Mqtt,
    spool: Spool,
    mut rx: mpsc::Receiver<Event>,
    health: Arc<HealthBoard>,
    status_interval: Duration,
) {
    let qos = if cfg.qos == 0 {
        QoS::AtMostOnce
    } else {
        QoS::AtLeastOnce
    };
    let mut s = Sink {
        cfg,
        qos,
        spool,
        health,
        state: "connecting",
        since: SystemTime::now(),
        last_error: None,
        connects: 0,
        spool_errors: 0,
    };
    s.report();
    let mut backoff = MIN_BACKOFF;
    let mut status_tick = tokio::time::interval(status_interval.max(Duration::from_millis(100)));
    status_tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        s.set_state("connecting");
        let opts = match options(&s.cfg) {
            Ok(o) => o,
            Err(e) => {
                s.last_error = Some(format!("{e:#}"));
                s.set_state("down");
                tracing::warn!("mqtt: {e:#}; retrying in {backoff:?}");
                if !wait(&mut s, &mut rx, backoff).await {
                    break;
                }
                backoff = (backoff * 2).min(MAX_BACKOFF);
                continue;
            }
        };
        let (client, mut el) = AsyncClient::new(opts, WINDOW * 2);
        let mut c = Conn {
            client,
            queued: VecDeque::new(),
            inflight: HashMap::new(),
            connected: false,
        };
        match session(&mut s, &mut c, &mut el, &mut rx, &mut status_tick).await {
            End::Stop => {
                if c.connected {
                    stop(&mut s, &mut c, &mut el).await;
                }
                break;
            }
            End::Lost(e) => {
                let refused = matches!(
                    e,
                    ConnectionError::ConnectionRefused(
                        ConnectReturnCode::BadUserNamePassword | ConnectReturnCode::NotAuthorized
                    )
                );
                s.last_error = Some(e.to_string());
                if c.connected {
                    // A working connection dropped: retry soon.
                    backoff = MIN_BACKOFF;
                }
                s.set_state(if refused { "refused" } else { "down" });
                tracing::warn!(
                    "mqtt {}:{}: {e}; retrying in {backoff:?}",
                    s.cfg.host,
                    s.cfg.port
                );
                drop(c);
                drop(el);
                if !wait(&mut s, &mut rx, backoff).await {
                    break;
                }
                backoff = (backoff * 2).min(MAX_BACKOFF);
            }
        }
    }
    s.set_state("stopped");
}

/// Drives one connection until it fails or the event channel closes.
async fn session(
    s: &mut Sink,
    c: &mut Conn,
    el: &mut EventLoop,
    rx: &mut mpsc::Receiver<Event>,
    status_tick: &mut tokio::time::Interval,
) -> End {
    loop {
        tokio::select! {
            ev = el.poll() => match ev {
                Ok(MqttEvent::Incoming(Packet::ConnAck(_))) => {
                    c.connected = true;
                    s.connects += 1;
                    s.last_error = None;
                    s.set_state("connected");
                    tracing::info!("mqtt: connected to {}:{}", s.cfg.host, s.cfg.port);
                    s.retained(c, "online", b"true".to_vec());
                    s.status(c);
                    s.spool.queue().rewind();
                    s.fill(c);
                }
                Ok(MqttEvent::Outgoing(Outgoing::Publish(pkid))) => {
                    if let Some(Some(seq)) = c.queued.pop_front() {
                        if s.qos == QoS::AtMostOnce {
                            s.ack(seq);
                        } else {
                            c.inflight.insert(pkid, seq);
                        }
                    }
                    s.fill(c);
                }
                Ok(MqttEvent::Incoming(Packet::PubAck(a))) => {
                    if let Some(seq) = c.inflight.remove(&a.pkid) {
                        s.ack(seq);
                    }
                    s.fill(c);
                }
                Ok(_) => {}
                Err(e) => return End::Lost(e),
            },
            m = rx.recv() => match m {
                Some(e) => {
                    s.take(&e);
                    s.fill(c);
                }
                None => return End::Stop,
            },
            _ = status_tick.tick() => {
                if c.connected {
                    s.status(c);
                } else {
                    s.report();
                }
            }
        }
    }
}

/// Waits `d` while still spooling what arrives; `false` when the channel closed (stop).
async fn wait(s: &mut Sink, rx: &mut mpsc::Receiver<Event>, d: Duration) -> bool {
    let sleep = tokio::time::sleep(d);
    tokio::pin!(sleep);
    loop {
        tokio::select! {
            _ = &mut sleep => return true,
            m = rx.recv() => match m {
                Some(e) => {
                    s.take(&e);
                    s.report();
                }
                None => return false,
            },
        }
    }
}

/// A clean stop: retained `online = false`, then DISCONNECT, within [`STOP_WAIT`]. What is
/// still unacknowledged stays in the spool for the next start.
async fn stop(s: &mut Sink, c: &mut Conn, el: &mut EventLoop) {
    s.retained(c, "online", b"false".to_vec());
    let _ = c.client.try_disconnect();
    let drive = async {
        loop {
            match el.poll().await {
                Ok(MqttEvent::Incoming(Packet::PubAck(a))) => {
                    if let Some(seq) = c.inflight.remove(&a.pkid) {
                        s.ack(seq);
                    }
                }
                Ok(MqttEvent::Outgoing(Outgoing::Disconnect)) | Err(_) => break,
                Ok(_) => {}
            }
        }
    };
    let _ = tokio::time::timeout(STOP_WAIT, drive).await;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn objects_are_routed_by_class() {
        let ev = |class: &'static str, line: &str| Event {
            class,
            line: Arc::from(line),
        };
        assert_eq!(topic_for(&ev("FIX", "{\"class\":\"FIX\"}")), Some("fix"));
        assert_eq!(
            topic_for(&ev("WINDOW", "{\"class\":\"WINDOW\"}")),
            Some("window")
        );
        // A SESSION the fusion task passed on unnamed is routed by its JSON class.
        assert_eq!(
            topic_for(&ev("OTHER", "{\"class\":\"SESSION\",\"seq\":1}")),
            Some("session")
        );
        assert_eq!(topic_for(&ev("SOURCE", "{\"class\":\"SOURCE\"}")), None);
        assert_eq!(topic_for(&ev("OTHER", "not json")), None);
    }

    #[test]
    fn a_missing_password_file_is_named() {
        let cfg = Mqtt {
            tls: false,
            host: "127.0.0.1".into(),
            port: 1883,
            client_id: "c".into(),
            topic_prefix: "t".into(),
            qos: 1,
            username: Some("u".into()),
            password_file: Some("/nonexistent/pw".into()),
            ca_file: None,
            spool_dir: "/tmp".into(),
            spool_max_bytes: 1,
            keepalive_s: 30,
        };
        let e = options(&cfg).expect_err("missing file");
        assert!(
            format!("{e:#}").contains("publish.mqtt.password_file"),
            "{e:#}"
        );
    }
}
