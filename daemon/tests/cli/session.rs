//! The session's command-line surface: `starfix budget --two-face` keeps the
//! docs/interface.md rows and adds what two faces buy; a bad `[calibration]` or `[session]` exits 78
//! naming the key, from `starfix solve`, `starfix session` and `starfixd --check-config`.

use std::process::Command;

use serde_json::Value;

const RIG: &str = r#"
[mount]
roll_deg = 180.0

[errors]
tracker_cross_arcsec = 15.0
tracker_roll_arcsec = 100.0
accel_ug = 100.0
alignment_deg = 0.01
gravity_ug = 50.0
clock_s = 0.5

[budget]
latitude_deg = 35.0
longitude_deg = 50.0
frames = 1
"#;

fn write(name: &str, text: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("starfix-session-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("mkdir");
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write");
    p
}

fn run(bin: &str, args: &[&str]) -> std::process::Output {
    Command::new(bin).args(args).output().expect("run")
}

#[test]
fn budget_two_face_adds_the_session_and_keeps_the_rows() {
    let cfg = write("budget.toml", RIG);
    let out = run(
        env!("CARGO_BIN_EXE_starfix"),
        &[
            "budget",
            "--config",
            cfg.to_str().expect("path"),
            "--json",
            "--two-face",
            "--monte-carlo",
            "400",
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(v["rows"].as_array().map(Vec::len), Some(7));
    assert_eq!(v["rows"][6]["source"], "all");
    let t = &v["two_face"];
    // Table 2 at one frame: white per window √(463² + 637²) = 787 m, halved in variance by
    // two windows (557 m), the misalignment (1112 m) estimated away, gravity (319 m) kept:
    // σN = √(557² + 319²) = 642 m; east also keeps the clock's 190 m: √(557² + 319² + 190²)
    // = 669 m.
    let (n, e) = (
        t["sigma_n_m"].as_f64().expect("n"),
        t["sigma_e_m"].as_f64().expect("e"),
    );
    assert!((n - 642.0).abs() < 5.0 && (e - 669.0).abs() < 5.0, "{t}");
    // 400 sessions: a σ estimate's sampling sd is 1/√800 = 3.5 %; allow 10 %.
    let (mn, me) = (
        t["mc_sigma_n_m"].as_f64().expect("mc"),
        t["mc_sigma_e_m"].as_f64().expect("mc"),
    );
    assert!(
        (mn / n - 1.0).abs() < 0.1 && (me / e - 1.0).abs() < 0.1,
        "{t}"
    );
    let nees = t["mc_nees"].as_f64().expect("nees");
    assert!((nees - 2.0).abs() < 0.4, "{t}");
}

#[test]
fn bad_calibration_or_known_point_exits_78_naming_the_key() {
    let cases = [
        (
            "[calibration]\ntilt_offset_arcsec = [1.0]\nsigma_arcsec = [1.0, 1.0]\n",
            "calibration.tilt_offset_arcsec",
        ),
        (
            "[calibration]\ntilt_offset_arcsec = [1.0, inf]\nsigma_arcsec = [1.0, 1.0]\n",
            "calibration.tilt_offset_arcsec",
        ),
        (
            "[calibration]\ntilt_offset_arcsec = [1.0, 2.0]\nsigma_arcsec = [nan, 1.0]\n",
            "calibration.sigma_arcsec",
        ),
        (
            "[session]\nknown_lat_deg = -95.0\nknown_lon_deg = 10.0\n",
            "session.known_lat_deg",
        ),
        (
            "[session]\nknown_lat_deg = 45.0\nknown_lon_deg = -200.0\n",
            "session.known_lon_deg",
        ),
    ];
    let log = write("fixes.ndjson", "");
    for (i, (text, key)) in cases.iter().enumerate() {
        let cfg = write(&format!("bad{i}.toml"), &format!("{RIG}{text}"));
        let c = cfg.to_str().expect("path");
        for (bin, args) in [
            (env!("CARGO_BIN_EXE_starfix"), vec!["solve", "--config", c]),
            (
                env!("CARGO_BIN_EXE_starfix"),
                vec!["session", "--config", c, log.to_str().expect("p")],
            ),
            (
                env!("CARGO_BIN_EXE_starfixd"),
                vec!["--config", c, "--check-config"],
            ),
        ] {
            let out = run(bin, &args);
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(78), "{args:?}: {err}");
            assert!(err.contains(key), "{args:?}: {err}");
        }
    }
}
