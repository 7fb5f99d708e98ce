//! The real binaries with `[site] gravity_model`: a model that cannot be found exits 78 (a
//! configuration error) naming the key and every directory searched (docs/deflection.md); the
//! bundled one solves.

use std::process::Command;

use crate::support::*;
use fusion::sky::Refraction;

fn rig_with(site: &str, name: &str) -> std::path::PathBuf {
    let rig = Rig::zenith();
    let red = reducer(Refraction::None);
    let rec = record(&rig, &red);
    let dir = scratch(name);
    write(
        &dir,
        &rig,
        &rec,
        &format!("[window]\nframes = 300\n\n[refraction]\nmodel = \"none\"\n\n{site}"),
    )
}

#[test]
fn a_missing_gravity_model_exits_78_naming_the_paths_searched() {
    let cfg = rig_with(
        "[site]\ngravity_model = \"egm2008-missing\"\n",
        "geo-missing",
    );
    let searched = scratch("geo-missing-models");
    let out = Command::new(env!("CARGO_BIN_EXE_starfix"))
        .args(["solve", "--quiet", "--config"])
        .arg(&cfg)
        .env("GEOGRAPHICLIB_GRAVITY_PATH", &searched)
        .env_remove("GEOGRAPHICLIB_DATA")
        .output()
        .expect("run starfix");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(78), "{err}");
    assert!(err.contains("site.gravity_model"), "{err}");
    assert!(err.contains("egm2008-missing.egm"), "{err}");
    for dir in [
        searched.display().to_string(),
        "/usr/share/GeographicLib/gravity".into(),
        "/usr/local/share/GeographicLib/gravity".into(),
    ] {
        assert!(err.contains(&dir), "{dir} not in: {err}");
    }
}

/// Every FIX and SESSION of `objs` validates against docs/schema.
fn validate(objs: &[serde_json::Value]) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/schema");
    for class in ["fix", "session"] {
        let text =
            std::fs::read_to_string(root.join(format!("{class}.schema.json"))).expect("schema");
        let schema: serde_json::Value = serde_json::from_str(&text).expect("json");
        let v = jsonschema::validator_for(&schema).expect("schema");
        for o in objs.iter().filter(|o| o["class"] == class.to_uppercase()) {
            if let Err(e) = v.validate(o) {
                panic!("{class}: {e}: {o:#}");
            }
        }
    }
}

#[test]
fn the_bundled_model_solves_through_the_binary() {
    // With a known point too: the FIX carries both deflections.
    let cfg = rig_with(
        "[site]\ngravity_model = \"egm96\"\ngeodetic_lat_deg = 34.999\ngeodetic_lon_deg = 50.0\n",
        "geo-egm96",
    );
    let objs = solve_binary(&cfg, &[]);
    validate(&objs);
    let fix = objs.iter().find(|o| o["class"] == "FIX").expect("a FIX");
    assert_eq!(fix["deflection_model"]["model"], "egm96", "{fix:#}");
    assert!(fix["geodetic_sigma_n_m"].as_f64().is_some(), "{fix:#}");
    assert_eq!(fix["deflection"]["reference"], "site", "{fix:#}");
    let session = objs
        .iter()
        .find(|o| o["class"] == "SESSION")
        .expect("a SESSION");
    assert!(session["lat_geodetic"].as_f64().is_some(), "{session:#}");
    assert_eq!(session["deflection"]["reference"], "site", "{session:#}");
}
