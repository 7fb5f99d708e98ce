//! starfixd on pseudo-terminals: Sagitta, a Jewell inclinometer and NMEA written in real time
//! → FIX on TCP within milliseconds of its window closing; the tracker's pty is closed and a
//! new one appears under the same name → the source reports down, recovers, and fixes resume;
//! SIGTERM → exit 0 within 1 s with every published FIX in the file log.

use std::collections::BTreeSet;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use crate::support::*;

/// Window of 20 frames = 2 s at 10 Hz.
const FRAMES: u32 = 20;
const DURATION_S: f64 = 30.0;
const UNPLUG_AT_S: f64 = 12.0;
const OUTAGE_S: f64 = 2.0;

#[test]
fn serial_rig_publishes_recovers_and_stops_cleanly() {
    let Launched {
        dir,
        start_us,
        sc,
        tcp,
        mut daemon,
        ports,
    } = launch("serial", DURATION_S, FRAMES);
    let mut watcher = Client::connect(tcp);
    watcher.send("?WATCH={\"enable\":true};\n");
    let (_, devices) = watcher.next_class("DEVICES", Duration::from_secs(5));
    assert_eq!(devices["devices"].as_array().map(Vec::len), Some(3));
    watcher.next_class("WATCH", Duration::from_secs(5));

    let (writer, stop, log) = spawn_writer(
        sc,
        ports,
        Plan {
            unplug_at_s: Some(UNPLUG_AT_S),
            outage_s: OUTAGE_S,
        },
    );

    let t_end = Instant::now() + Duration::from_secs_f64(DURATION_S + 4.0);
    let mut fixes = Vec::new();
    let mut tracker_states = Vec::new();
    while Instant::now() < t_end {
        let Ok((at, v)) = watcher.lines.recv_timeout(Duration::from_millis(200)) else {
            continue;
        };
        match v["class"].as_str() {
            Some("FIX") => fixes.push((at, v)),
            Some("SOURCE") if v["name"] == "tracker" => tracker_states.push((
                v["state"].as_str().unwrap_or("").to_string(),
                v["reconnects"].as_u64(),
            )),
            _ => {}
        }
    }
    stop.store(true, Ordering::Relaxed);
    let _ports = writer.join().expect("writer");

    // Fixes before and after the outage.
    let start_s = start_us as f64 / 1e6;
    let rel = |v: &serde_json::Value| {
        v["time"]
            .as_str()
            .and_then(pipeline::timefmt::parse_iso_posix_micros)
            .map(|us| us as f64 / 1e6 - start_s)
            .unwrap_or(f64::NAN)
    };
    let before = fixes.iter().filter(|(_, v)| rel(v) < UNPLUG_AT_S).count();
    let after = fixes
        .iter()
        .filter(|(_, v)| rel(v) > UNPLUG_AT_S + OUTAGE_S)
        .count();
    eprintln!(
        "fixes: {} ({before} before the outage, {after} after); tracker states {tracker_states:?}",
        fixes.len()
    );
    assert!(before >= 3, "fixes before the outage: {before}");
    assert!(after >= 3, "fixes after the outage: {after}");

    // The outage was reported and recovered from.
    let down = tracker_states.iter().position(|(s, _)| s == "down");
    assert!(
        down.is_some(),
        "no SOURCE down for the tracker: {tracker_states:?}"
    );
    let reconnects_before = tracker_states
        .iter()
        .take(down.unwrap_or(0))
        .filter_map(|(_, r)| *r)
        .max()
        .unwrap_or(0);
    let reopened = tracker_states
        .iter()
        .enumerate()
        .find(|(i, (s, r))| Some(*i) > down && s == "open" && *r == Some(reconnects_before + 1));
    assert!(
        reopened.is_some(),
        "no SOURCE open with one more reconnect: {tracker_states:?}"
    );

    // Latency: a window closes when the pipeline sees the first tilt sample past its last
    // tracker frame (`end`); from writing that sample into the pty to the FIX on TCP.
    let writes = log.lock().expect("log").clone();
    let mut lat_ms: Vec<f64> = Vec::new();
    for (at, v) in &fixes {
        let Some(end_us) = v["end"]
            .as_str()
            .and_then(pipeline::timefmt::parse_iso_posix_micros)
        else {
            continue;
        };
        // Windows next to the outage close late by design (the pipeline waits for frames),
        // and so does the first (the clock model has too few time marks yet).
        let end_rel = (end_us - start_us) as f64 / 1e6;
        let near_outage = end_rel > UNPLUG_AT_S - 0.5 && end_rel < UNPLUG_AT_S + OUTAGE_S + 2.5;
        if near_outage || v["seq"] == 1 {
            continue;
        }
        if let Some((_, wrote)) = writes.iter().find(|(t, _)| *t > end_us) {
            let ms = if *at >= *wrote {
                at.duration_since(*wrote).as_secs_f64() * 1e3
            } else {
                -(wrote.duration_since(*at).as_secs_f64() * 1e3)
            };
            eprintln!("  fix seq {} end {end_rel:.3} s: {ms:.2} ms", v["seq"]);
            lat_ms.push(ms);
        }
    }
    lat_ms.sort_by(f64::total_cmp);
    let median = lat_ms.get(lat_ms.len() / 2).copied().unwrap_or(f64::NAN);
    let max = lat_ms.last().copied().unwrap_or(f64::NAN);
    eprintln!(
        "window close → FIX on TCP, ms (sorted): {lat_ms:.2?}; median {median:.2}, max {max:.2}"
    );
    assert!(lat_ms.len() >= 5);
    // The figure includes the solve of the window (Karcher mean, corrections, covariance):
    // a fraction of a millisecond optimised, tens to hundreds of milliseconds in an
    // unoptimised debug build on a loaded machine. So the 5 ms bound holds for an optimised
    // build (`cargo test --release`); a debug build is held to "well inside the next
    // window", which still catches a service that waits for a tick or for more input.
    let (median_max, max_max) = if cfg!(debug_assertions) {
        (500.0, 1500.0)
    } else {
        (5.0, 20.0)
    };
    assert!(median < median_max, "median latency {median:.2} ms");
    assert!(max < max_max, "max latency {max:.2} ms");

    // SIGTERM: exit 0 within a second, with every FIX seen on TCP in the file log.
    let pid = daemon.child.id();
    sigterm(pid);
    let (status, took) =
        wait_exit(&mut daemon.child, Duration::from_secs(3)).expect("starfixd did not exit");
    eprintln!("SIGTERM → exit {status} in {took:?}");
    assert!(status.success(), "exit status {status}");
    assert!(took < Duration::from_secs(1), "shutdown took {took:?}");
    // A FIX published during shutdown may miss the socket; none may miss the file.
    std::thread::sleep(Duration::from_millis(50));
    while let Ok((_, v)) = watcher.lines.try_recv() {
        if v["class"] == "FIX" {
            fixes.push((Instant::now(), v));
        }
    }
    let text = std::fs::read_to_string(dir.join("fixes.ndjson")).expect("file log");
    let mut logged = BTreeSet::new();
    for line in text.lines() {
        let v: serde_json::Value = serde_json::from_str(line).expect("file log line is JSON");
        if v["class"] == "FIX" {
            logged.insert(v["seq"].as_u64().unwrap_or(0));
        }
    }
    let seen: BTreeSet<u64> = fixes
        .iter()
        .filter_map(|(_, v)| v["seq"].as_u64())
        .collect();
    assert!(seen.is_subset(&logged), "TCP {seen:?} vs log {logged:?}");
    let n = logged.len() as u64;
    assert_eq!(
        logged,
        (1..=n).collect::<BTreeSet<u64>>(),
        "seq gaps in the file log"
    );
}
