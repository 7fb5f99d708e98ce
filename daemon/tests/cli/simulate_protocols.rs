//! `starfix simulate` in every protocol: one scenario with a sensor per protocol, each
//! recording decoded back by `starfix decode` (the same decoders the pipeline uses) to the
//! number of frames `truth.json` says were written, with no decoder errors, and the times
//! and angles the scenario implies. Bad scenarios are configuration errors (exit 78).

use std::path::Path;
use std::process::Command;

use crate::support::{tempdir, BIN};

const SENSORS: [(&str, &str, &str, f64); 11] = [
    ("sag", "tracker", "sagitta", 5.0),
    ("nat", "tracker", "native", 5.0),
    ("natcan", "tracker", "native-can", 2.0),
    ("cia", "inclinometer", "cia410", 10.0),
    ("ssi2", "inclinometer", "j1939-ssi2", 10.0),
    ("ssi", "inclinometer", "j1939-ssi", 10.0),
    ("niv", "inclinometer", "nivel", 2.0),
    ("jew", "inclinometer", "jewell", 5.0),
    ("gps", "time", "nmea", 1.0),
    ("jt", "time", "j1939-time", 1.0),
    ("cot", "time", "canopen-time", 1.0),
];

#[test]
fn every_protocol_decodes_back_to_what_was_written() {
    let dir = tempdir("sim-protocols");
    let mut scen = String::from(
        r#"
start = "2025-06-21T20:00:00Z"
duration_s = 10.0
[site]
latitude_deg = 35.0
longitude_deg = 50.0
[attitude]
roll_deg = 1.5
pitch_deg = -2.0
"#,
    );
    for (name, role, proto, rate) in SENSORS {
        scen.push_str(&format!(
            "[[sensor]]\nname = \"{name}\"\nrole = \"{role}\"\nprotocol = \"{proto}\"\nrate_hz = {rate:?}\n"
        ));
    }
    std::fs::write(dir.join("s.toml"), scen).unwrap();
    crate::support::simulate(Path::new(BIN), &dir.join("s.toml"), &dir.join("out"));
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("out/truth.json")).unwrap())
            .unwrap();
    let rig: toml::Table = std::fs::read_to_string(dir.join("out/rig.toml"))
        .unwrap()
        .parse()
        .unwrap();
    let sources = rig["source"].as_array().unwrap();
    for ((name, role, proto, rate), (t, src)) in SENSORS
        .iter()
        .zip(truth["sensors"].as_array().unwrap().iter().zip(sources))
    {
        assert_eq!(t["name"], *name);
        let written = t["frames"].as_u64().unwrap();
        // 10 s at the sensor's rate, one sample per period.
        assert_eq!(written, (10.0 * rate) as u64, "{name}");
        let mut cmd = Command::new(BIN);
        cmd.args(["decode", "--protocol", proto])
            .arg(dir.join("out").join(t["file"].as_str().unwrap()));
        // The protocol keys the simulator wrote into [[source]].
        for (k, v) in src.as_table().unwrap() {
            if !["name", "role", "protocol", "replay"].contains(&k.as_str()) {
                cmd.arg(format!("--{k}")).arg(match v {
                    toml::Value::String(s) => s.clone(),
                    v => v.to_string(),
                });
            }
        }
        let out = cmd.output().unwrap();
        assert!(
            out.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let objs: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout)
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        let class = match *role {
            "tracker" => "ATTITUDE",
            "inclinometer" => "TILT",
            _ => "TIME",
        };
        let frames: Vec<&serde_json::Value> = objs.iter().filter(|o| o["class"] == class).collect();
        // NMEA writes ZDA and RMC each second: two TIME objects per sample.
        let per = if *proto == "nmea" { 2 } else { 1 };
        assert_eq!(frames.len() as u64, per * written, "{name}");
        let summary = objs.iter().find(|o| o["class"] == "SUMMARY").unwrap();
        assert_eq!(summary["errors"], 0, "{name}: {summary}");
        match *role {
            "tracker" => {
                // The first exposure: tagged within the first period after the start.
                let t0 = frames[0]["time"].as_str().unwrap();
                assert!(t0.starts_with("2025-06-21T20:00:00."), "{name}: {t0}");
            }
            "inclinometer" => {
                // Roll 1.5°, pitch −2°: slopes first = pitch, second = asin(sin φ cos θ).
                let a = frames[0]["angles_deg"].as_array().unwrap();
                let want = [
                    -2.0f64,
                    (1.5f64.to_radians().sin() * 2.0f64.to_radians().cos())
                        .asin()
                        .to_degrees(),
                ];
                for (g, w) in a.iter().zip(want) {
                    // Half a count: SSI counts 0.002°, Jewell 0.001°, the others finer.
                    let tol = if *proto == "j1939-ssi" {
                        1.01e-3
                    } else {
                        5.1e-4
                    };
                    assert!(
                        (g.as_f64().unwrap() - w).abs() < tol,
                        "{name}: {a:?} vs {want:?}"
                    );
                }
            }
            _ => {
                assert_eq!(frames[0]["time"], "2025-06-21T20:00:00.000000Z", "{name}");
            }
        }
    }
}

#[test]
fn bad_scenarios_are_configuration_errors() {
    let dir = tempdir("sim-bad");
    let cases = [
        ("start = \"yesterday\"\nduration_s = 1.0\n[site]\nlatitude_deg = 0.0\nlongitude_deg = 0.0\n", "start"),
        ("start = \"2025-06-21T20:00:00Z\"\nduration_s = 1.0\n[site]\nlatitude_deg = 0.0\nlongitude_deg = 0.0\n[[sensor]]\nname = \"t\"\nrole = \"tracker\"\nprotocol = \"cia410\"\nrate_hz = 1.0\n", "sensor[0].role"),
        ("start = \"2025-06-21T20:00:00Z\"\nduration_s = 1.0\n[site]\nlatitude_deg = 0.0\nlongitude_deg = 0.0\n[errors]\naccel_ug = -1.0\n[[sensor]]\nname = \"t\"\nrole = \"tracker\"\nprotocol = \"sagitta\"\nrate_hz = 1.0\n", "errors.accel_ug"),
    ];
    for (text, key) in cases {
        std::fs::write(dir.join("bad.toml"), text).unwrap();
        let out = Command::new(BIN)
            .args(["simulate", "--scenario"])
            .arg(dir.join("bad.toml"))
            .arg("--out")
            .arg(dir.join("out"))
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(78), "{key}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("bad.toml") && err.contains(key),
            "{key}: {err}"
        );
    }
}
