//! The acceptance check: a recording made by `starfix simulate` at the paper's
//! Table 1 values solves, over many windows, to the accuracy `starfix budget` predicts for it
//! (within 15%).
//!
//! tests/replay/scenarios/paper_table1.toml: 400 s of a Sagitta tracker and a J1939 SSI2
//! inclinometer at 5 Hz, 10-frame windows, every bias redrawn per window (bias_epoch_s = 2),
//! so its 200 windows are 200 independent runs. The scatter of the 200 fixes about the
//! geodetic truth is compared with the budget's `all` row for the same rig.toml; the σ of a
//! 200-sample RMS is 1/√400 = 5% of itself, so 15% is a 3σ bound. Debug build: ~10 s.

use std::process::Command;

use crate::support::BIN;
/// The Earth radius of eq. 22 (Table 2: σa/γ · RE = 1e-4 · RE = 637 m).
const RE: f64 = 6_378_137.0;

fn starfix(args: &[&str]) -> String {
    let out = Command::new(BIN).args(args).output().expect("run starfix");
    assert!(
        out.status.success(),
        "starfix {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8")
}

/// Simulates `scen`, budgets and solves it: (RMS north m, RMS east m about the geodetic
/// truth, budget σN, budget σE, fixes).
fn scatter_and_budget(scen: &std::path::Path, tag: &str) -> (f64, f64, f64, f64, usize) {
    let dir = std::env::temp_dir().join(format!("starfix-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let d = dir.to_str().expect("path");
    starfix(&["simulate", "--scenario", scen.to_str().unwrap(), "--out", d]);
    let rig = dir.join("rig.toml");
    let rig = rig.to_str().unwrap();

    let budget: serde_json::Value =
        serde_json::from_str(&starfix(&["budget", "--config", rig, "--json"])).expect("json");
    let all = budget["rows"]
        .as_array()
        .and_then(|r| r.iter().find(|r| r["source"] == "all"))
        .expect("row all");
    let (want_n, want_e) = (
        all["sigma_n_m"].as_f64().unwrap(),
        all["sigma_e_m"].as_f64().unwrap(),
    );

    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).unwrap()).unwrap();
    let lat0 = truth["lat_geodetic"].as_f64().unwrap();
    let lon0 = truth["lon_geodetic"].as_f64().unwrap();
    let fixes: Vec<serde_json::Value> = starfix(&["solve", "--config", rig])
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["class"] == "FIX")
        .collect();
    let (mut sn, mut se) = (0.0, 0.0);
    for f in &fixes {
        assert_eq!(f["frames"], 10);
        let dn = (f["lat"].as_f64().unwrap() - lat0).to_radians() * RE;
        let dl = (f["lon"].as_f64().unwrap() - lon0 + 180.0).rem_euclid(360.0) - 180.0;
        let de = dl.to_radians() * RE * lat0.to_radians().cos();
        sn += dn * dn;
        se += de * de;
    }
    let n = fixes.len() as f64;
    let (got_n, got_e) = ((sn / n).sqrt(), (se / n).sqrt());
    eprintln!("{tag}: σN {got_n:.1} m (budget {want_n:.1}), σE {got_e:.1} m (budget {want_e:.1})");
    let _ = std::fs::remove_dir_all(&dir);
    (got_n, got_e, want_n, want_e, fixes.len())
}

#[test]
fn table1_recording_solves_to_the_budget_accuracy() {
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let scen = repo.join("tests/replay/scenarios/paper_table1.toml");
    let (got_n, got_e, want_n, want_e, fixes) = scatter_and_budget(&scen, "table1");
    // The budget itself is the paper's: the bias rows are Table 2's (σe 1112, σg 319, σT 190
    // east), the white rows Table 2's over √10 (σa 637/√10 = 201, σc 463/√10 = 146).
    assert!((want_n / 1184.5 - 1.0).abs() < 0.01, "budget σN {want_n}");
    // One fix per 10-frame window; the pipeline's motion check may discard the odd window of
    // a static rig (a false alarm, 1 of 200 seen), which must stay rare.
    assert!(fixes >= 190, "{fixes} fixes of 200 windows");
    assert!(
        (got_n / want_n - 1.0).abs() < 0.15,
        "σN {got_n} vs {want_n}"
    );
    assert!(
        (got_e / want_e - 1.0).abs() < 0.15,
        "σE {got_e} vs {want_e}"
    );
}

#[test]
fn white_noise_averages_over_a_window_as_the_budget_says() {
    // Table 1's white terms only (σc, σb, σa), biases off: the fixes of one recording scatter
    // by the white rows over √frames — σa 637/√10, σc 463/√10 — so this checks the averaging
    // within a window, not the spread from set-up to set-up.
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let text = std::fs::read_to_string(repo.join("tests/replay/scenarios/paper_table1.toml"))
        .expect("scenario");
    let text = text
        .replace("bias_epoch_s = 2.0", "bias_epoch_s = 0.0")
        .replace("alignment_deg = 0.01", "alignment_deg = 0.0")
        .replace("gravity_ug = 50.0", "gravity_ug = 0.0")
        .replace("clock_s = 0.5", "clock_s = 0.0");
    let dir = std::env::temp_dir().join(format!("starfix-white-scen-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let scen = dir.join("white.toml");
    std::fs::write(&scen, text).expect("write");
    let (got_n, got_e, want_n, want_e, fixes) = scatter_and_budget(&scen, "white");
    // √(201.7² + 146.7²) = 249.4 m in both axes at the zenith.
    assert!((want_n / 249.4 - 1.0).abs() < 0.01, "budget σN {want_n}");
    assert!(fixes >= 190, "{fixes} fixes of 200 windows");
    assert!(
        (got_n / want_n - 1.0).abs() < 0.15,
        "σN {got_n} vs {want_n}"
    );
    assert!(
        (got_e / want_e - 1.0).abs() < 0.15,
        "σE {got_e} vs {want_e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
