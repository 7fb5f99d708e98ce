//! `starfix simulate` without `--eop` finds the IERS files where the package installs them
//! (`../share/starfix` beside the executable: `/usr/bin/starfix` → `/usr/share/starfix`),
//! and in a development build the checkout's `data/eop`.

use std::path::{Path, PathBuf};

use crate::support::{repo, tempdir, BIN};

/// A 3 s scenario whose `rig.toml` names the EOP file it was simulated with by absolute path.
fn scenario(dir: &Path) -> PathBuf {
    let scen = dir.join("s.toml");
    std::fs::write(
        &scen,
        r#"
start = "2025-06-21T20:00:00Z"
duration_s = 3.0
[site]
latitude_deg = 35.0
longitude_deg = 50.0
[rig]
eop = "repo"
[[sensor]]
name = "jw"
role = "inclinometer"
protocol = "jewell"
rate_hz = 10.0
"#,
    )
    .unwrap();
    scen
}

/// Runs `exe simulate` without `--eop`; the `[eop] file` of the rig.toml it wrote.
fn simulate_without_eop(exe: &Path, dir: &Path) -> String {
    crate::support::simulate(exe, &scenario(dir), &dir.join("out"));
    let rig: toml::Table = std::fs::read_to_string(dir.join("out/rig.toml"))
        .unwrap()
        .parse()
        .unwrap();
    rig["eop"]["file"].as_str().unwrap().to_string()
}

/// An installed layout under `prefix`: `bin/starfix`, and `share/starfix` holding the
/// package's two EOP files when `with_data`.
fn install(prefix: &Path, with_data: bool) -> PathBuf {
    std::fs::create_dir_all(prefix.join("bin")).unwrap();
    let exe = prefix.join("bin/starfix");
    std::fs::copy(BIN, &exe).unwrap();
    if with_data {
        let share = prefix.join("share/starfix");
        std::fs::create_dir_all(&share).unwrap();
        for f in ["finals2000A.all", "Leap_Second.dat"] {
            std::fs::copy(repo().join("data/eop").join(f), share.join(f)).unwrap();
        }
    }
    exe
}

#[test]
fn an_installed_starfix_reads_the_packaged_eop_files() {
    let dir = tempdir("simulate-eop-installed");
    let exe = install(&dir.join("usr"), true);
    let eop = simulate_without_eop(&exe, &dir);
    let want = std::fs::canonicalize(dir.join("usr/share/starfix/finals2000A.all")).unwrap();
    assert_eq!(Path::new(&eop), want);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_development_build_reads_the_checkout() {
    // Installed without the data (not the package's layout): the build's checkout.
    let dir = tempdir("simulate-eop-checkout");
    let exe = install(&dir.join("usr"), false);
    let eop = simulate_without_eop(&exe, &dir);
    let want = std::fs::canonicalize(repo().join("data/eop/finals2000A.all")).unwrap();
    assert_eq!(Path::new(&eop), want);
    let _ = std::fs::remove_dir_all(&dir);
}
