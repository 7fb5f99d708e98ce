//! The MQTT sink against mosquitto (Debian's `mosquitto` and `mosquitto-clients`), for
//! interoperability with a widely deployed broker: each test starts its own broker on a
//! free loopback port with its own configuration, and its own `mosquitto_sub` as the fleet's
//! collector. Where the programs are not on PATH each test says so on stderr and passes, or
//! fails under `STARFIX_REQUIRE_MOSQUITTO=1` (`.ci/run`, which installs them).

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::Value;

use super::scenarios::{self, status_when, Collector};
use super::support::{self, free_port, scratch, sigterm, wait_exit, Client, Daemon};
use super::*;

/// Whether mosquitto's programs are on PATH; if not, `test` says so (or fails when CI
/// requires them).
fn here(test: &str) -> bool {
    let missing: Vec<&str> = ["mosquitto", "mosquitto_sub", "mosquitto_passwd"]
        .into_iter()
        .filter(|p| !on_path(p))
        .collect();
    if missing.is_empty() {
        return true;
    }
    let why = format!(
        "{} not on PATH (apt-get install mosquitto mosquitto-clients; Debian puts mosquitto \
         in /usr/sbin)",
        missing.join(", ")
    );
    assert!(
        std::env::var_os("STARFIX_REQUIRE_MOSQUITTO").is_none_or(|v| v != "1"),
        "STARFIX_REQUIRE_MOSQUITTO=1: {why}"
    );
    not_run(&format!("mosquitto::{test}"), &why);
    false
}

fn on_path(program: &str) -> bool {
    std::env::var_os("PATH").is_some_and(|p| {
        std::env::split_paths(&p).any(|d| {
            use std::os::unix::fs::PermissionsExt;
            std::fs::metadata(d.join(program))
                .is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
        })
    })
}

/// A mosquitto process, stopped when dropped.
struct Broker {
    child: Child,
    conf: PathBuf,
    port: u16,
}

impl Broker {
    /// Writes `mosquitto.conf` in `dir` (listener on `port`, persistence in `dir`, then
    /// `extra`) and starts the broker.
    fn start(dir: &Path, port: u16, extra: &str) -> Broker {
        let conf = dir.join("mosquitto.conf");
        std::fs::write(
            &conf,
            format!(
                "listener {port} 127.0.0.1\npersistence true\npersistence_location {}/\n\
                 user root\n{extra}\n",
                dir.display()
            ),
        )
        .expect("write mosquitto.conf");
        Broker::run(conf, port)
    }

    fn run(conf: PathBuf, port: u16) -> Broker {
        let log = std::fs::File::create(conf.with_extension("log")).expect("broker log");
        let child = Command::new("mosquitto")
            .arg("-c")
            .arg(&conf)
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .expect("mosquitto (apt-get install mosquitto)");
        let deadline = Instant::now() + Duration::from_secs(10);
        while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
            assert!(
                Instant::now() < deadline,
                "mosquitto did not listen on {port}"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        Broker { child, conf, port }
    }

    /// SIGTERM (mosquitto saves its persistent sessions) and wait.
    fn stop(mut self) -> (PathBuf, u16) {
        sigterm(self.child.id());
        let _ = wait_exit(&mut self.child, Duration::from_secs(10));
        (self.conf.clone(), self.port)
    }
}

impl Drop for Broker {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// `mosquitto_sub` with a persistent QoS 1 session (so what arrives while it is
/// reconnecting after a broker restart is kept for it): every `topic payload` line, with
/// the instant it arrived.
struct Sub {
    child: Child,
    lines: Arc<Mutex<Vec<(Instant, String, String)>>>,
}

impl Sub {
    fn start(port: u16, args: &[&str]) -> Sub {
        let mut child = Command::new("mosquitto_sub")
            .args(["-h", "127.0.0.1", "-p", &port.to_string()])
            .args([
                "-t",
                "starfix/rig/#",
                "-q",
                "1",
                "-v",
                "-c",
                "-i",
                "collector",
            ])
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("mosquitto_sub (apt-get install mosquitto-clients)");
        let out = child.stdout.take().expect("stdout");
        let lines = Arc::new(Mutex::new(Vec::new()));
        let l = lines.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines() {
                let Ok(line) = line else { break };
                let (topic, payload) = line.split_once(' ').unwrap_or((&line, ""));
                l.lock().unwrap_or_else(|p| p.into_inner()).push((
                    Instant::now(),
                    topic.to_string(),
                    payload.to_string(),
                ));
            }
        });
        // Give it time to subscribe before anything is published.
        std::thread::sleep(Duration::from_millis(300));
        Sub { child, lines }
    }
}

impl Collector for Sub {
    fn messages(&self) -> Vec<(String, String)> {
        self.lines
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .iter()
            .map(|(_, t, p)| (t.clone(), p.clone()))
            .collect()
    }
}

/// A broker and its collector, stopped together.
impl Collector for (Broker, Sub) {
    fn messages(&self) -> Vec<(String, String)> {
        self.1.messages()
    }
}

impl Drop for Sub {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn password_file(dir: &Path, user: &str, password: &str) -> PathBuf {
    let f = dir.join("passwd");
    let ok = Command::new("mosquitto_passwd")
        .args(["-b", "-c"])
        .arg(&f)
        .args([user, password])
        .status()
        .expect("mosquitto_passwd");
    assert!(ok.success());
    f
}

/// A broker accepting only user `rig` with password `s3cret`, and the `[publish.mqtt]` keys
/// of a starfixd that logs in with `client_password` (the first line of its password file).
fn password_broker(dir: &Path, port: u16, client_password: &str) -> (Broker, String) {
    let passwd = password_file(dir, "rig", "s3cret");
    let broker = Broker::start(
        dir,
        port,
        &format!("allow_anonymous false\npassword_file {}", passwd.display()),
    );
    (broker, login_keys(dir, port, client_password))
}

#[test]
fn every_fix_reaches_the_broker_in_order_across_a_ten_second_outage() {
    if !here("every_fix_reaches_the_broker_in_order_across_a_ten_second_outage") {
        return;
    }
    let dir = scratch("mqtt-outage");
    let port = free_port();
    let (broker, keys) = password_broker(&dir, port, "s3cret");
    let mut sub = Sub::start(port, &["-u", "rig", "-P", "s3cret"]);
    scenarios::outage(
        &dir,
        &keys,
        &mut sub,
        move |_| broker.stop(),
        |_, (conf, port), _| Broker::run(conf, port),
    );
}

#[test]
fn a_wrong_password_is_reported_in_status() {
    if !here("a_wrong_password_is_reported_in_status") {
        return;
    }
    let dir = scratch("mqtt-badpw");
    let port = free_port();
    let (_broker, keys) = password_broker(&dir, port, "wrong");
    scenarios::wrong_password(&dir, &keys, |tcp| {
        let st = status_when(tcp, "STATUS.mqtt refused", Duration::from_secs(20), |st| {
            st["mqtt"]["state"] == "refused"
        });
        let err = st["mqtt"]["last_error"].as_str().unwrap_or("");
        // rumqttc's ConnectReturnCode for CONNACK 4 (MQTT 3.1.1 §3.2.2.3) or 5.
        assert!(
            err.contains("BadUserNamePassword") || err.contains("NotAuthorized"),
            "{st}"
        );
    });
}

#[test]
fn a_spool_left_by_a_stopped_starfixd_is_delivered_by_the_next() {
    if !here("a_spool_left_by_a_stopped_starfixd_is_delivered_by_the_next") {
        return;
    }
    let dir = scratch("mqtt-restart");
    let port = free_port();
    scenarios::spool_across_restart(&dir, port, || {
        let broker = Broker::start(&dir, port, "allow_anonymous true");
        (broker, Sub::start(port, &[]))
    });
}

#[test]
fn fixes_reach_a_tls_broker_trusting_only_the_configured_ca() {
    if !here("fixes_reach_a_tls_broker_trusting_only_the_configured_ca") {
        return;
    }
    let dir = scratch("mqtt-tls");
    let (ca, cert, key) = make_ca(&dir);
    let port = free_port();
    let _broker = Broker::start(
        &dir,
        port,
        &format!(
            "allow_anonymous true\ncafile {}\ncertfile {}\nkeyfile {}",
            ca.display(),
            cert.display(),
            key.display()
        ),
    );
    let sub = Sub::start(port, &["--cafile", &ca.display().to_string()]);
    scenarios::tls(&dir, port, &ca, &sub);
}

/// The figures for the closing note, run by hand:
/// `cargo build --release -p starfix-daemon --bins` then
/// `STARFIXD=target/release/starfixd cargo test -p starfix-daemon --test mqtt_broker -- --ignored --nocapture mqtt_latency`
/// (without `STARFIXD`, the debug starfixd of this test build is measured):
/// MQTT delivery latency after the FIX (the instant the FIX reaches a TCP watcher, which the
/// fusion task serves at the same moment it hands the FIX to the MQTT sink, to the instant
/// mosquitto_sub prints it), and starfixd's CPU and RSS with MQTT on, 10 Hz tracker and
/// 100 Hz inclinometer, over 60 s of real-time replay.
#[test]
#[ignore = "measurement: 60 s"]
fn mqtt_latency_and_service_cost() {
    if !here("mqtt_latency_and_service_cost") {
        return;
    }
    let dir = scratch("mqtt-figures");
    let port = free_port();
    let _broker = Broker::start(&dir, port, "allow_anonymous true");
    let sub = Sub::start(port, &[]);
    let tcp = free_port();
    let cfg = rig(
        &dir,
        "rec",
        "2026-03-20T21:00:00Z",
        64.0,
        tcp,
        &mqtt_keys(port, &dir.join("spool"), ""),
    );
    let bin = std::env::var("STARFIXD").unwrap_or_else(|_| env!("CARGO_BIN_EXE_starfixd").into());
    let log = std::fs::File::create(dir.join("starfixd.log")).expect("log");
    let child = Command::new(&bin)
        .arg("--config")
        .arg(&cfg)
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .expect("spawn starfixd");
    let daemon = Daemon { child };
    let pid = daemon.child.id();
    let mut c = Client::connect(tcp);
    c.send("?WATCH={\"enable\":true};\n");
    let ticks0 = support::cpu_ticks(pid);
    let t0 = Instant::now();
    let mut on_tcp = BTreeMap::new();
    while t0.elapsed() < Duration::from_secs(60) {
        let (at, v) = c.next_class("FIX", Duration::from_secs(10));
        if let Some(seq) = v["seq"].as_u64() {
            on_tcp.insert(seq, at);
        }
    }
    let cpu_s = (support::cpu_ticks(pid) - ticks0) as f64 / 100.0; // USER_HZ = 100
    let wall = t0.elapsed().as_secs_f64();
    let rss = support::rss_kb(pid);
    std::thread::sleep(Duration::from_millis(500));
    let lines = sub.lines.lock().unwrap_or_else(|p| p.into_inner()).clone();
    let mut lat_ms: Vec<f64> = lines
        .iter()
        .filter(|(_, t, _)| t == "starfix/rig/fix")
        .filter_map(|(at, _, p)| {
            let v: Value = serde_json::from_str(p).ok()?;
            let sent = on_tcp.get(&v["seq"].as_u64()?)?;
            // Signed: the two readers are independent threads, so a sub-millisecond MQTT
            // delivery may be seen before the TCP watcher's line.
            Some(match at.checked_duration_since(*sent) {
                Some(d) => d.as_secs_f64() * 1e3,
                None => -(sent.duration_since(*at).as_secs_f64() * 1e3),
            })
        })
        .collect();
    lat_ms.sort_by(f64::total_cmp);
    assert!(lat_ms.len() >= 20, "{} fixes measured", lat_ms.len());
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("{bin}");
    println!(
        "mqtt latency after the FIX over {} fixes: median {:.2} ms, max {:.2} ms; starfixd CPU {:.2}% of a core over {wall:.0} s, RSS {rss} kB; loadavg {}",
        lat_ms.len(),
        lat_ms[lat_ms.len() / 2],
        lat_ms[lat_ms.len() - 1],
        100.0 * cpu_s / wall,
        load.trim()
    );
    stop_daemon(daemon);
}
