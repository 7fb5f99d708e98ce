//! Misbehaving clients never hurt the others: one that floods requests and never reads,
//! 100 connecting at once, a 1 MB request line. A watching client keeps getting every FIX
//! on time, the bad ones are answered or dropped and counted, and memory stays flat.

use std::io::Write;
use std::net::TcpStream;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use crate::support::*;

const DURATION_S: f64 = 45.0;
/// 20 frames at 10 Hz: a FIX every 2 s.
const FRAMES: u32 = 20;

#[test]
fn bad_clients_do_not_hurt_good_ones() {
    let Launched {
        dir,
        sc,
        tcp,
        mut daemon,
        ports,
        ..
    } = launch("clients", DURATION_S, FRAMES);
    let pid = daemon.child.id();
    let mut good = Client::connect(tcp);
    good.send("?WATCH={\"enable\":true};\n");
    let (writer, stop, _log) = spawn_writer(
        sc,
        ports,
        Plan {
            unplug_at_s: None,
            outage_s: 0.0,
        },
    );
    // Warm up: two fixes, then the baseline memory.
    good.next_class("FIX", Duration::from_secs(20));
    good.next_class("FIX", Duration::from_secs(10));
    let rss0 = rss_kb(pid);

    // 1. A client that floods `?DEVICES;` and never reads: its answers pile up until its
    // queue is full, then it is dropped.
    let slow = std::thread::spawn(move || {
        let mut s = TcpStream::connect(("127.0.0.1", tcp)).expect("connect");
        // Within the request-line bound, so every request is answered (a DEVICES each).
        let req = "?DEVICES;".repeat(300) + "\n";
        let t0 = Instant::now();
        let mut sent = 0usize;
        while t0.elapsed() < Duration::from_secs(10) {
            if s.write_all(req.as_bytes()).is_err() {
                return (sent, true);
            }
            sent += req.len();
        }
        (sent, false)
    });

    // 2. 100 clients at once, each watching; each must get a FIX.
    let crowd: Vec<_> = (0..100)
        .map(|_| {
            std::thread::spawn(move || {
                let mut c = Client::connect(tcp);
                c.send("?WATCH={\"enable\":true};\n");
                c.next_class("FIX", Duration::from_secs(10)).1["seq"].as_u64()
            })
        })
        .collect();

    // 3. A 1 MB request line, then a good request on the same connection.
    let mut big = Client::connect(tcp);
    let mut line = vec![b'x'; 1 << 20];
    line.extend_from_slice(b"\n?POLL;\n");
    big.stream.write_all(&line).expect("send 1 MB");
    let (_, err) = big.next_class("ERROR", Duration::from_secs(5));
    assert!(
        err["message"]
            .as_str()
            .unwrap_or("")
            .contains("longer than"),
        "{err}"
    );
    let (_, poll) = big.next_class("POLL", Duration::from_secs(5));
    assert_eq!(poll["fix"]["class"], "FIX", "{poll}");

    let served = crowd
        .into_iter()
        .map(|h| h.join().ok().flatten())
        .filter(Option::is_some)
        .count();
    assert_eq!(served, 100, "clients of the crowd that got a FIX");
    let (sent, cut_off) = slow.join().expect("slow client");
    eprintln!("flooding client: sent {sent} bytes, cut off by the server: {cut_off}");
    assert!(cut_off, "the non-reading client was never dropped");

    // The good client: every FIX, none late, through all of it.
    let t_watch = Instant::now();
    let mut seqs = Vec::new();
    let mut last = Instant::now();
    let mut worst_gap = Duration::ZERO;
    while t_watch.elapsed() < Duration::from_secs(12) {
        if let Ok((at, v)) = good.lines.recv_timeout(Duration::from_millis(100)) {
            if v["class"] == "FIX" {
                worst_gap = worst_gap.max(at.duration_since(last));
                last = at;
                seqs.push(v["seq"].as_u64().unwrap_or(0));
            }
        }
    }
    eprintln!("good client: fixes {seqs:?}, worst gap {worst_gap:?}");
    assert!(seqs.len() >= 4);
    assert!(
        seqs.windows(2).all(|w| w[1] == w[0] + 1),
        "good client missed a FIX: {seqs:?}"
    );
    assert!(
        worst_gap < Duration::from_millis(2500),
        "FIX late by {worst_gap:?}"
    );

    // The counters say what happened.
    good.send("?STATUS;\n");
    let (_, status) = good.next_class("STATUS", Duration::from_secs(2));
    eprintln!("{status}");
    assert!(status["clients_dropped"].as_u64() >= Some(1), "{status}");
    assert!(status["bad_requests"].as_u64() >= Some(1), "{status}");

    // Memory stays flat: every dropped and closed client is gone.
    drop(big);
    std::thread::sleep(Duration::from_millis(500));
    let rss1 = rss_kb(pid);
    eprintln!("VmRSS before {rss0} kB, after {rss1} kB");
    assert!(rss1 < rss0 + 4096, "RSS grew from {rss0} kB to {rss1} kB");

    // logrotate: the log is moved away, SIGHUP, and the next FIX lands in a new file.
    let log = dir.join("fixes.ndjson");
    let rotated = dir.join("fixes.ndjson.1");
    std::fs::rename(&log, &rotated).expect("rotate");
    let ok = std::process::Command::new("kill")
        .args(["-HUP", &pid.to_string()])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    assert!(ok, "kill -HUP");
    let (_, fix) = good.next_class("FIX", Duration::from_secs(10));
    std::thread::sleep(Duration::from_millis(200));
    let new = std::fs::read_to_string(&log).expect("a new log after SIGHUP");
    let seq = fix["seq"].as_u64();
    assert!(
        new.lines()
            .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
            .any(|v| v["class"] == "FIX" && v["seq"].as_u64() == seq),
        "FIX {seq:?} not in the reopened log"
    );

    stop.store(true, Ordering::Relaxed);
    let _ = writer.join();
    sigterm(pid);
    let (st, _) = wait_exit(&mut daemon.child, Duration::from_secs(3)).expect("exit");
    assert!(st.success());
}
