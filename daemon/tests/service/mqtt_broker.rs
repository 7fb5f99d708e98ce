//! The MQTT sink against real brokers.
//!
//! - `embedded`: rumqttd, a broker crate of the rumqttc family, in a child process of this
//!   test binary (so a test can kill it for an outage and start it again): runs everywhere.
//! - `mosquitto`: the same checks against Debian's mosquitto, for interoperability: run where
//!   `mosquitto`, `mosquitto_sub` and `mosquitto_passwd` are on PATH; elsewhere each says on
//!   stderr that it was not run, or fails under `STARFIX_REQUIRE_MOSQUITTO=1` (`.ci/run`).
//! - `scenarios`: the scenarios both run, given how each starts its broker and collects.
//!
//! The rig is a simulated recording (`starfix simulate`) replayed by starfixd with
//! `pace = "realtime"` (a CiA 410 inclinometer: its candump log is paced by its own time
//! stamps) and windows of 20 tracker frames (2 s at 10 Hz), so fixes arrive
//! every 2 s while the broker comes and goes.

mod support;

#[path = "mqtt/embedded.rs"]
mod embedded;
#[path = "mqtt/mosquitto.rs"]
mod mosquitto;
#[path = "mqtt/scenarios.rs"]
mod scenarios;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;
use support::{replay_rig, sigterm, wait_exit, Client, Daemon};

/// The replayed rig with `[publish.mqtt]` keys `mqtt`.
fn rig(dir: &Path, name: &str, start: &str, duration_s: f64, tcp: u16, mqtt: &str) -> PathBuf {
    replay_rig(
        dir,
        name,
        start,
        duration_s,
        tcp,
        &format!("\n[publish.mqtt]\n{mqtt}"),
    )
}

fn mqtt_keys(port: u16, spool: &Path, extra: &str) -> String {
    format!(
        "url = \"mqtt://127.0.0.1:{port}\"\nclient_id = \"starfix-rig\"\ntopic_prefix = \"starfix/rig\"\n\
         qos = 1\nspool_dir = {:?}\n{extra}",
        spool.display().to_string()
    )
}

/// `[publish.mqtt]` keys for `mqtts://localhost:{port}` trusting `ca`.
fn tls_keys(port: u16, ca: &Path, spool: &Path) -> String {
    format!(
        "url = \"mqtts://localhost:{port}\"\nca_file = {:?}\nclient_id = \"starfix-rig\"\n\
         topic_prefix = \"starfix/rig\"\nqos = 1\nspool_dir = {:?}\n",
        ca.display().to_string(),
        spool.display().to_string()
    )
}

/// The `[publish.mqtt]` keys of a starfixd that logs in as `rig` with `password` (the first
/// line of the password file it is given).
fn login_keys(dir: &Path, port: u16, password: &str) -> String {
    let pw = dir.join("pw");
    std::fs::write(&pw, format!("{password}\nignored second line\n")).expect("pw");
    mqtt_keys(
        port,
        &dir.join("spool"),
        &format!(
            "username = \"rig\"\npassword_file = {:?}\n",
            pw.display().to_string()
        ),
    )
}

/// The FIX `seq`s in the file log: everything starfixd published.
fn logged(rig: &Path) -> Vec<u64> {
    logged_fixes(rig)
        .iter()
        .filter_map(|v| v["seq"].as_u64())
        .collect()
}

/// The FIXes in the file log.
fn logged_fixes(rig: &Path) -> Vec<Value> {
    std::fs::read_to_string(rig.with_file_name("fixes.ndjson"))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|v| v["class"] == "FIX")
        .collect()
}

/// Arrival order with repeats of what was already seen removed: must be exactly `expected`.
fn first_arrivals(seqs: &[u64]) -> Vec<u64> {
    let mut seen = std::collections::BTreeSet::new();
    seqs.iter().copied().filter(|s| seen.insert(*s)).collect()
}

/// Waits until the FIXes that reached the collector (`seqs`, in arrival order; repeats of
/// re-sent ones allowed) are exactly those of the file log, in its order, and returns them.
/// Both are compared at once, since the last window's FIX may still be coming.
fn all_delivered(rig: &Path, within: Duration, seqs: impl Fn() -> Vec<u64>) -> Vec<u64> {
    let deadline = Instant::now() + within;
    loop {
        let got = seqs();
        let expected = logged(rig);
        if first_arrivals(&got) == expected {
            return expected;
        }
        assert!(
            Instant::now() < deadline,
            "file log {expected:?}, arrivals at the broker {got:?}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn status(tcp: u16) -> Value {
    let mut c = Client::connect(tcp);
    c.send("?STATUS;\n");
    c.next_class("STATUS", Duration::from_secs(5)).1
}

fn wait_until(what: &str, within: Duration, mut f: impl FnMut() -> bool) {
    let deadline = Instant::now() + within;
    while !f() {
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn wait_listening(what: &str, port: u16) {
    wait_until(
        &format!("{what} to listen on {port}"),
        Duration::from_secs(10),
        || std::net::TcpStream::connect(("127.0.0.1", port)).is_ok(),
    );
}

fn stop_daemon(mut d: Daemon) {
    sigterm(d.child.id());
    let st = wait_exit(&mut d.child, Duration::from_secs(5)).expect("starfixd exits");
    assert!(st.0.success());
}

/// Says on stderr that `test` was not run and why. Written to the stream itself rather than
/// with `eprintln!`, which the test harness captures and shows only for failures.
fn not_run(test: &str, why: &str) {
    let _ = writeln!(std::io::stderr(), "{test} was not run: {why}");
}

/// A CA and a server certificate for localhost / 127.0.0.1 made with the openssl CLI.
fn make_ca(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let run = |args: &[&str]| {
        let ok = Command::new("openssl")
            .args(args)
            .current_dir(dir)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .expect("openssl");
        assert!(ok.success(), "openssl {args:?}");
    };
    let ec = [
        "-newkey",
        "ec",
        "-pkeyopt",
        "ec_paramgen_curve:prime256v1",
        "-nodes",
    ];
    run(&[
        &["req", "-x509"][..],
        &ec,
        &["-keyout", "ca.key", "-out", "ca.pem", "-days", "2"],
        &[
            "-subj",
            "/CN=starfix test CA",
            "-addext",
            "basicConstraints=critical,CA:TRUE",
            "-addext",
            "keyUsage=critical,keyCertSign,cRLSign",
        ],
    ]
    .concat());
    run(&[
        &["req"][..],
        &ec,
        &[
            "-keyout",
            "server.key",
            "-out",
            "server.csr",
            "-subj",
            "/CN=localhost",
        ],
    ]
    .concat());
    std::fs::write(
        dir.join("server.ext"),
        "subjectAltName=DNS:localhost,IP:127.0.0.1\nbasicConstraints=CA:FALSE\n\
         keyUsage=digitalSignature\nextendedKeyUsage=serverAuth\n",
    )
    .expect("ext");
    run(&[
        "x509",
        "-req",
        "-in",
        "server.csr",
        "-CA",
        "ca.pem",
        "-CAkey",
        "ca.key",
        "-CAcreateserial",
        "-out",
        "server.pem",
        "-days",
        "2",
        "-extfile",
        "server.ext",
    ]);
    (
        dir.join("ca.pem"),
        dir.join("server.pem"),
        dir.join("server.key"),
    )
}
