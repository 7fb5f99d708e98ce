//! Not a timed test (ignored by default): CPU and memory of starfixd on a 10 Hz tracker and a
//! 100 Hz inclinometer over ptys for `STARFIX_SOAK_S` seconds (default 180). Run with
//! `cargo test --release -p starfix-daemon --test service_soak -- --ignored --nocapture`.

mod service_common;

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use service_common::*;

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
