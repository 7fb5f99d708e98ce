//! `starfix monitor` under a real terminal (tmux: send-keys to type, capture-pane to read
//! the screen) and `starfix pipe`, both against a real starfixd replaying a simulated rig.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::support::{free_port, replay_rig, scratch, sigterm, start, wait_exit};
use serde_json::Value;

/// A private tmux server (its own socket), killed when dropped.
struct Tmux {
    socket: String,
}

impl Tmux {
    fn new(cmd: &str) -> Tmux {
        let t = Tmux {
            socket: format!("starfix-test-{}", std::process::id()),
        };
        let ok = t
            .cmd(&[
                "new-session",
                "-d",
                "-s",
                "mon",
                "-x",
                "110",
                "-y",
                "36",
                cmd,
            ])
            .status
            .success();
        assert!(ok, "tmux new-session (apt-get install tmux)");
        t
    }

    fn cmd(&self, args: &[&str]) -> std::process::Output {
        Command::new("tmux")
            .args(["-L", &self.socket])
            .args(args)
            .stdin(Stdio::null())
            .output()
            .expect("tmux")
    }

    fn screen(&self) -> String {
        String::from_utf8_lossy(&self.cmd(&["capture-pane", "-p", "-t", "mon"]).stdout).into_owned()
    }

    fn wait_for(&self, what: &str, within: Duration, f: impl Fn(&str) -> bool) -> String {
        let deadline = Instant::now() + within;
        loop {
            let s = self.screen();
            if f(&s) {
                return s;
            }
            assert!(
                Instant::now() < deadline,
                "screen never showed {what}:\n{s}"
            );
            std::thread::sleep(Duration::from_millis(200));
        }
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = self.cmd(&["kill-server"]);
    }
}

#[test]
fn monitor_shows_the_fix_says_disconnected_and_recovers() {
    let dir = scratch("monitor");
    let tcp = free_port();
    // 60 s of recording at 2 s windows; the simulated site is 52.5 N 13.4 E.
    let cfg = replay_rig(&dir, "rec", "2026-03-20T21:00:00Z", 60.0, tcp, "");
    let monitor = format!(
        "{} monitor --connect 127.0.0.1:{tcp}",
        env!("CARGO_BIN_EXE_starfix")
    );
    let tmux = Tmux::new(&monitor);
    // Nothing listens yet.
    tmux.wait_for("disconnected", Duration::from_secs(10), |s| {
        s.contains("disconnected")
    });
    let mut daemon = start(&cfg, &dir);
    // The fix within 0.01° of the site (the paper's σ is ~1 km), with ≥ 6 decimals.
    let fixed = |s: &str| s.contains("lat  52.4") || s.contains("lat  52.5");
    let s = tmux.wait_for("a fix", Duration::from_secs(30), |s| {
        fixed(s) && !s.contains("disconnected")
    });
    assert!(s.contains("no session yet") || s.contains("SESSION"), "{s}");
    assert!(s.contains("tracker") && s.contains("inclinometer"), "{s}");
    assert!(
        s.lines().any(|l| l.contains("lat  52.")
            && l.split('.').nth(1).is_some_and(|d| d
                .chars()
                .take_while(char::is_ascii_digit)
                .count()
                >= 6)),
        "{s}"
    );
    // DMS on a key.
    tmux.cmd(&["send-keys", "-t", "mon", "d"]);
    tmux.wait_for("DMS", Duration::from_secs(5), |s| {
        s.contains("°") && s.contains("″N")
    });
    // starfixd stops: the monitor says so and keeps the last fix.
    sigterm(daemon.child.id());
    let _ = wait_exit(&mut daemon.child, Duration::from_secs(5));
    tmux.wait_for("disconnected", Duration::from_secs(10), |s| {
        s.contains("disconnected")
    });
    // ... and recovers by itself when starfixd is back.
    let _daemon = start(&cfg, &dir);
    tmux.wait_for("connected again", Duration::from_secs(20), |s| {
        !s.contains("disconnected") && s.contains("connected")
    });
    tmux.cmd(&["send-keys", "-t", "mon", "q"]);
    let deadline = Instant::now() + Duration::from_secs(5);
    while tmux.cmd(&["has-session", "-t", "mon"]).status.success() {
        assert!(Instant::now() < deadline, "q did not quit the monitor");
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[test]
fn pipe_prints_the_selected_classes_and_stops_after_count() {
    let dir = scratch("pipe");
    let tcp = free_port();
    let cfg = replay_rig(&dir, "rec", "2026-03-20T21:00:00Z", 20.0, tcp, "");
    let _daemon = start(&cfg, &dir);
    let deadline = Instant::now() + Duration::from_secs(20);
    while std::net::TcpStream::connect(("127.0.0.1", tcp)).is_err() {
        assert!(Instant::now() < deadline, "starfixd never listened");
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = Command::new(env!("CARGO_BIN_EXE_starfix"))
        .args([
            "pipe",
            "--connect",
            &format!("127.0.0.1:{tcp}"),
            "-n",
            "2",
            "--class",
            "FIX,WATCH",
        ])
        .output()
        .expect("starfix pipe");
    assert!(out.status.success());
    let lines: Vec<Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("one JSON object a line"))
        .collect();
    // ?WATCH is answered by DEVICES (filtered out) and WATCH; then the first FIX.
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[0]["class"], "WATCH");
    assert_eq!(lines[1]["class"], "FIX");
    assert_eq!(lines[1]["seq"], 1);
}
