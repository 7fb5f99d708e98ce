//! `systemctl reload` (SIGHUP) of the IERS files in a running starfixd, the expiry warning,
//! and the client limits: a simulated rig's recordings played at five times real time.

use starfix_testkit as recordings;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use crate::support::{free_port, scratch, start, wait_exit, Client, Daemon};
use serde_json::Value;

/// The scenario's start: 2026-06-01T00:00:00Z, MJD 61192 (= 40587 + 20605 days since 1970),
/// inside the bundled table (observed rows to 2026, predictions to 2027-12-03).
const START: &str = "2026-06-01T00:00:00Z";
const DAY: i64 = 61_192;

/// Simulates `duration_s` of a level rig (Sagitta 10 Hz, a J1939 SSI2 inclinometer 100 Hz (candump log: the service does not play stamped serial recordings), NMEA 1 Hz) into
/// `dir` and writes its rig.toml with 100-frame windows (a window every 10 s of data), the
/// recordings paced at x5 (a window every 2 s), TCP on a free port and `publish_extra`.
fn rig(dir: &Path, duration_s: f64, publish_extra: &str) -> (PathBuf, u16) {
    let text = format!(
        r#"
seed = 14
start = "{START}"
duration_s = {duration_s}
[site]
latitude_deg = 52.5
longitude_deg = 13.4
[rig]
window_frames = 100
[[sensor]]
name = "tracker"
role = "tracker"
protocol = "sagitta"
rate_hz = 10.0
[[sensor]]
name = "inclinometer"
role = "inclinometer"
protocol = "j1939-ssi2"
rate_hz = 100.0
[[sensor]]
name = "gnss"
role = "time"
protocol = "nmea"
rate_hz = 1.0
"#
    );
    let sc = sim::Scenario::from_toml(&text, "reload scenario").expect("scenario");
    sim::simulate(&sc)
        .expect("simulate")
        .write(dir)
        .expect("write");
    let path = dir.join("rig.toml");
    let mut t = crate::support::paced(
        &std::fs::read_to_string(&path).expect("rig.toml"),
        &["tracker.bin", "inclinometer.log", "gnss.nmea"],
        "x5",
    );
    let port = free_port();
    t.push_str(&format!(
        "\n[publish]\ntcp = \"127.0.0.1:{port}\"\nfile = \"fixes.ndjson\"\n{publish_extra}\n"
    ));
    std::fs::write(&path, t).expect("rig.toml");
    (path, port)
}

/// Replaces the rig's EOP file as an operator would (write beside it, rename over it).
fn install(dir: &Path, text: &str) -> PathBuf {
    let f = dir.join("eop/finals2000A.all");
    let tmp = dir.join("eop/finals2000A.all.new");
    std::fs::write(&tmp, text).expect("write eop");
    std::fs::rename(&tmp, &f).expect("rename eop");
    f
}

fn sighup(d: &Daemon) {
    let ok = Command::new("kill")
        .arg("-HUP")
        .arg(d.child.id().to_string())
        .status()
        .is_ok_and(|s| s.success());
    assert!(ok, "kill -HUP failed");
}

/// `?STATUS;` until `ok` holds of its `eop` (at most 20 s); the last STATUS.
fn status_until(c: &mut Client, ok: impl Fn(&Value) -> bool) -> Value {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        c.send("?STATUS;\n");
        let (_, s) = c.next_class("STATUS", Duration::from_secs(10));
        if ok(&s["eop"]) {
            return s;
        }
        assert!(Instant::now() < deadline, "STATUS never matched: {s:#}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn has_flag(fix: &Value, flag: &str) -> bool {
    fix["flags"]
        .as_array()
        .is_some_and(|f| f.iter().any(|x| x == flag))
}

fn stop(mut d: Daemon) {
    crate::support::sigterm(d.child.id());
    let _ = wait_exit(&mut d.child, Duration::from_secs(5));
}

fn log_lines(dir: &Path, needle: &str) -> Vec<String> {
    let f = std::fs::File::open(dir.join("starfixd.log")).expect("log");
    BufReader::new(f)
        .lines()
        .map_while(Result::ok)
        .filter(|l| l.contains(needle))
        .collect()
}

#[test]
fn a_good_shorter_file_is_loaded_on_sighup_and_later_fixes_are_flagged_expiring() {
    let dir = scratch("reload-good");
    let (cfg, port) = rig(&dir, 120.0, "");
    let d = start(&cfg, &dir);
    let mut c = Client::connect(port);
    c.send("?WATCH={\"enable\":true};\n");
    let (_, first) = c.next_class("FIX", Duration::from_secs(60));
    assert!(!has_flag(&first, "eop-expiring"), "{first:#}");
    // Before: the bundled table's last full day is 2027-12-02, MJD 61741.
    let s = status_until(&mut c, |e| e["days_left"].is_number());
    assert_eq!(s["eop"]["ends"], "2027-12-02", "{s:#}");
    assert_eq!(s["eop"]["days_left"], 61_741 - DAY, "{s:#}");
    assert_eq!(s["eop"]["error"], Value::Null);
    // A table whose last row is 0h of DAY + 11: it covers to DAY + 10, 10 days left.
    install(&dir, &recordings::trimmed_finals(DAY + 11));
    sighup(&d);
    let s = status_until(&mut c, |e| e["ends"] == "2026-06-11");
    assert_eq!(s["eop"]["days_left"], 10, "{s:#}");
    assert_eq!(s["eop"]["error"], Value::Null, "{s:#}");
    assert_eq!(s["eop"]["reloads"], 1, "{s:#}");
    assert_eq!(s["eop"]["expiring"], true, "{s:#}");
    // The window open at the reload keeps the old table; a later one is flagged.
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let (_, f) = c.next_class("FIX", Duration::from_secs(60));
        if has_flag(&f, "eop-expiring") {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "no eop-expiring FIX after the reload"
        );
    }
    stop(d);
    // One warning in the journal: the data spans one UTC day.
    let warned = log_lines(&dir, "10 days left");
    assert_eq!(warned.len(), 1, "{warned:#?}");
    assert!(warned[0].contains("2026-06-11"), "{}", warned[0]);
}

#[test]
fn a_broken_file_is_refused_on_sighup_and_fixes_continue() {
    let dir = scratch("reload-broken");
    let (cfg, port) = rig(&dir, 120.0, "");
    let d = start(&cfg, &dir);
    let mut c = Client::connect(port);
    c.send("?WATCH={\"enable\":true};\n");
    c.next_class("FIX", Duration::from_secs(60));
    // Line 5 with its MJD (columns 8–15) overwritten by letters.
    let good = std::fs::read_to_string(crate::support::eop_file()).expect("finals");
    let mut lines: Vec<String> = good.lines().map(str::to_string).collect();
    lines[4].replace_range(7..15, "notanmjd");
    let file = install(&dir, &(lines.join("\n") + "\n"));
    sighup(&d);
    let s = status_until(&mut c, |e| e["error"].is_string());
    let why = s["eop"]["error"].as_str().unwrap_or_default();
    assert!(
        why.contains(&file.display().to_string()) && why.contains("line 5"),
        "{why}"
    );
    assert_eq!(
        s["eop"]["ends"], "2027-12-02",
        "the table in use stays: {s:#}"
    );
    assert_eq!(s["eop"]["reloads_refused"], 1, "{s:#}");
    // Fixes go on with the table in use.
    for _ in 0..2 {
        let (_, f) = c.next_class("FIX", Duration::from_secs(30));
        assert!(!has_flag(&f, "eop-expiring"), "{f:#}");
    }
    stop(d);
    let refused = log_lines(&dir, "reload refused");
    assert_eq!(refused.len(), 1, "{refused:#?}");
    assert!(refused[0].contains("line 5"), "{}", refused[0]);
}

#[test]
fn past_the_end_windows_say_why_and_status_says_what_to_do() {
    let dir = scratch("reload-expired");
    let (cfg, port) = rig(&dir, 60.0, "");
    // A table whose last row is a week before the data.
    install(&dir, &recordings::trimmed_finals(DAY - 7));
    let d = start(&cfg, &dir);
    let mut c = Client::connect(port);
    c.send("?WATCH={\"enable\":true};\n");
    let (_, w) = c.next_class("WINDOW", Duration::from_secs(60));
    assert_eq!(w["reason"], "eop-expired", "{w:#}");
    assert!(
        w["detail"]
            .as_str()
            .unwrap_or_default()
            .contains("2026-05-24"),
        "{w:#}"
    );
    let s = status_until(&mut c, |e| e["days_left"].as_i64().is_some_and(|d| d < 0));
    let advice = s["eop"]["advice"].as_str().unwrap_or_default();
    assert!(advice.contains("systemctl reload starfixd"), "{s:#}");
    stop(d);
}

#[test]
fn idle_clients_are_closed_and_clients_over_the_limit_refused() {
    let dir = scratch("client-limits");
    let (cfg, port) = rig(&dir, 60.0, "client_idle_s = 1.0\nmax_clients = 2\n");
    let d = start(&cfg, &dir);
    let mut active = Client::connect(port);
    let silent = Client::connect(port);
    // A third while two are served: one ERROR, then end of stream.
    let third = std::net::TcpStream::connect(("127.0.0.1", port)).expect("connect");
    let mut lines = BufReader::new(third).lines();
    let e: Value =
        serde_json::from_str(&lines.next().expect("a line").expect("read")).expect("json");
    assert_eq!(e["class"], "ERROR", "{e:#}");
    assert!(
        e["message"]
            .as_str()
            .unwrap_or_default()
            .contains("max_clients"),
        "{e:#}"
    );
    assert!(lines.next().is_none(), "closed after the ERROR");
    // The silent one is closed after ~1 s; the one asking every 300 ms is not.
    let t0 = Instant::now();
    let mut closed = false;
    while t0.elapsed() < Duration::from_secs(5) {
        active.send("?POLL;\n");
        active.next_class("POLL", Duration::from_secs(5));
        if let Err(std::sync::mpsc::RecvTimeoutError::Disconnected) =
            silent.lines.recv_timeout(Duration::from_millis(300))
        {
            closed = true;
            break;
        }
    }
    assert!(closed, "the silent client was not closed");
    assert!(
        t0.elapsed() >= Duration::from_millis(500),
        "closed too early"
    );
    active.send("?STATUS;\n");
    let (_, s) = active.next_class("STATUS", Duration::from_secs(5));
    assert_eq!(s["clients_refused"], 1, "{s:#}");
    assert_eq!(s["clients_idle_closed"], 1, "{s:#}");
    assert_eq!(s["clients"], 1, "{s:#}");
    stop(d);
}
