//! VERSION from the real starfixd over TCP: `release` is the crate version, `rev` the git
//! revision the binary was built from (daemon/build.rs), or `unknown` outside a checkout.

use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::support::*;
use serde_json::Value;

/// What the build should have found: `git rev-parse --short HEAD` of this checkout, or
/// `None` where there is no checkout or no git (the build then says `unknown`).
fn checkout_rev() -> Option<String> {
    let out = Command::new("git")
        .arg("-C")
        .arg(env!("CARGO_MANIFEST_DIR"))
        .args(["rev-parse", "--short", "HEAD"])
        .output()
        .ok()?;
    let s = String::from_utf8_lossy(&out.stdout).trim().to_string();
    (out.status.success() && !s.is_empty()).then_some(s)
}

fn assert_rev(rev: &str) {
    match checkout_rev() {
        // `-dirty` when tracked files differed from HEAD at build time.
        Some(short) => assert!(
            rev == short || rev == format!("{short}-dirty"),
            "rev {rev:?}, checkout at {short}"
        ),
        None => assert_eq!(rev, "unknown"),
    }
    assert_ne!(rev, env!("CARGO_PKG_VERSION"));
}

#[test]
fn version_over_tcp_names_the_git_revision() {
    let dir = scratch("version");
    let sc = scenario(now_us(), 10.0, 100.0);
    let links: Vec<_> = ["t", "i", "g"].iter().map(|n| dir.join(n)).collect();
    let port = free_port();
    let cfg = config(&dir, &sc, &links, port, 20);
    let _daemon = Daemon {
        child: Command::new(env!("CARGO_BIN_EXE_starfixd"))
            .arg("--config")
            .arg(&cfg)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn starfixd"),
    };
    let t0 = Instant::now();
    let stream = loop {
        match TcpStream::connect(("127.0.0.1", port)) {
            Ok(s) => break s,
            Err(e) if t0.elapsed() < Duration::from_secs(60) => {
                let _ = e;
                std::thread::sleep(Duration::from_millis(50));
            }
            Err(e) => panic!("cannot connect to starfixd: {e}"),
        }
    };
    stream
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    let mut line = String::new();
    BufReader::new(stream).read_line(&mut line).unwrap();
    let v: Value = serde_json::from_str(&line).unwrap();
    assert_eq!(v["class"], "VERSION");
    assert_eq!(v["release"], env!("CARGO_PKG_VERSION"));
    assert_rev(v["rev"].as_str().expect("rev is a string"));
}

#[test]
fn version_flag_names_release_and_revision() {
    for bin in [
        env!("CARGO_BIN_EXE_starfixd"),
        env!("CARGO_BIN_EXE_starfix"),
    ] {
        let out = Command::new(bin).arg("--version").output().unwrap();
        assert!(out.status.success());
        let text = String::from_utf8_lossy(&out.stdout);
        // "starfixd 0.1.0 (rev c3c483f)"
        let rest = text
            .trim()
            .split_once(' ')
            .map(|(_, r)| r)
            .unwrap_or_default();
        let rev = rest
            .strip_prefix(concat!(env!("CARGO_PKG_VERSION"), " (rev "))
            .and_then(|r| r.strip_suffix(')'))
            .unwrap_or_else(|| panic!("{bin} --version: {text}"));
        assert_rev(rev);
    }
}
