//! The golden regression suite (as gpsd keeps one): every `tests/replay/<case>/` holds
//! recordings, the `rig.toml` that reads them, the `truth.json` of the simulation that made
//! them and `expected.ndjson`, the FIX lines `starfix solve` printed when the golden was
//! made, volatile fields filtered. This test runs the real `starfix solve` binary on each case
//! and compares field by field:
//!
//! | field | tolerance |
//! |---|---|
//! | `lat`, `lon`, `azimuth`, `lat_geodetic`, `lon_geodetic` | 1e-6° (3.6 mas, about 0.1 m) |
//! | `sigma_n_m`, `sigma_e_m`, `sigma_azimuth_arcsec` | 1e-6 relative |
//! | `seq`, `time`, `frames`, `rejected`, `samples`, `flags` | exact |
//!
//! Every other field (scatter, χ², corrections, EOP age, source counts, …) is volatile and
//! not compared. Independently of the golden, every FIX (expected and actual) must agree with
//! `truth.json` within its own predicted accuracy — 5σ of its `sigma_*`, plus a floor of
//! 0.05″ for the rounding of the wire formats — so a golden that is wrong against the truth
//! fails even when the code reproduces it.
//!
//! Regenerate after an intended change (tests/replay/README.md):
//!
//! ```text
//! STARFIX_REGENERATE=1 cargo test -p starfix-daemon --test cli golden           # expected.ndjson
//! STARFIX_REGENERATE=recordings cargo test -p starfix-daemon --test cli golden  # re-simulate too
//! ```

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::{Map, Value};

use crate::support::{repo, BIN};
/// Earth radius for the metre conversions of the truth check (eq. 22).
const RE: f64 = 6_378_137.0;
/// 0.0036″: above the reduction's own 0.001″ knot approximation (fusion::correct), so a
/// change of knot placement is not a regression; far below any sensor noise.
const ANGLE_TOL_DEG: f64 = 1e-6;
const SIGMA_REL_TOL: f64 = 1e-6;
const KEPT: [&str; 16] = [
    "seq",
    "time",
    "start",
    "end",
    "lat",
    "lon",
    "azimuth",
    "lat_geodetic",
    "lon_geodetic",
    "sigma_n_m",
    "sigma_e_m",
    "sigma_azimuth_arcsec",
    "frames",
    "rejected",
    "samples",
    "flags",
];

fn replay_dir() -> PathBuf {
    repo().join("tests/replay")
}

fn cases() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(replay_dir())
        .expect("tests/replay")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("scenario.toml").exists() || p.join("rig.toml").exists())
        .collect();
    v.sort();
    v
}

/// The FIX objects of `starfix solve`, volatile fields removed.
fn solve(case: &Path) -> Vec<Value> {
    let out = Command::new(BIN)
        .args(["solve", "--config"])
        .arg(case.join("rig.toml"))
        .output()
        .expect("run starfix solve");
    assert!(
        out.status.success(),
        "{}: starfix solve failed: {}",
        case.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|v| v["class"] == "FIX")
        .map(|v| {
            let mut m = Map::new();
            for k in KEPT {
                if let Some(x) = v.get(k) {
                    m.insert(k.to_string(), x.clone());
                }
            }
            Value::Object(m)
        })
        .collect()
}

fn num(v: &Value, k: &str) -> f64 {
    v[k].as_f64().unwrap_or(f64::NAN)
}

fn wrap180(x: f64) -> f64 {
    (x + 180.0).rem_euclid(360.0) - 180.0
}

/// Each FIX against the truth within its own predicted accuracy; returns the failures.
fn check_truth(fixes: &[Value], truth: &Value) -> Vec<String> {
    let floor_deg = 0.05 / 3600.0;
    let lat_t = num(truth, "lat");
    let cos = lat_t.to_radians().cos();
    let mut bad = Vec::new();
    let motion: Option<(String, String)> = truth["motion"].as_array().and_then(|m| {
        Some((
            m.first()?.as_str()?.to_string(),
            m.get(1)?.as_str()?.to_string(),
        ))
    });
    for f in fixes {
        // During the simulated motion episode there is no static truth: a FIX whose window
        // overlaps it must carry a flag (the pipeline saw it), and is not held to the truth.
        // ISO-8601 UTC strings of one format order as the times do.
        let (s, e) = (
            f["start"].as_str().unwrap_or(""),
            f["end"].as_str().unwrap_or(""),
        );
        if let Some((a, b)) = &motion {
            if s < b.as_str() && e > a.as_str() {
                if f["flags"].as_array().is_none_or(|v| v.is_empty()) {
                    bad.push(format!(
                        "FIX seq {}: window {s}–{e} overlaps the motion episode unflagged",
                        f["seq"]
                    ));
                }
                continue;
            }
        }
        let k = 5.0;
        let tol_lat = k * num(f, "sigma_n_m") / RE * 180.0 / std::f64::consts::PI + floor_deg;
        let tol_lon =
            k * num(f, "sigma_e_m") / (RE * cos) * 180.0 / std::f64::consts::PI + floor_deg / cos;
        let tol_az = (k * num(f, "sigma_azimuth_arcsec") + 0.05) / 3600.0;
        let mut pairs = vec![
            ("lat", num(f, "lat") - lat_t, tol_lat),
            ("lon", wrap180(num(f, "lon") - num(truth, "lon")), tol_lon),
            (
                "azimuth",
                wrap180(num(f, "azimuth") - num(truth, "azimuth")),
                tol_az,
            ),
        ];
        if f.get("lat_geodetic").is_some() {
            pairs.push((
                "lat_geodetic",
                num(f, "lat_geodetic") - num(truth, "lat_geodetic"),
                tol_lat,
            ));
            pairs.push((
                "lon_geodetic",
                wrap180(num(f, "lon_geodetic") - num(truth, "lon_geodetic")),
                tol_lon,
            ));
        }
        for (k, d, tol) in pairs {
            if d.is_nan() || d.abs() > tol {
                bad.push(format!(
                    "FIX seq {}: {k} off the truth by {:.3}″ (allowed {:.3}″)",
                    f["seq"],
                    d * 3600.0,
                    tol * 3600.0
                ));
            }
        }
    }
    bad
}

/// Field-by-field differences between expected and actual FIX lines.
fn compare(expected: &[Value], actual: &[Value]) -> Vec<String> {
    let mut bad = Vec::new();
    if expected.len() != actual.len() {
        bad.push(format!(
            "{} FIX lines expected, {} produced",
            expected.len(),
            actual.len()
        ));
    }
    for (e, a) in expected.iter().zip(actual) {
        for k in KEPT {
            let (ev, av) = (e.get(k), a.get(k));
            let ok = match (k, ev, av) {
                (_, None, None) => true,
                ("lat" | "lon" | "azimuth" | "lat_geodetic" | "lon_geodetic", Some(x), Some(y)) => {
                    let d = x.as_f64().unwrap_or(f64::NAN) - y.as_f64().unwrap_or(f64::NAN);
                    let d = if k.starts_with("lon") || k == "azimuth" {
                        wrap180(d)
                    } else {
                        d
                    };
                    d.abs() <= ANGLE_TOL_DEG
                }
                ("sigma_n_m" | "sigma_e_m" | "sigma_azimuth_arcsec", Some(x), Some(y)) => {
                    let (x, y) = (
                        x.as_f64().unwrap_or(f64::NAN),
                        y.as_f64().unwrap_or(f64::NAN),
                    );
                    (x - y).abs() <= SIGMA_REL_TOL * x.abs().max(1e-9)
                }
                (_, x, y) => x == y,
            };
            if !ok {
                bad.push(format!(
                    "FIX seq {}: {k} expected {:?}, got {:?}",
                    e["seq"], ev, av
                ));
            }
        }
    }
    bad
}

fn read_ndjson(p: &Path) -> Vec<Value> {
    std::fs::read_to_string(p)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

/// A small deterministic generator for the torture cuts (xorshift64*).
struct Cuts(u64);
impl Cuts {
    fn next(&mut self, n: u64) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) % n
    }
}

/// Re-cuts a stamped recording's reads at random positions, `max` bytes a read at most; the
/// pieces of a read keep its receive time.
fn recut_stamped(path: &Path, max: u64, seed: u64) {
    let text = std::fs::read_to_string(path).expect("stamped recording");
    let mut rng = Cuts(seed);
    let mut out = String::new();
    for line in text.lines() {
        let Some((stamp, hex)) = line.strip_prefix('(').and_then(|l| l.split_once(") ")) else {
            out.push_str(line);
            out.push('\n');
            continue;
        };
        let mut i = 0;
        while i < hex.len() {
            let n = 2 * (1 + rng.next(max)) as usize;
            let j = (i + n).min(hex.len());
            out.push_str(&format!("({stamp}) {}\n", &hex[i..j]));
            i = j;
        }
    }
    std::fs::write(path, out).expect("write stamped");
}

/// Inserts a long run without a SLIP delimiter (decoder overflow) and any fuzz crashers of
/// the Sagitta target into a raw Sagitta capture, at frame boundaries.
fn torture_sagitta(path: &Path) {
    let data = std::fs::read(path).expect("capture");
    // Frame ends: a 0xC0 followed by a 0xC0 (end of one frame, start of the next).
    let cut = data
        .windows(2)
        .enumerate()
        .filter(|(_, w)| w == &[0xC0, 0xC0])
        .map(|(i, _)| i + 1)
        .nth(100)
        .unwrap_or(data.len());
    let mut out = data[..cut].to_vec();
    out.extend(std::iter::repeat_n(0x55u8, 70_000));
    let art = Path::new(env!("CARGO_MANIFEST_DIR")).join("../protocols/fuzz/artifacts/sagitta");
    if let Ok(dir) = std::fs::read_dir(&art) {
        let mut files: Vec<PathBuf> = dir.filter_map(|e| e.ok().map(|e| e.path())).collect();
        files.sort();
        for f in files {
            if let Ok(b) = std::fs::read(&f) {
                out.extend_from_slice(&b);
            }
        }
    }
    out.extend_from_slice(&data[cut..]);
    std::fs::write(path, out).expect("write capture");
}

fn resimulate(case: &Path) {
    crate::support::simulate(Path::new(BIN), &case.join("scenario.toml"), case);
    let name = case.file_name().and_then(|n| n.to_str()).unwrap_or("");
    match name {
        "faults-sagitta-cia410" => torture_sagitta(&case.join("tracker.bin")),
        "split-nivel-native" => recut_stamped(&case.join("tilt.stamped"), 7, 0x5eed_0001),
        "split-jewell-native-can" => recut_stamped(&case.join("tilt.stamped"), 1, 0x5eed_0002),
        _ => {}
    }
}

#[test]
fn golden_recordings_solve_as_recorded_and_agree_with_the_truth() {
    let regen = std::env::var("STARFIX_REGENERATE").ok();
    let cases = cases();
    assert!(cases.len() >= 5, "golden cases missing: {cases:?}");
    let mut failures = Vec::new();
    for case in &cases {
        let name = case.display().to_string();
        if regen.as_deref() == Some("recordings") || !case.join("rig.toml").exists() {
            resimulate(case);
        }
        let truth: Value = serde_json::from_str(
            &std::fs::read_to_string(case.join("truth.json")).expect("truth.json"),
        )
        .expect("truth json");
        let actual = solve(case);
        if actual.is_empty() {
            failures.push(format!("{name}: no FIX produced"));
            continue;
        }
        for f in check_truth(&actual, &truth) {
            failures.push(format!("{name}: solve: {f}"));
        }
        let exp_path = case.join("expected.ndjson");
        if regen.is_some() {
            let text: String = actual.iter().map(|v| format!("{v}\n")).collect();
            std::fs::write(&exp_path, text).expect("write expected.ndjson");
            eprintln!(
                "{name}: {} FIX lines written to expected.ndjson",
                actual.len()
            );
            continue;
        }
        let expected = read_ndjson(&exp_path);
        if expected.is_empty() {
            failures.push(format!(
                "{name}: no expected.ndjson (STARFIX_REGENERATE=1 writes it)"
            ));
            continue;
        }
        for f in check_truth(&expected, &truth) {
            failures.push(format!("{name}: expected.ndjson: {f}"));
        }
        for f in compare(&expected, &actual) {
            failures.push(format!("{name}: {f}"));
        }
    }
    assert!(
        failures.is_empty(),
        "golden failures:\n{}",
        failures.join("\n")
    );
}

#[test]
fn the_truth_check_rejects_a_wrong_golden() {
    // A FIX 10σ north of the truth must be refused however well the code reproduces it.
    let truth = serde_json::json!({"lat": 35.0, "lon": 50.0, "azimuth": 0.0});
    let sigma = 100.0;
    let off = 10.0 * sigma / RE * 180.0 / std::f64::consts::PI;
    let fix = serde_json::json!({"seq": 1, "lat": 35.0 + off, "lon": 50.0, "azimuth": 0.0,
        "sigma_n_m": sigma, "sigma_e_m": sigma, "sigma_azimuth_arcsec": 10.0});
    assert_eq!(check_truth(std::slice::from_ref(&fix), &truth).len(), 1);
    let ok = serde_json::json!({"seq": 1, "lat": 35.0 + off / 4.0, "lon": 50.0,
        "azimuth": 359.9999, "sigma_n_m": sigma, "sigma_e_m": sigma,
        "sigma_azimuth_arcsec": 10.0});
    assert!(check_truth(std::slice::from_ref(&ok), &truth).is_empty());
    // And the comparison sees a change beyond its tolerance.
    let mut moved = ok.clone();
    moved["lat"] = serde_json::json!(35.0 + off / 4.0 + 2.0 * ANGLE_TOL_DEG);
    assert_eq!(compare(std::slice::from_ref(&ok), &[moved]).len(), 1);
    assert!(compare(std::slice::from_ref(&ok), std::slice::from_ref(&ok)).is_empty());
}
