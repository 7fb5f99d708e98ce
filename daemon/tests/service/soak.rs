//! Soaks (ignored by default: minutes each, release builds).
//!
//! `soak_cpu_and_memory`: CPU and memory of starfixd on a 10 Hz tracker and a 100 Hz
//! inclinometer over ptys in real time for `STARFIX_SOAK_S` seconds (default 180).
//! `soak_a_simulated_day`: 24 simulated hours with faults, replayed at x480;
//! `soak_twelve_hours_fast`: 12 of them at `pace = "fast"` (both run by .ci/run).
//! Run with `cargo test --release -p starfix-daemon --test service_soak -- --ignored --nocapture`.

mod support;

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use serde_json::Value;

use support::*;

#[test]
#[ignore = "a measurement of minutes, not a test"]
fn soak_cpu_and_memory() {
    let soak_s: f64 = std::env::var("STARFIX_SOAK_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(180.0);
    let Launched {
        sc,
        tcp,
        mut daemon,
        ports,
        ..
    } = launch("soak", soak_s + 20.0, 300);
    let pid = daemon.child.id();
    let mut watcher = Client::connect(tcp);
    watcher.send("?WATCH={\"enable\":true};\n");
    let (writer, stop, _log) = spawn_writer(
        sc,
        ports,
        Plan {
            unplug_at_s: None,
            outage_s: 0.0,
        },
    );
    // Warm-up, then measure.
    std::thread::sleep(Duration::from_secs(10));
    let hz = 100.0; // USER_HZ on Linux
    let (t0, c0, r0) = (Instant::now(), cpu_ticks(pid), rss_kb(pid));
    let mut rss_max = r0;
    let mut fixes = 0;
    while t0.elapsed().as_secs_f64() < soak_s {
        if let Ok((_, v)) = watcher.lines.recv_timeout(Duration::from_secs(1)) {
            if v["class"] == "FIX" {
                fixes += 1;
            }
        }
        rss_max = rss_max.max(rss_kb(pid));
    }
    let (dt, c1, r1) = (t0.elapsed().as_secs_f64(), cpu_ticks(pid), rss_kb(pid));
    let cpu = (c1 - c0) as f64 / hz / dt * 100.0;
    eprintln!(
        "soak {dt:.0} s ({} build): CPU {cpu:.2}% of a core, VmRSS {r0} kB → {r1} kB (max {rss_max} kB), {fixes} fixes",
        if cfg!(debug_assertions) { "debug" } else { "release" }
    );
    stop.store(true, Ordering::Relaxed);
    let _ = writer.join();
    sigterm(pid);
    let _ = wait_exit(&mut daemon.child, Duration::from_secs(3));
}

/// When the day's tracker dropouts start, seconds from the scenario start (20 s each).
fn dropout_starts_s(hours: f64) -> [f64; 3] {
    [1.0 / 6.0, 0.5, 5.0 / 6.0].map(|f: f64| (f * hours * 3600.0 * 10.0).round() / 10.0)
}

/// The day's scenario: a level rig (Sagitta 10 Hz, a J1939 SSI2 inclinometer 100 Hz on CAN —
/// the service plays candump logs, not stamped serial —, NMEA 1 Hz) with faults sprinkled
/// over the day: garbage and corrupt frames on every line, misidentified star fields, CAN
/// error frames, a tracker dropout every few hours.
fn day_scenario(hours: f64) -> sim::Scenario {
    let s = hours * 3600.0;
    // Dropouts of 20 s at 1/6, 1/2 and 5/6 of the run; CAN error frames at 1/4 and 3/4.
    let dropouts: Vec<String> = dropout_starts_s(hours)
        .iter()
        .map(|t| format!("{{ start_s = {t:.1}, duration_s = 20.0 }}"))
        .collect();
    let text = format!(
        r#"
seed = 24
start = "2025-03-01T00:00:00Z"
duration_s = {s}
[site]
latitude_deg = 52.5
longitude_deg = 13.4
[errors]
tracker_cross_arcsec = 15.0
tracker_roll_arcsec = 100.0
accel_ug = 100.0
[rig]
window_frames = 300
[[sensor]]
name = "tracker"
role = "tracker"
protocol = "sagitta"
rate_hz = 10.0
[sensor.faults]
garbage_per_s = 0.01
corrupt_fraction = 0.001
truncate_fraction = 0.0005
misidentified_fraction = 0.0005
dropout = [{}]
[[sensor]]
name = "inclinometer"
role = "inclinometer"
protocol = "j1939-ssi2"
rate_hz = 100.0
[sensor.faults]
garbage_per_s = 0.01
corrupt_fraction = 0.0002
error_frames = [{{ at_s = {:.1}, class = "bus-error" }}, {{ at_s = {:.1}, class = "protocol" }}]
[[sensor]]
name = "gnss"
role = "time"
protocol = "nmea"
rate_hz = 1.0
[sensor.faults]
corrupt_fraction = 0.001
"#,
        dropouts.join(", "),
        0.25 * s,
        0.75 * s
    );
    sim::Scenario::from_toml(&text, "soak day").expect("scenario")
}

/// POSIX µs of an ISO-8601 UTC time in a FIX or WINDOW.
fn posix_us(v: &Value) -> Option<i64> {
    pipeline::timefmt::parse_iso_posix_micros(v.as_str()?)
}

/// What the inclinometer's recording holds beyond its noise: SSI2 carries no checksum, so a
/// corrupted angle byte (the scenario's `corrupt_fraction`) decodes as a valid sample up to
/// hundreds of degrees off. Decoded with the service's own decoder, measured from the
/// median of the first 1001 samples (the rig is static).
struct TiltFaults {
    /// Time stamps (POSIX µs) of samples beyond 6 σ of the accelerometer noise: at 6 σ a
    /// normal sample does so with probability 2·10⁻⁹ per axis, ~0.03 times in a day at 100 Hz.
    outliers: Vec<i64>,
    /// Samples beyond `[session] turn_tilt_deg`: each closes the open window as a turn.
    swings: usize,
}

fn tilt_faults(cfg: &pipeline::config::Config, source: usize) -> TiltFaults {
    use pipeline::decoders::SourceDecoder;
    use protocols::candump::CandumpDecoder;
    use protocols::Observation;
    use std::io::Read;
    let src = &cfg.sources[source];
    let pipeline::config::Input::Replay { paths, .. } = &src.input else {
        panic!("source {source} is not a recording");
    };
    let mut dec = SourceDecoder::new(&src.protocol, &src.protocol_keys).expect("decoder");
    let six_sigma = 6.0 * cfg.errors.accel_ug * 1e-6_f64.to_degrees();
    let swing = cfg.session.turn_tilt_deg;
    let (mut first, mut reference) = (Vec::new(), None::<[f64; 2]>);
    let mut faults = TiltFaults {
        outliers: Vec::new(),
        swings: 0,
    };
    let mut lines = CandumpDecoder::new();
    let mut f = std::fs::File::open(&paths[0]).expect("inclinometer log");
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = f.read(&mut buf).expect("read");
        if n == 0 {
            break;
        }
        lines.feed_each(&buf[..n], |rec| {
            let Some((id, data)) = rec.frame.data() else {
                return;
            };
            let Some(Observation::Tilt(t)) = dec.handle_can(id, data) else {
                return;
            };
            let Some(r) = reference else {
                first.push(t.angles_deg);
                if first.len() == 1001 {
                    let median = |k: usize| {
                        let mut v: Vec<f64> = first.iter().map(|a| a[k]).collect();
                        v.sort_by(f64::total_cmp);
                        v[500]
                    };
                    reference = Some([median(0), median(1)]);
                }
                return;
            };
            let off = (t.angles_deg[0] - r[0])
                .abs()
                .max((t.angles_deg[1] - r[1]).abs());
            if off > six_sigma {
                faults.outliers.push(rec.time.device_time().micros);
            }
            if off > swing {
                faults.swings += 1;
            }
        });
    }
    faults
}

/// A simulated day (`STARFIX_SOAK_HOURS`, default 24) played through starfixd at
/// `STARFIX_SOAK_PACE` (default x480: a day in 3 minutes), a poller connecting and leaving
/// all along. Shows: RSS of the last simulated hour within 10 % of the first; every window
/// in the fix log as a FIX or a WINDOW, numbered without gaps; every discarded window
/// explained by a corrupted tilt sample the recording holds; the counters agreeing with the
/// log and the recordings; no client or source state left behind. Prints the figures (RSS
/// per hour, CPU per simulated hour). Run by .ci/run in release:
/// `cargo test --release -p starfix-daemon --test service_soak -- --ignored soak_a_simulated_day --nocapture`.
#[test]
#[ignore = "minutes in a release build; .ci/run runs it"]
fn soak_a_simulated_day() {
    let hours: f64 = std::env::var("STARFIX_SOAK_HOURS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(24.0);
    let pace = std::env::var("STARFIX_SOAK_PACE").unwrap_or_else(|_| "x480".into());
    soak(hours, &pace);
}

/// Twelve simulated hours (`STARFIX_FAST_HOURS`) at `pace = "fast"`: the three recordings
/// stay together in recorded time (a shared watermark), so every window is published as a
/// FIX or a WINDOW, with the day soak's checks (flat RSS included). Issue 13 item 5.
#[test]
#[ignore = "a minute or two in a release build; .ci/run runs it"]
fn soak_twelve_hours_fast() {
    let hours: f64 = std::env::var("STARFIX_FAST_HOURS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(12.0);
    soak(hours, "fast");
}

fn soak(hours: f64, pace: &str) {
    let dir = scratch(&format!("soak-{pace}"));
    let sc = day_scenario(hours);
    let t_gen = Instant::now();
    let rec = sim::simulate(&sc).expect("simulate");
    rec.write(&dir).expect("write recordings");
    let frames_written: Vec<u64> = rec.truth.sensors.iter().map(|s| s.frames).collect();
    drop(rec);
    eprintln!(
        "soak: {hours} h simulated in {:.0} s",
        t_gen.elapsed().as_secs_f64()
    );
    let cfg = dir.join("rig.toml");
    let mut t = paced(
        &std::fs::read_to_string(&cfg).expect("rig.toml"),
        &["tracker.bin", "inclinometer.log", "gnss.nmea"],
        pace,
    );
    let port = free_port();
    t.push_str(&format!(
        "\n[publish]\ntcp = \"127.0.0.1:{port}\"\nfile = \"fixes.ndjson\"\nfsync = \"never\"\n"
    ));
    std::fs::write(&cfg, t).expect("rig.toml");
    let config = pipeline::config::Config::load(&cfg).expect("config");
    let start_us = posix_us(&Value::from(sc.start.clone())).expect("scenario start");

    let mut daemon = start(&cfg, &dir);
    let pid = daemon.child.id();
    let t0 = Instant::now();
    let c0 = cpu_ticks(pid);
    let mut watcher = Client::connect(port);
    watcher.send("?WATCH={\"enable\":true};\n");
    // (simulated hour, RSS kB) every 100 ms of wall time, the hour that of the latest window
    // published (recorded time, whatever the pace); a poller every 2 s.
    let mut rss: Vec<(usize, u64)> = Vec::new();
    let mut hour = 0usize;
    let mut polls = 0u64;
    let (mut last_poll, mut last_rss) = (Instant::now(), Instant::now());
    let mut finished = 0;
    // x480: a day in 3 minutes; `fast` has no paced time: 10 minutes is far beyond it.
    let limit_s = match pace.trim_start_matches('x').parse::<f64>() {
        Ok(n) => hours * 3600.0 / n * 3.0 + 60.0,
        Err(_) => 600.0,
    };
    while finished < 3 {
        assert!(
            t0.elapsed().as_secs_f64() < limit_s,
            "the recording did not play out in {limit_s:.0} s"
        );
        match watcher.lines.recv_timeout(Duration::from_millis(50)) {
            Ok((_, v)) if v["class"] == "SOURCE" && v["state"] == "finished" => finished += 1,
            Ok((_, v)) if v["class"] == "FIX" || v["class"] == "WINDOW" => {
                if let Some(t) = posix_us(&v["time"]) {
                    hour = ((t - start_us).max(0) / 3_600_000_000) as usize;
                }
            }
            _ => {}
        }
        if last_rss.elapsed() >= Duration::from_millis(100) {
            last_rss = Instant::now();
            rss.push((hour, rss_kb(pid)));
        }
        if last_poll.elapsed() >= Duration::from_secs(2) {
            last_poll = Instant::now();
            let mut p = Client::connect(port);
            p.send("?POLL;\n");
            p.next_class("POLL", Duration::from_secs(5));
            // Closed for good: the reader thread's clone would keep the socket open.
            let _ = p.stream.shutdown(std::net::Shutdown::Both);
            polls += 1;
        }
    }
    // Let the last window be solved and logged.
    std::thread::sleep(Duration::from_secs(2));
    watcher.send("?STATUS;?DEVICES;\n");
    let (_, status) = watcher.next_class("STATUS", Duration::from_secs(5));
    let (_, devices) = watcher.next_class("DEVICES", Duration::from_secs(5));
    let dt = t0.elapsed().as_secs_f64();
    let cpu_s = (cpu_ticks(pid) - c0) as f64 / 100.0; // USER_HZ
    sigterm(pid);
    let _ = wait_exit(&mut daemon.child, Duration::from_secs(5));

    // RSS by simulated hour: the first and the last full hour.
    let mean = |h: usize| {
        let v: Vec<u64> = rss
            .iter()
            .filter(|(x, _)| *x == h)
            .map(|(_, r)| *r)
            .collect();
        v.iter().sum::<u64>() as f64 / v.len().max(1) as f64
    };
    let last_h = (hours as usize).saturating_sub(1);
    let (first, last) = (mean(0), mean(last_h));
    let max = rss.iter().map(|(_, r)| *r).max().unwrap_or(0);
    let hourly: Vec<u64> = (0..=last_h).map(|h| mean(h) as u64).collect();
    eprintln!("soak: VmRSS kB by simulated hour {hourly:?}");

    // The log: every window a FIX or a WINDOW; windows numbered 1..=n without gaps.
    let log = std::fs::read_to_string(dir.join("fixes.ndjson")).expect("fix log");
    let objs: Vec<Value> = log
        .lines()
        .map(|l| serde_json::from_str(l).expect("log line is JSON"))
        .collect();
    let fixes: Vec<&Value> = objs.iter().filter(|o| o["class"] == "FIX").collect();
    let windows: Vec<&Value> = objs.iter().filter(|o| o["class"] == "WINDOW").collect();
    let mut reasons = std::collections::BTreeMap::<String, usize>::new();
    for w in &windows {
        *reasons
            .entry(w["reason"].as_str().unwrap_or("?").into())
            .or_default() += 1;
    }
    let faults = tilt_faults(&config, 1);
    eprintln!(
        "soak: {hours} h at {pace} in {dt:.0} s wall; CPU {cpu_s:.1} s ({:.2} s per simulated hour); \
         VmRSS first hour {first:.0} kB, last hour {last:.0} kB, max {max} kB; \
         {} FIX + {} WINDOW {reasons:?}; {polls} pollers; the tilt log: {} samples beyond 6 σ, \
         {} beyond the turn threshold",
        cpu_s / hours,
        fixes.len(),
        windows.len(),
        faults.outliers.len(),
        faults.swings
    );
    // FIX seq 1..=n in order; WINDOW numbers (FIX and WINDOW counted together) cover the
    // rest: every window number up to the last appears exactly once.
    for (i, f) in fixes.iter().enumerate() {
        assert_eq!(f["seq"], i as u64 + 1, "FIX seq");
    }
    let total = fixes.len() + windows.len();
    let mut numbered: Vec<u64> = windows
        .iter()
        .filter_map(|w| w["window"].as_u64())
        .collect();
    numbered.sort_unstable();
    numbered.dedup();
    assert_eq!(numbered.len(), windows.len(), "WINDOW numbers repeat");
    assert!(
        numbered.last().is_none_or(|&n| n as usize <= total),
        "a WINDOW past the count"
    );
    // Windows: one per 300 decoded tracker frames (dropped ones count), but for those a turn
    // closed early (`partial`: a swing sample, or a dropout of more than turn_gap_s), and
    // ± the partial last. A FIX counts its rejected frames apart.
    let tracker = &devices["devices"][0];
    let decoded = tracker["frames"].as_u64().expect("tracker frames");
    let frames_of = |o: &Value| {
        o["frames"].as_u64().unwrap_or(0) + o["rejected"].as_array().map_or(0, |r| r.len() as u64)
    };
    let partial: Vec<&Value> = objs
        .iter()
        .filter(|o| {
            (o["class"] == "FIX" || o["class"] == "WINDOW")
                && o["flags"]
                    .as_array()
                    .is_some_and(|f| f.iter().any(|x| x == "partial"))
        })
        .collect();
    let in_partial: u64 = partial.iter().map(|o| frames_of(o)).sum();
    let expected = partial.len() as f64 + decoded.saturating_sub(in_partial) as f64 / 300.0;
    assert!(
        (total as f64 - expected).abs() <= 1.0 + 0.002 * expected,
        "{total} windows for {decoded} tracker frames, {} partial windows holding {in_partial}",
        partial.len()
    );
    // Turns: the swing samples the recording holds and the three 20 s tracker dropouts.
    assert!(
        partial.len() <= faults.swings + dropout_starts_s(hours).len() + 1,
        "{} partial windows, {} swing samples",
        partial.len(),
        faults.swings
    );
    // Every discarded window is an injected fault: it holds a corrupted tilt sample (or the
    // one that closed it lies just past it: a second either side of its span), or a tracker
    // dropout began within a second after it (the turn gap closed it short); or it is the
    // last, cut short by the end of the recording.
    let dropouts_us = dropout_starts_s(hours).map(|t| start_us + (t * 1e6) as i64);
    for w in &windows {
        let (Some(a), Some(b)) = (posix_us(&w["start"]), posix_us(&w["end"])) else {
            panic!("WINDOW without start/end: {w}");
        };
        let i = faults.outliers.partition_point(|&t| t < a - 1_000_000);
        let corrupted = faults.outliers.get(i).is_some_and(|&t| t <= b + 1_000_000);
        let dropout = dropouts_us.iter().any(|&d| d >= b && d <= b + 1_000_000);
        let last = w["window"].as_u64() == Some(total as u64);
        assert!(
            corrupted || dropout || last,
            "discarded without a fault: {w}"
        );
    }
    // Every discarded window says why, with a reason the docs list.
    for r in reasons.keys() {
        assert!(
            [
                "motion",
                "too-few-frames",
                "too-few-tilt-samples",
                "solve-failed"
            ]
            .contains(&r.as_str()),
            "WINDOW reason {r}"
        );
    }
    assert!(!fixes.is_empty(), "no fix");
    // Counters against the log and the recordings.
    assert_eq!(status["fixes"], fixes.len() as u64, "{status:#}");
    assert_eq!(status["sink_dropped"], 0, "{status:#}");
    for (s, written) in devices["devices"]
        .as_array()
        .expect("devices")
        .iter()
        .zip(&frames_written)
    {
        let got = s["frames"].as_u64().unwrap_or(0);
        // The NMEA writer sends a ZDA and an RMC each second: two observations a frame.
        let written = &if s["protocol"] == "nmea" {
            2 * *written
        } else {
            *written
        };
        // Every frame written is decoded but for the corrupted and truncated ones (≤ 0.2 %).
        assert!(
            got <= *written && got as f64 >= 0.997 * *written as f64,
            "{}: {got} of {written} frames decoded",
            s["name"]
        );
        assert_eq!(s["dropped"], 0, "{s:#}");
        assert_eq!(s["state"], "finished", "{s:#}");
    }
    // No client state left: only the watcher is connected; every poller was counted.
    assert_eq!(status["clients"], 1, "{status:#}");
    assert_eq!(status["clients_total"], polls + 1, "{status:#}");
    assert_eq!(status["clients_dropped"], 0, "{status:#}");
    // Memory: the last hour within 10 % of the first.
    assert!(
        last <= first * 1.10 && last >= first * 0.90,
        "VmRSS first hour {first:.0} kB, last hour {last:.0} kB"
    );
    // Passed: the recordings (0.25 GB per 12 h) go; a failure keeps them to look at.
    let _ = std::fs::remove_dir_all(&dir);
}
