//! The real starfixd's log on stderr: plain text off a terminal, colour on one, and never
//! colour with `NO_COLOR` set (no-color.org).

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::support::*;

const ESC: u8 = 0x1B;
/// What the service logs once its TCP listener is up (`service::run`).
const SERVING: &str = "serving gpsd-style JSON on tcp";

/// A rig.toml whose serial devices do not exist (the sources log that they are down and
/// retry), serving TCP on a free port.
fn rig(name: &str) -> (PathBuf, PathBuf) {
    let dir = scratch(name);
    let sc = scenario(now_us(), 10.0, 100.0);
    let links: Vec<_> = ["t", "i", "g"].iter().map(|n| dir.join(n)).collect();
    let cfg = config(&dir, &sc, &links, free_port(), 20);
    (dir, cfg)
}

/// Collects a child's output on a thread.
fn collect(mut from: impl Read + Send + 'static) -> Arc<Mutex<Vec<u8>>> {
    let buf = Arc::new(Mutex::new(Vec::new()));
    let b = buf.clone();
    std::thread::spawn(move || {
        let mut chunk = [0u8; 4096];
        while let Ok(n) = from.read(&mut chunk) {
            if n == 0 {
                break;
            }
            b.lock().unwrap().extend_from_slice(&chunk[..n]);
        }
    });
    buf
}

/// Waits until `buf` holds `text` (a debug build on a busy machine: allow 60 s).
fn wait_for(buf: &Mutex<Vec<u8>>, text: &str) -> Vec<u8> {
    let t0 = Instant::now();
    loop {
        let got = buf.lock().unwrap().clone();
        if String::from_utf8_lossy(&got).contains(text) {
            return got;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no {text:?} in: {}",
            String::from_utf8_lossy(&got)
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A started process, stopped with SIGTERM to `pid` (starfixd itself, also under `script`)
/// when the test ends, even by a failed assertion.
struct Running {
    child: Child,
    pid: Option<u32>,
}

impl Running {
    fn stop(mut self) {
        if let Some(pid) = self.pid.take() {
            sigterm(pid);
        }
        assert!(
            wait_exit(&mut self.child, Duration::from_secs(20)).is_some(),
            "starfixd did not stop"
        );
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            if let Some(pid) = self.pid {
                let _ = Command::new("kill").arg(pid.to_string()).status();
            }
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// starfixd on `cfg` with stderr to `stderr` (a pipe, a file). TERM says a colour terminal
/// and NO_COLOR is unset: only "stderr is not a terminal" can keep the escapes out.
fn off_a_terminal(cfg: &Path, stderr: Stdio) -> Running {
    let child = Command::new(env!("CARGO_BIN_EXE_starfixd"))
        .arg("--config")
        .arg(cfg)
        .env("TERM", "xterm-256color")
        .env_remove("NO_COLOR")
        .env_remove("JOURNAL_STREAM")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(stderr)
        .spawn()
        .expect("spawn starfixd");
    let pid = Some(child.id());
    Running { child, pid }
}

#[test]
fn log_piped_off_a_terminal_has_no_colour() {
    let (_dir, cfg) = rig("logs-pipe");
    let mut run = off_a_terminal(&cfg, Stdio::piped());
    let err = collect(run.child.stderr.take().unwrap());
    let log = wait_for(&err, SERVING);
    run.stop();
    let text = String::from_utf8_lossy(&log);
    assert!(text.contains(" INFO "), "{text}");
    assert!(!log.contains(&ESC), "ANSI escapes in a piped log: {text:?}");
}

#[test]
fn log_redirected_to_a_file_has_no_colour() {
    let (dir, cfg) = rig("logs-file");
    let file = dir.join("starfixd.log");
    let run = off_a_terminal(&cfg, std::fs::File::create(&file).unwrap().into());
    let t0 = Instant::now();
    while !std::fs::read_to_string(&file)
        .unwrap_or_default()
        .contains(SERVING)
    {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "starfixd never served"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    run.stop();
    let log = std::fs::read(&file).unwrap();
    assert!(
        !log.contains(&ESC),
        "ANSI escapes in the file: {:?}",
        String::from_utf8_lossy(&log)
    );
}

/// Runs starfixd with stderr on a pseudo-terminal (util-linux `script`), `no_color` as
/// NO_COLOR (None: unset); returns what the terminal showed.
fn on_a_terminal(name: &str, no_color: Option<&str>) -> Vec<u8> {
    let (dir, cfg) = rig(name);
    let pidfile = dir.join("pid");
    let quote = |p: &Path| format!("'{}'", p.display().to_string().replace('\'', r"'\''"));
    // `exec` so the pid written is starfixd's: the test stops the process it started.
    let inner = format!(
        "echo $$ > {}; exec {} --config {}",
        quote(&pidfile),
        quote(Path::new(env!("CARGO_BIN_EXE_starfixd"))),
        quote(&cfg)
    );
    let mut cmd = Command::new("script");
    cmd.args(["-q", "-e", "-f", "-c", &inner, "/dev/null"])
        .env("TERM", "xterm-256color")
        .env_remove("JOURNAL_STREAM")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null());
    match no_color {
        Some(v) => cmd.env("NO_COLOR", v),
        None => cmd.env_remove("NO_COLOR"),
    };
    let mut child = cmd.spawn().expect("script (util-linux) runs");
    let out = collect(child.stdout.take().unwrap());
    let mut run = Running { child, pid: None };
    let shown = wait_for(&out, SERVING);
    // The shell wrote the pid before exec'ing starfixd, which has logged since.
    run.pid = std::fs::read_to_string(&pidfile)
        .ok()
        .and_then(|s| s.trim().parse().ok());
    assert!(run.pid.is_some(), "no pid in {}", pidfile.display());
    run.stop();
    shown
}

#[test]
fn log_on_a_terminal_is_coloured_unless_no_color() {
    // The positive case first: on a terminal the levels are coloured (tracing's ANSI
    // styles start with ESC '['), so the negative cases below are not vacuous.
    let shown = on_a_terminal("logs-tty", None);
    assert!(
        shown.windows(2).any(|w| w == [ESC, b'[']),
        "no colour on a terminal: {:?}",
        String::from_utf8_lossy(&shown)
    );
    for v in ["1", "true"] {
        let shown = on_a_terminal(&format!("logs-tty-nocolor-{v}"), Some(v));
        assert!(
            !shown.contains(&ESC),
            "NO_COLOR={v} but: {:?}",
            String::from_utf8_lossy(&shown)
        );
    }
}
