//! The JSON Schemas in docs/schema/ against what starfix really emits: every object from
//! `starfix solve` (every replay case in tests/replay), `starfix decode` (each protocol's
//! recording), and a running starfixd over TCP (every request, MQTT on for STATUS.mqtt)
//! validates; mutated objects (wrong types, missing required fields, negative σ) do not; the
//! JSON examples in docs/ validate too.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use crate::support::{free_port, replay_rig, repo, scratch, start, Client};
use jsonschema::Validator;
use serde_json::{json, Value};

/// Every schema by class, compiled (a schema that is not valid 2020-12 fails here).
fn schemas() -> BTreeMap<String, (Value, Validator)> {
    let dir = repo().join("docs/schema");
    let mut out = BTreeMap::new();
    for e in std::fs::read_dir(&dir).expect("docs/schema") {
        let p = e.expect("entry").path();
        let Some(name) = p.file_name().and_then(|n| n.to_str()) else {
            continue;
        };
        let Some(class) = name.strip_suffix(".schema.json") else {
            continue;
        };
        let s: Value = serde_json::from_str(&std::fs::read_to_string(&p).expect("read"))
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(
            s["$schema"], "https://json-schema.org/draft/2020-12/schema",
            "{name}"
        );
        jsonschema::meta::validate(&s)
            .unwrap_or_else(|e| panic!("{name} is not a valid schema: {e}"));
        let v = jsonschema::validator_for(&s).unwrap_or_else(|e| panic!("{name}: {e}"));
        out.insert(class.to_uppercase(), (s, v));
    }
    out
}

fn check(schemas: &BTreeMap<String, (Value, Validator)>, v: &Value, from: &str) {
    let class = v["class"]
        .as_str()
        .unwrap_or_else(|| panic!("{from}: no class: {v}"));
    let (_, val) = schemas
        .get(class)
        .unwrap_or_else(|| panic!("{from}: no schema for class {class}"));
    let errors: Vec<String> = val
        .iter_errors(v)
        .map(|e| format!("{} at {}", e, e.instance_path()))
        .collect();
    assert!(
        errors.is_empty(),
        "{from}: {class} does not validate: {errors:?}\n{v}"
    );
    // Objects nested in others validate against their own class's schema.
    for inner in v["devices"]
        .as_array()
        .into_iter()
        .flatten()
        .chain(v["fix"].as_object().map(|_| &v["fix"]))
    {
        check(schemas, inner, from);
    }
}

fn lines(out: &[u8]) -> Vec<Value> {
    String::from_utf8_lossy(out)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON: {e}: {l}")))
        .collect()
}

fn starfix(args: &[&str], dir: &Path) -> Vec<Value> {
    let out = Command::new(env!("CARGO_BIN_EXE_starfix"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run starfix");
    assert!(
        out.status.success(),
        "starfix {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    lines(&out.stdout)
}

/// Every object the tools and the service emit, with where it came from.
fn emitted() -> Vec<(String, Value)> {
    let mut all = Vec::new();
    let cases = repo().join("tests/replay");
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(&cases)
        .expect("tests/replay")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("rig.toml").exists())
        .collect();
    dirs.sort();
    for d in &dirs {
        let cfg = d.join("rig.toml").display().to_string();
        for v in starfix(&["solve", "--config", &cfg], d) {
            all.push((format!("solve {}", d.display()), v));
        }
    }
    // decode: a raw Sagitta capture, a candump CiA 410 log, an NMEA capture.
    let dir = scratch("schema-decode");
    let cfg = replay_rig(&dir, "rec", "2026-03-20T21:00:00Z", 4.0, free_port(), "");
    let rec = cfg.parent().expect("dir").to_path_buf();
    let nmea = cases
        .join("table1-sagitta-ssi2/gps.nmea")
        .display()
        .to_string();
    for args in [
        vec!["decode", "--protocol", "sagitta", "tracker.bin"],
        vec![
            "decode",
            "--protocol",
            "cia410",
            "--node-id",
            "16",
            "--resolution-deg",
            "0.0001",
            "inclinometer.log",
        ],
        vec!["decode", "--protocol", "nmea", &nmea],
    ] {
        for v in starfix(&args, &rec) {
            all.push((format!("starfix {args:?}"), v));
        }
    }
    // The service: replayed in real time (fixes every 2 s), MQTT to a port nobody listens on
    // (STATUS.mqtt down, everything spooled).
    let tcp = free_port();
    let mqtt = format!(
        "\n[publish.mqtt]\nurl = \"mqtt://127.0.0.1:{}\"\nclient_id = \"c\"\ntopic_prefix = \"t\"\nspool_dir = {:?}\n",
        free_port(),
        dir.join("spool").display().to_string()
    );
    let cfg = replay_rig(&dir, "svc", "2026-03-20T21:00:00Z", 10.0, tcp, &mqtt);
    let _d = start(&cfg, &dir);
    let mut c = Client::connect(tcp);
    c.send("?WATCH={\"enable\":true};\n");
    c.next_class("FIX", Duration::from_secs(20));
    c.send("?POLL;\n?STATUS;\n?DEVICES;\n?VERSION;\n?WATCH;\n?BOGUS;\n");
    let deadline = Instant::now() + Duration::from_secs(3);
    while let Ok((_, v)) = c
        .lines
        .recv_timeout(deadline.saturating_duration_since(Instant::now()))
    {
        all.push(("starfixd".into(), v));
    }
    // What was logged (FIX, WINDOW, SOURCE, …).
    for v in lines(&std::fs::read(cfg.with_file_name("fixes.ndjson")).expect("file log")) {
        all.push(("starfixd file log".into(), v));
    }
    all
}

#[test]
fn every_emitted_object_validates_against_its_class_schema() {
    let schemas = schemas();
    let all = emitted();
    let mut seen = BTreeSet::new();
    for (from, v) in &all {
        check(&schemas, v, from);
        seen.insert(v["class"].as_str().unwrap_or("").to_string());
    }
    // The run covered every class the service and the tools emit today (SESSION, once the
    // pipeline emits it, is validated by the same loop).
    for class in [
        "VERSION", "WATCH", "DEVICES", "SOURCE", "STATUS", "POLL", "ERROR", "FIX", "WINDOW",
        "ATTITUDE", "TILT", "TIME", "SUMMARY",
    ] {
        assert!(seen.contains(class), "no {class} was emitted: {seen:?}");
    }
    let status = all
        .iter()
        .find(|(_, v)| v["class"] == "STATUS")
        .map(|(_, v)| v)
        .expect("STATUS");
    assert!(status["mqtt"].is_object(), "{status}");
}

/// the interface's SESSION table as an object (two faces, a calibration).
fn session() -> Value {
    json!({"class":"SESSION","seq":1,"time":"2026-03-20T21:30:00.000000Z",
        "start":"2026-03-20T21:00:00.000000Z","end":"2026-03-20T22:00:00.000000Z",
        "lat":48.21,"lon":16.37,"sigma_n_m":12.0,"sigma_e_m":15.0,"cov":[144.0,0.0,0.0,225.0],
        "windows":4,"faces":[
            {"azimuth":0.0,"windows":2,"frames":600,"start":"2026-03-20T21:00:00.000000Z","end":"2026-03-20T21:20:00.000000Z"},
            {"azimuth":180.0,"windows":2,"frames":600,"start":"2026-03-20T21:40:00.000000Z","end":"2026-03-20T22:00:00.000000Z"}],
        "calibration":{"tilt_offset_arcsec":[12.3,-45.6],"sigma_arcsec":[0.8,0.8]},"flags":[]})
}

#[test]
fn mutated_objects_are_rejected() {
    let schemas = schemas();
    let fix = emitted_fix();
    let session = session();
    // Against the schema of the class the object was made as (also once "class" is removed).
    let valid_as = |name: &str, v: &Value| schemas[name].1.is_valid(v);
    let valid = |v: &Value| {
        valid_as(
            if v.get("faces").is_some() {
                "SESSION"
            } else {
                "FIX"
            },
            v,
        )
    };
    assert!(valid(&fix) && valid(&session));
    let mut single = session.clone();
    single["calibration"] = Value::Null;
    assert!(valid(&single), "calibration may be null (one face)");
    for (obj, name) in [(&fix, "FIX"), (&session, "SESSION")] {
        let required = schemas[name].0["required"]
            .as_array()
            .cloned()
            .unwrap_or_default();
        assert!(required.len() > 5);
        for k in required {
            let k = k.as_str().unwrap_or("");
            let mut m = obj.clone();
            m.as_object_mut().map(|o| o.remove(k));
            assert!(!valid_as(name, &m), "{name} without {k} validated");
            // A string where a number, array or object belongs (or a number for a string).
            let mut m = obj.clone();
            m[k] = if obj[k].is_string() {
                json!(1)
            } else {
                json!("1")
            };
            assert!(
                !valid_as(name, &m),
                "{name} with a wrong type for {k} validated"
            );
        }
        for k in ["sigma_n_m", "sigma_e_m"] {
            let mut m = obj.clone();
            m[k] = json!(-0.5);
            assert!(!valid_as(name, &m), "{name} with a negative {k} validated");
        }
        let mut m = obj.clone();
        m["time"] = json!("2026-03-20 21:00:00");
        assert!(!valid_as(name, &m), "{name} with a non-ISO time validated");
    }
    let mut m = fix.clone();
    m["azimuth"] = json!(360.0);
    assert!(!valid(&m), "azimuth is in [0, 360)");
    let mut m = fix.clone();
    m["cov"] = json!([1.0, 0.0, 0.0, 1.0]);
    assert!(!valid(&m), "FIX cov is 3×3");
    let mut m = session.clone();
    m["calibration"]["sigma_arcsec"] = json!([-0.8, 0.8]);
    assert!(!valid(&m), "negative calibration σ validated");
    let mut m = session.clone();
    m["faces"][0].as_object_mut().map(|o| o.remove("azimuth"));
    assert!(!valid(&m), "a face without azimuth validated");
    // A field added later is allowed.
    let mut m = fix.clone();
    m["new_field_from_a_later_version"] = json!({"x": 1});
    assert!(valid(&m));
}

/// One real FIX from `starfix solve` on a replay case.
fn emitted_fix() -> Value {
    let d = repo().join("tests/replay/table1-sagitta-ssi2");
    let cfg = d.join("rig.toml").display().to_string();
    starfix(&["solve", "--config", &cfg], &d)
        .into_iter()
        .find(|v| v["class"] == "FIX")
        .expect("a FIX")
}

/// Every JSON object with a `class` in a fenced code block of docs/ and README.md: a
/// ```json block holding one object, or NDJSON lines.
#[test]
fn json_examples_in_the_docs_validate() {
    let schemas = schemas();
    let mut files = vec![repo().join("README.md")];
    let mut stack = vec![repo().join("docs")];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).expect("docs").flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "md") {
                files.push(p);
            }
        }
    }
    let mut n = 0;
    for f in files {
        let text = std::fs::read_to_string(&f).expect("read");
        let mut block: Option<String> = None;
        for line in text.lines() {
            if line.trim_start().starts_with("```") {
                match block.take() {
                    Some(b) => {
                        let objs: Vec<Value> = match serde_json::from_str::<Value>(&b) {
                            Ok(v) => vec![v],
                            Err(_) => b
                                .lines()
                                .filter_map(|l| serde_json::from_str(l).ok())
                                .collect(),
                        };
                        for v in objs.iter().filter(|v| v["class"].is_string()) {
                            check(&schemas, v, &f.display().to_string());
                            n += 1;
                        }
                    }
                    None => block = Some(String::new()),
                }
            } else if let Some(b) = block.as_mut() {
                b.push_str(line);
                b.push('\n');
            }
        }
    }
    // docs/schema/README.md carries at least a FIX and a SESSION example.
    assert!(n >= 2, "only {n} examples found");
}
