//! The scenarios both brokers run. Each module starts its own broker and collector, passes
//! in what differs, and keeps the checks that only hold for its broker.

use std::path::Path;
use std::time::Duration;

use serde_json::Value;

use super::support::{free_port, start};
use super::*;

/// What a fleet's collector subscribed to `starfix/rig/#` received.
pub trait Collector {
    /// Every (topic, payload) received, in arrival order.
    fn messages(&self) -> Vec<(String, String)>;

    /// The JSON payloads received on `topic`, in arrival order.
    fn of(&self, topic: &str) -> Vec<Value> {
        self.messages()
            .iter()
            .filter(|(t, _)| t == topic)
            .filter_map(|(_, p)| serde_json::from_str(p).ok())
            .collect()
    }

    /// The `seq` of every FIX received, in arrival order.
    fn fix_seqs(&self) -> Vec<u64> {
        self.of("starfix/rig/fix")
            .iter()
            .filter_map(|v| v["seq"].as_u64())
            .collect()
    }

    /// Every topic received, once, in order of first arrival.
    fn topics(&self) -> Vec<String> {
        let mut seen = Vec::new();
        for (t, _) in self.messages() {
            if !seen.contains(&t) {
                seen.push(t);
            }
        }
        seen
    }
}

/// Polls STATUS on `tcp` until `cond` holds and returns it.
pub fn status_when(
    tcp: u16,
    what: &str,
    within: Duration,
    mut cond: impl FnMut(&Value) -> bool,
) -> Value {
    let mut st = Value::Null;
    wait_until(what, within, || {
        st = status(tcp);
        cond(&st)
    });
    st
}

/// starfixd logs in with `keys` to the broker `c` collects from. Once fixes arrive, `down`
/// takes the broker away for 10 s while fixes keep coming (5 windows) and `up` brings it
/// back, given what `down` returned and the rig's configuration; what `up` returns is kept
/// to the end. Every FIX logged arrives, in order, the outage's too. Returns the last STATUS
/// before starfixd stops.
pub fn outage<C: Collector, D, U>(
    dir: &Path,
    keys: &str,
    c: &mut C,
    down: impl FnOnce(&mut C) -> D,
    up: impl FnOnce(&mut C, D, &Path) -> U,
) -> Value {
    let tcp = free_port();
    // 40 s of recording: 20 windows of 2 s.
    let cfg = rig(dir, "rec", "2026-03-20T21:00:00Z", 40.0, tcp, keys);
    let daemon = start(&cfg, dir);
    wait_until("three fixes at the broker", Duration::from_secs(30), || {
        c.fix_seqs().len() >= 3
    });
    // The password was accepted: connected, and the retained online flag is true.
    let st = status(tcp);
    assert_eq!(st["mqtt"]["state"], "connected", "{st}");
    assert!(
        c.of("starfix/rig/online").contains(&Value::Bool(true)),
        "{:?}",
        c.topics()
    );

    let away = down(c);
    std::thread::sleep(Duration::from_secs(5));
    let st = status(tcp);
    assert_ne!(st["mqtt"]["state"], "connected", "{st}");
    assert!(st["mqtt"]["last_error"].is_string(), "{st}");
    assert!(st["mqtt"]["spooled"].as_u64() >= Some(1), "{st}");
    std::thread::sleep(Duration::from_secs(5));
    let _back = up(c, away, &cfg);

    // The recording plays out; everything logged arrives.
    wait_until("the recording to play out", Duration::from_secs(60), || {
        logged(&cfg).len() >= 19
    });
    all_delivered(&cfg, Duration::from_secs(30), || c.fix_seqs());
    let st = status(tcp);
    assert_eq!(st["mqtt"]["state"], "connected", "{st}");
    assert_eq!(st["mqtt"]["spooled"], 0, "{st}");
    assert_eq!(st["mqtt"]["dropped"], 0, "{st}");
    // Retained status reached the broker too.
    assert!(!c.of("starfix/rig/status").is_empty());
    stop_daemon(daemon);
    // A clean stop says so.
    wait_until("online = false", Duration::from_secs(5), || {
        c.of("starfix/rig/online").last() == Some(&Value::Bool(false))
    });
    st
}

/// starfixd logs in with the wrong password in `keys`; `check` is given its STATUS port
/// while it runs.
pub fn wrong_password(dir: &Path, keys: &str, check: impl FnOnce(u16)) {
    let tcp = free_port();
    let cfg = rig(dir, "rec", "2026-03-20T21:00:00Z", 20.0, tcp, keys);
    let daemon = start(&cfg, dir);
    check(tcp);
    stop_daemon(daemon);
}

/// With no broker on `port`, run 1 spools its fixes and stops; then `up` starts the broker
/// and its collector, and run 2 (another recording, an hour later) delivers run 1's fixes
/// first, in order.
pub fn spool_across_restart<C: Collector>(dir: &Path, port: u16, up: impl FnOnce() -> C) {
    let spool = dir.join("spool");
    let tcp = free_port();
    let run = |name: &str, at: &str| rig(dir, name, at, 8.0, tcp, &mqtt_keys(port, &spool, ""));
    let cfg1 = run("run1", "2026-03-20T21:00:00Z");
    let d1 = start(&cfg1, dir);
    wait_until("run 1's fixes", Duration::from_secs(30), || {
        logged(&cfg1).len() >= 3
    });
    let st = status(tcp);
    assert!(st["mqtt"]["spooled"].as_u64() >= Some(3), "{st}");
    stop_daemon(d1);
    let run1: Vec<String> = logged_fixes(&cfg1)
        .iter()
        .filter_map(|v| v["time"].as_str().map(String::from))
        .collect();
    assert!(
        std::fs::read_dir(&spool).expect("spool").count() > 1,
        "segments and head on disk"
    );

    let c = up();
    let cfg2 = run("run2", "2026-03-20T22:00:00Z");
    let d2 = start(&cfg2, dir);
    wait_until("run 1's spooled fixes", Duration::from_secs(30), || {
        c.of("starfix/rig/fix").len() > run1.len()
    });
    let times: Vec<String> = c
        .of("starfix/rig/fix")
        .iter()
        .filter_map(|v| v["time"].as_str().map(String::from))
        .collect();
    assert_eq!(
        times[..run1.len()],
        run1[..],
        "spooled fixes first, in order"
    );
    assert!(times[run1.len()].starts_with("2026-03-20T22"), "{times:?}");
    stop_daemon(d2);
}

/// The TLS broker on `port` has a certificate from `ca` (made with [`make_ca`] in `dir`);
/// `c` collects from it. A starfixd trusting `ca` delivers; one trusting another CA is
/// refused by the TLS handshake, reports it and delivers nothing, keeping everything in
/// its spool.
pub fn tls(dir: &Path, port: u16, ca: &Path, c: &impl Collector) {
    let tcp = free_port();
    let keys = tls_keys(port, ca, &dir.join("spool"));
    let cfg = rig(dir, "rec", "2026-03-20T21:00:00Z", 8.0, tcp, &keys);
    let daemon = start(&cfg, dir);
    wait_until("a fix over TLS", Duration::from_secs(30), || {
        !c.fix_seqs().is_empty()
    });
    assert_eq!(
        status(tcp)["mqtt"]["broker"],
        format!("mqtts://localhost:{port}")
    );
    stop_daemon(daemon);

    let other = dir.join("other");
    std::fs::create_dir_all(&other).expect("dir");
    let (other_ca, _, _) = make_ca(&other);
    let tcp = free_port();
    let keys = tls_keys(port, &other_ca, &dir.join("spool2"));
    let cfg = rig(dir, "rec2", "2026-03-20T21:00:00Z", 8.0, tcp, &keys);
    let daemon = start(&cfg, dir);
    let st = status_when(
        tcp,
        "a TLS error in STATUS",
        Duration::from_secs(30),
        |st| {
            st["mqtt"]["last_error"]
                .as_str()
                .is_some_and(|e| e.contains("TLS") || e.contains("certificate"))
        },
    );
    assert_eq!(st["mqtt"]["state"], "down", "{st}");
    assert_eq!(st["mqtt"]["delivered"], 0, "{st}");
    stop_daemon(daemon);
}
