//! What the `starfix` tool tests share: the binary, the repository, scratch directories.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The `starfix` binary of this build.
pub const BIN: &str = env!("CARGO_BIN_EXE_starfix");

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A fresh scratch directory, `starfix-NAME-PID` under the system's temporary directory.
pub fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("starfix-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The paper's Table 1 rig: zenith mount, the six `[errors]` of Table 1, φ 35°, λ 50°, level,
/// one frame (the budget and session tools' tests).
pub const TABLE1_RIG: &str = r#"
[mount]
roll_deg = 180.0
pitch_deg = 0.0
yaw_deg = 0.0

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
roll_deg = 0.0
pitch_deg = 0.0
yaw_deg = 0.0
frames = 1
"#;

/// `EXE simulate --scenario SCENARIO --out OUT`; fails the test, with its stderr, unless it
/// exits 0.
pub fn simulate(exe: &Path, scenario: &Path, out: &Path) {
    let o = Command::new(exe)
        .args(["simulate", "--scenario"])
        .arg(scenario)
        .arg("--out")
        .arg(out)
        .output()
        .expect("run starfix simulate");
    assert!(
        o.status.success(),
        "{}: {}",
        scenario.display(),
        String::from_utf8_lossy(&o.stderr)
    );
}
