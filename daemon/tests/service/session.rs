//! starfixd keeps its session across a restart: face I is replayed, the service
//! stopped, face II replayed by a new process with the same state file — the SESSION then
//! holds both faces, on the same station, and has cancelled the bias. `?SESSION;` answers
//! with it, `?SESSION={"reset":true};` starts a new one, and `starfix session` rebuilds the
//! same SESSION from the file log.

use starfix_testkit as recordings;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use fusion::sky::Refraction;
use serde_json::Value;

const BENNETT: Refraction = Refraction::Bennett {
    pressure_kpa: 101.0,
    temperature_c: 10.0,
};

/// The biased rig of `pipeline/tests/session_faces.rs`: one 150-frame window.
fn rig() -> recordings::Rig {
    recordings::Rig {
        frames: 150,
        misalignment_arcsec: [20.0, -35.0, 45.0],
        tilt_offset_arcsec: [25.0, -40.0],
        ..recordings::Rig::zenith()
    }
}

/// The recordings of one face at `azimuth` starting at `start_us`, in `dir`, and a rig.toml
/// for the service: fast replay, TCP on `port`, a file log and the state file in `state`.
fn face(dir: &Path, azimuth: f64, start_us: i64, port: u16, state: &Path) -> PathBuf {
    let mut r = rig();
    r.azimuth_deg = azimuth;
    r.start_us = start_us;
    let rec = recordings::record(&r, &recordings::reducer(BENNETT));
    let extra = format!(
        "[window]\nframes = 150\n\n[session]\nstate_file = \"{}\"\n\n[publish]\ntcp = \"127.0.0.1:{port}\"\nfile = \"{}\"\n",
        state.display(),
        dir.join("fixes.ndjson").display()
    );
    let cfg = recordings::write(dir, &r, &rec, &extra);
    // Recordings are replayed as fast as they are read.
    let text = std::fs::read_to_string(&cfg)
        .expect("rig.toml")
        .replace(".log\"\n", ".log\"\npace = \"fast\"\n")
        .replace(".bin\"\n", ".bin\"\npace = \"fast\"\n")
        .replace(".stamped\"\n", ".stamped\"\npace = \"fast\"\n");
    std::fs::write(&cfg, text).expect("write");
    cfg
}

/// Runs the service until its file log holds a SESSION with `windows` windows; returns the
/// running daemon and that SESSION.
fn run_until(cfg: &Path, dir: &Path, windows: u64) -> (crate::support::Daemon, Value) {
    let d = crate::support::start(cfg, dir);
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let log = std::fs::read_to_string(dir.join("fixes.ndjson")).unwrap_or_default();
        let found = log
            .lines()
            .rev()
            .filter_map(|l| serde_json::from_str::<Value>(l).ok())
            .find(|v| v["class"] == "SESSION" && v["windows"] == windows);
        if let Some(s) = found {
            return (d, s);
        }
        assert!(
            Instant::now() < deadline,
            "no SESSION with {windows} windows; log:\n{log}\nstarfixd:\n{}",
            std::fs::read_to_string(dir.join("starfixd.log")).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn stop(mut d: crate::support::Daemon) {
    crate::support::sigterm(d.child.id());
    let st = crate::support::wait_exit(&mut d.child, Duration::from_secs(10));
    assert!(st.is_some_and(|(s, _)| s.success()), "{st:?}");
}

#[test]
fn a_restart_continues_the_session_and_clients_can_read_and_reset_it() {
    let base = crate::support::scratch("session-restart");
    let state = base.join("state/session.ndjson");
    std::fs::create_dir_all(state.parent().expect("dir")).expect("mkdir");
    let r = rig();
    let (one, two) = (base.join("face1"), base.join("face2"));
    let port1 = crate::support::free_port();
    let cfg1 = face(&one, 30.0, r.start_us, port1, &state);
    let (d, s1) = run_until(&cfg1, &one, 1);
    assert_eq!(s1["flags"][0], "single-face", "{s1:#}");
    stop(d);
    assert!(state.exists());

    // Face II, 60 s later, by a new process: the same session continues.
    let port2 = crate::support::free_port();
    let cfg2 = face(&two, 210.0, r.end_us() + 60_000_000, port2, &state);
    let (d, s2) = run_until(&cfg2, &two, 2);
    assert_eq!(s2["station"], s1["station"], "{s2:#}");
    assert_eq!(s2["seq"].as_u64(), s1["seq"].as_u64().map(|x| x + 1));
    assert_eq!(s2["faces"].as_array().map(Vec::len), Some(2), "{s2:#}");
    let e = recordings::position_error_arcsec(&s2, &r);
    assert!(e[0].hypot(e[1]) <= 0.3, "session error {e:?}\" in {s2:#}");
    assert!(s2["calibration"].is_object());

    // ?SESSION; answers with it; a reset starts a new one.
    let mut c = crate::support::Client::connect(port2);
    c.send("?SESSION;\n");
    let (_, got) = c.next_class("SESSION", Duration::from_secs(5));
    assert_eq!(got["seq"], s2["seq"]);
    c.send("?STATUS;\n");
    let (_, st) = c.next_class("STATUS", Duration::from_secs(5));
    assert_eq!(st["session"]["faces"], 2, "{st:#}");
    assert_eq!(st["session"]["seq"], s2["seq"], "{st:#}");
    c.send("?SESSION={\"reset\":true};\n");
    let (_, ack) = c.next_class("RESET", Duration::from_secs(5));
    assert_eq!(ack["what"], "session");
    // The fusion task takes the reset on its next turn: poll until it has.
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        c.send("?SESSION;\n");
        let (_, v) = c
            .lines
            .recv_timeout(Duration::from_secs(5))
            .expect("an answer to ?SESSION;");
        if v["class"] == "ERROR" {
            assert!(
                v["message"]
                    .as_str()
                    .is_some_and(|m| m.contains("no session")),
                "{v}"
            );
            break;
        }
        assert!(Instant::now() < deadline, "the reset was not taken: {v}");
        std::thread::sleep(Duration::from_millis(50));
    }
    c.send("?STATUS;\n");
    let (_, st) = c.next_class("STATUS", Duration::from_secs(5));
    assert!(st["session"].is_null(), "{st:#}");
    c.send("?SESSION={\"reset\":1};\n");
    let (_, err) = c.next_class("ERROR", Duration::from_secs(5));
    assert!(
        err["message"].as_str().is_some_and(|m| m.contains("reset")),
        "{err}"
    );
    stop(d);

    // `starfix session` rebuilds the same SESSION from the two file logs.
    let log = [one.join("fixes.ndjson"), two.join("fixes.ndjson")]
        .iter()
        .map(|p| std::fs::read_to_string(p).expect("log"))
        .collect::<String>();
    let all = base.join("all.ndjson");
    std::fs::write(&all, log).expect("write");
    let svg = base.join("session.svg");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_starfix"))
        .args(["session", "--config"])
        .arg(&cfg2)
        .arg(&all)
        .arg("--plot")
        .arg(&svg)
        .output()
        .expect("starfix session");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("json"))
        .collect();
    assert_eq!(lines.len(), 1, "{lines:#?}");
    for k in ["lat", "lon", "sigma_n_m", "sigma_e_m"] {
        let (a, b) = (lines[0][k].as_f64().expect(k), s2[k].as_f64().expect(k));
        assert!((a - b).abs() <= 1e-9 * b.abs().max(1.0), "{k}: {a} vs {b}");
    }
    assert_eq!(lines[0]["faces"], s2["faces"]);
    let svg = std::fs::read_to_string(&svg).expect("svg");
    assert!(svg.contains("<svg") && svg.contains("session 1σ"));
}
