//! The session's command-line surface: `starfix budget --two-face` keeps the
//! docs/interface.md rows and adds what two faces buy; a bad `[calibration]` or `[session]` exits 78
//! naming the key, from `starfix solve`, `starfix session` and `starfixd --check-config`.

use std::process::Command;

use serde_json::Value;

use crate::support::TABLE1_RIG as RIG;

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

/// Two windows of one face as a fix log, with the geodetic fields a `[site]` gives (or
/// without them).
fn geodetic_log(name: &str, geodetic: bool) -> std::path::PathBuf {
    let mut lines = String::new();
    for (seq, lat) in [(1u64, 35.001), (2, 35.0012)] {
        let mut v = serde_json::json!({
            "class": "FIX", "seq": seq,
            "time": format!("2026-03-20T21:0{seq}:05.000000Z"),
            "start": format!("2026-03-20T21:0{seq}:00.000000Z"),
            "end": format!("2026-03-20T21:0{seq}:10.000000Z"),
            "lat": lat, "lon": 50.0, "azimuth": 10.0, "sigma_n_m": 500.0, "sigma_e_m": 500.0,
            "cov": [250000.0, 0.0, 0.0, 0.0, 250000.0, 0.0, 0.0, 0.0, 1e-8],
            "cov_white": [150000.0, 0.0, 0.0, 0.0, 150000.0, 0.0, 0.0, 0.0, 5e-9],
            "cov_level": [101761.0, 0.0, 0.0, 0.0, 101761.0, 0.0, 0.0, 0.0, 0.0],
            "tilt_deg": [0.0, 0.0], "frames": 300, "flags": []
        });
        if geodetic {
            v["lat_geodetic"] = serde_json::json!(lat - 0.002);
            v["lon_geodetic"] = serde_json::json!(50.003);
            v["geodetic_sigma_n_m"] = serde_json::json!(430.0);
            v["geodetic_sigma_e_m"] = serde_json::json!(430.0);
            v["deflection_model"] = serde_json::json!(
                {"model": "egm96", "xi_arcsec": -3.7, "eta_arcsec": 9.5, "sigma_arcsec": 4.0});
            v["deflection"] = serde_json::json!({
                "xi_arcsec": 3.6, "eta_arcsec": 0.0, "sigma_xi_arcsec": 13.0,
                "sigma_eta_arcsec": 13.0, "reference": "gga", "reference_lat": 35.0,
                "reference_lon": 50.0, "reference_sigma_m": 3.5});
        }
        lines.push_str(&format!("{v}\n"));
    }
    write(name, &lines)
}

/// `starfix session --plot` on `log` with `rig`: the one SESSION, the SVG and stderr.
fn session_and_plot(rig: &str, log: &std::path::Path, svg: &str) -> (Value, String, String) {
    let cfg = write(&format!("{svg}.toml"), rig);
    let svg = cfg.with_file_name(svg);
    let out = run(
        env!("CARGO_BIN_EXE_starfix"),
        &[
            "session",
            "--config",
            cfg.to_str().expect("path"),
            log.to_str().expect("path"),
            "--plot",
            svg.to_str().expect("path"),
        ],
    );
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{err}");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert_eq!(text.lines().count(), 1, "{text}");
    let v = serde_json::from_str(&text).expect("json");
    (v, std::fs::read_to_string(&svg).expect("svg"), err)
}

#[test]
fn session_carries_the_geodetic_fields_and_plots_them() {
    let log = geodetic_log("geo.ndjson", true);
    // The configuration's model, as the service does.
    let rig = "[mount]\nroll_deg = 180.0\n\n[site]\ngravity_model = \"egm96\"\n";
    let (s, svg, _) = session_and_plot(rig, &log, "geo1.svg");
    assert_eq!(s["deflection_model"]["model"], "egm96", "{s}");
    let lat = s["lat_geodetic"].as_f64().expect("lat_geodetic");
    // EGM96's ξ near (35°, 50°) is a few arcsec: the geodetic position within 30″ of the
    // astronomical one.
    assert!(
        (lat - s["lat"].as_f64().expect("lat")).abs() < 30.0 / 3600.0,
        "{s}"
    );
    assert!(s["geodetic_sigma_n_m"].as_f64().is_some(), "{s}");
    // The measured deflection, from the FIXes' GGA references.
    assert_eq!(s["deflection"]["reference"], "gga", "{s}");
    assert_eq!(s["deflection"]["reference_lat"], 35.0, "{s}");
    assert!(svg.contains("session 1σ"), "{svg}");
    assert!(svg.contains("geodetic (egm96) 1σ") && svg.contains("reference (gga)"));

    // Without a [site] deflection, the one the FIXes used (their model by name, their σ).
    let (s2, _, err) = session_and_plot("[mount]\nroll_deg = 180.0\n", &log, "geo2.svg");
    assert!(err.contains("the fixes' (egm96, σ 4″)"), "{err}");
    for k in ["lat_geodetic", "lon_geodetic", "geodetic_sigma_n_m"] {
        let (a, b) = (s2[k].as_f64().expect(k), s[k].as_f64().expect(k));
        assert!((a - b).abs() < 1e-9 * b.abs().max(1.0), "{k}: {a} vs {b}");
    }
    assert_eq!(s2["deflection_model"], s["deflection_model"]);

    // A log without them: none in the SESSION nor on the plot.
    let plain = geodetic_log("plain.ndjson", false);
    let (s3, svg, _) = session_and_plot("[mount]\nroll_deg = 180.0\n", &plain, "geo3.svg");
    for k in ["lat_geodetic", "deflection_model", "deflection"] {
        assert!(s3.get(k).is_none(), "{k}: {s3}");
    }
    assert!(
        svg.contains("session 1σ") && !svg.contains("geodetic"),
        "{svg}"
    );
}
