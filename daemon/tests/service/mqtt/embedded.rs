//! The MQTT sink against rumqttd, run by this test binary itself in a child process
//! ([`broker_process`]): `Broker::start` blocks and cannot be shut down, and an outage needs a
//! broker that really goes away (its connections reset) and comes back on the same port.
//!
//! The child subscribes a local link to `starfix/rig/#` before it listens, so the collector
//! sees everything the broker accepted from its first connection on, and prints each message
//! as a `PUB topic payload` line to its stdout, which the test reads. rumqttd keeps no state
//! across a restart; the collector's lines do, as a fleet's collector that stayed subscribed.

use std::collections::HashMap;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use rumqttd::{ConnectionSettings, Notification, RouterConfig, ServerSettings, TlsConfig};

use super::scenarios::{self, status_when, Collector};
use super::support::{free_port, scratch};
use super::*;

/// The environment variable carrying the child's rumqttd configuration (JSON).
const CONFIG_VAR: &str = "STARFIX_TEST_RUMQTTD";
/// This module's path in the test binary, for `--exact`.
const PROCESS_TEST: &str = "embedded::broker_process";

/// The broker's process: the tests start this binary with `--exact embedded::broker_process
/// --ignored` and the configuration in [`CONFIG_VAR`]. Without it (a by-hand `--ignored`
/// run) it returns at once.
#[test]
#[ignore = "the embedded broker's process, started by the tests of this module"]
fn broker_process() {
    let Ok(config) = std::env::var(CONFIG_VAR) else {
        return;
    };
    let config: rumqttd::Config = serde_json::from_str(&config).expect("broker config");
    // The parent holds our stdin: when it goes (even killed), so do we.
    std::thread::spawn(|| {
        let _ = std::io::copy(&mut std::io::stdin(), &mut std::io::sink());
        std::process::exit(0);
    });
    let mut broker = rumqttd::Broker::new(config);
    let (mut tx, mut rx) = broker.link("collector").expect("collector link");
    tx.subscribe("starfix/rig/#").expect("subscribe");
    std::thread::spawn(move || {
        let mut out = std::io::stdout();
        // The harness has printed `test embedded::broker_process ... ` without a newline.
        let _ = out.write_all(b"\n");
        loop {
            match rx.recv() {
                Ok(Some(Notification::Forward(f))) => {
                    let line = format!(
                        "PUB {} {}\n",
                        String::from_utf8_lossy(&f.publish.topic),
                        String::from_utf8_lossy(&f.publish.payload)
                    );
                    if out
                        .write_all(line.as_bytes())
                        .and_then(|_| out.flush())
                        .is_err()
                    {
                        std::process::exit(0);
                    }
                }
                // The router pauses a link whose buffer filled until it says it is ready.
                Ok(Some(Notification::Unschedule)) => {
                    let _ = rx.ready();
                }
                Ok(_) => {}
                Err(_) => std::process::exit(1),
            }
        }
    });
    broker.start().expect("rumqttd");
}

/// A rumqttd in a child process and what its collector received (topic, payload) across
/// restarts.
struct Broker {
    child: Option<Child>,
    config: String,
    port: u16,
    log: PathBuf,
    lines: Arc<Mutex<Vec<(String, String)>>>,
}

impl Broker {
    /// A broker on `port` accepting only `login` (user, password) if given, over TLS with
    /// `tls` (certificate and key, PEM) if given.
    fn start(
        dir: &Path,
        port: u16,
        login: Option<(&str, &str)>,
        tls: Option<(&Path, &Path)>,
    ) -> Broker {
        let connections = ConnectionSettings {
            connection_timeout_ms: 5000,
            // A SESSION with many faces is the largest message.
            max_payload_size: 1 << 21,
            max_inflight_count: 100,
            auth: login.map(|(u, p)| HashMap::from([(u.to_string(), p.to_string())])),
            external_auth: None,
            dynamic_filters: true,
        };
        let server = ServerSettings {
            name: "v4".into(),
            listen: ([127, 0, 0, 1], port).into(),
            tls: tls.map(|(cert, key)| TlsConfig::Rustls {
                capath: None,
                certpath: cert.display().to_string(),
                keypath: key.display().to_string(),
            }),
            next_connection_delay_ms: 1,
            connections,
        };
        let config = rumqttd::Config {
            router: RouterConfig {
                max_connections: 100,
                max_outgoing_packet_count: 200,
                max_segment_size: 1 << 22,
                max_segment_count: 10,
                ..Default::default()
            },
            v4: Some(HashMap::from([("1".to_string(), server)])),
            ..Default::default()
        };
        let mut b = Broker {
            child: None,
            config: serde_json::to_string(&config).expect("config JSON"),
            port,
            log: dir.join("rumqttd.log"),
            lines: Arc::default(),
        };
        b.restart();
        b
    }

    /// Starts the process (again) and waits until it listens.
    fn restart(&mut self) {
        assert!(self.child.is_none(), "broker already running");
        let log = std::fs::File::options()
            .create(true)
            .append(true)
            .open(&self.log)
            .expect("broker log");
        let mut child = Command::new(std::env::current_exe().expect("test binary"))
            .args(["--exact", PROCESS_TEST, "--ignored", "--nocapture"])
            .args(["--test-threads", "1"])
            .env(CONFIG_VAR, &self.config)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(log)
            .spawn()
            .expect("spawn the broker process");
        let out = child.stdout.take().expect("stdout");
        let lines = self.lines.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines() {
                let Ok(line) = line else { break };
                // Anything else is the test harness's own output.
                let Some(msg) = line.strip_prefix("PUB ") else {
                    continue;
                };
                let (topic, payload) = msg.split_once(' ').unwrap_or((msg, ""));
                lines
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .push((topic.to_string(), payload.to_string()));
            }
        });
        self.child = Some(child);
        wait_listening("rumqttd", self.port);
    }

    /// SIGKILL: the broker vanishes, its connections reset.
    fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

impl Collector for Broker {
    fn messages(&self) -> Vec<(String, String)> {
        self.lines.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }
}

impl Drop for Broker {
    fn drop(&mut self) {
        self.kill();
    }
}

#[test]
fn every_fix_reaches_the_broker_in_order_across_a_ten_second_outage() {
    let dir = scratch("rumqttd-outage");
    let port = free_port();
    let mut broker = Broker::start(&dir, port, Some(("rig", "s3cret")), None);
    let keys = login_keys(&dir, port, "s3cret");
    let down = |broker: &mut Broker| {
        // Just after a fix reached the collector, so that nothing the broker acknowledged is
        // still on its way there.
        let n = broker.fix_seqs().len();
        wait_until("another fix", Duration::from_secs(10), || {
            broker.fix_seqs().len() > n
        });
        broker.kill();
        broker.fix_seqs()
    };
    let up = |broker: &mut Broker, before: Vec<u64>, cfg: &Path| {
        let during = logged(cfg);
        assert!(
            during.len() >= before.len() + 3,
            "fixes made while the broker was away: {before:?} delivered before, {during:?} logged"
        );
        broker.restart();
    };
    let st = scenarios::outage(&dir, &keys, &mut broker, down, up);
    assert_eq!(st["mqtt"]["connects"], 2, "{st}");
}

#[test]
fn a_wrong_password_is_refused_and_nothing_is_delivered() {
    let dir = scratch("rumqttd-badpw");
    let port = free_port();
    let broker = Broker::start(&dir, port, Some(("rig", "s3cret")), None);
    let keys = login_keys(&dir, port, "wrong");
    scenarios::wrong_password(&dir, &keys, |tcp| {
        // rumqttd closes the connection without a CONNACK return code (mosquitto answers with
        // one: the `mosquitto` module checks `refused`), so STATUS says `down`, with the reason.
        let st = status_when(
            tcp,
            "fixes spooled, not sent",
            Duration::from_secs(30),
            |st| st["mqtt"]["spooled"].as_u64() >= Some(3),
        );
        assert_ne!(st["mqtt"]["state"], "connected", "{st}");
        assert_eq!(st["mqtt"]["connects"], 0, "{st}");
        assert_eq!(st["mqtt"]["delivered"], 0, "{st}");
        assert!(st["mqtt"]["last_error"].is_string(), "{st}");
        assert!(broker.of("starfix/rig/online").is_empty());
        assert!(broker.fix_seqs().is_empty());
    });
}

#[test]
fn a_spool_left_by_a_stopped_starfixd_is_delivered_by_the_next() {
    let dir = scratch("rumqttd-restart");
    let port = free_port();
    scenarios::spool_across_restart(&dir, port, || Broker::start(&dir, port, None, None));
}

#[test]
fn fixes_reach_a_tls_broker_trusting_only_the_configured_ca() {
    let dir = scratch("rumqttd-tls");
    let (ca, cert, key) = make_ca(&dir);
    let port = free_port();
    let broker = Broker::start(&dir, port, None, Some((&cert, &key)));
    scenarios::tls(&dir, port, &ca, &broker);
}
