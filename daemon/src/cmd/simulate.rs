//! `starfix simulate`: recordings of a simulated static rig, with `rig.toml` and `truth.json`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use ::sim::{self, Scenario};

/// Arguments of `starfix simulate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The scenario (TOML; keys in docs/simulation.md).
    #[arg(long)]
    pub scenario: PathBuf,
    /// Output directory (created): one recording per sensor, rig.toml, truth.json, eop/.
    #[arg(long)]
    pub out: PathBuf,
    /// Override the scenario's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// IERS finals2000A file for the simulated sky (default: the installed one in
    /// ../share/starfix beside the executable or /usr/share/starfix, else the checkout's
    /// data/eop).
    #[arg(long)]
    pub eop: Option<PathBuf>,
}

/// Runs `starfix simulate`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let mut sc = Scenario::from_file(&args.scenario)?;
    if let Some(seed) = args.seed {
        sc.seed = seed;
    }
    let eop = match args.eop {
        Some(p) => p,
        None => default_eop_file(&eop_dirs(std::env::current_exe().ok().as_deref()))?,
    };
    let sky = sim::StarSky::from_eop_file(&sc, &eop)?;
    let rec = sim::simulate_with(&sc, &sky, &eop)?;
    rec.write(&args.out)?;
    for s in &rec.truth.sensors {
        eprintln!(
            "starfix simulate: {} ({}): {} frames → {}",
            s.name,
            s.protocol,
            s.frames,
            args.out.join(&s.file).display()
        );
    }
    eprintln!(
        "starfix simulate: truth lat {:.6}° lon {:.6}° azimuth {:.6}° → {}",
        rec.truth.lat,
        rec.truth.lon,
        rec.truth.azimuth,
        args.out.join("rig.toml").display()
    );
    Ok(ExitCode::SUCCESS)
}

/// The IERS file the package installs (with `Leap_Second.dat` beside it).
const FINALS: &str = "finals2000A.all";

/// Where `simulate` looks for [`FINALS`] without `--eop`, in order: the package's data
/// directory relative to the executable (`/usr/bin/starfix` → `/usr/share/starfix`, and any
/// other prefix), the checkout the binary was built from (a development build: its own
/// data), then `/usr/share/starfix` (an executable moved out of its prefix).
fn eop_dirs(exe: Option<&Path>) -> Vec<PathBuf> {
    let mut dirs = Vec::new();
    if let Some(prefix) = exe.and_then(Path::parent).and_then(Path::parent) {
        dirs.push(prefix.join("share/starfix"));
    }
    // The build's checkout: it exists only on the machine that built the binary.
    dirs.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/eop"));
    let usr = PathBuf::from("/usr/share/starfix");
    if !dirs.contains(&usr) {
        dirs.push(usr);
    }
    dirs
}

/// The first of `dirs` holding [`FINALS`]; an error naming every place looked at.
fn default_eop_file(dirs: &[PathBuf]) -> anyhow::Result<PathBuf> {
    if let Some(f) = dirs.iter().map(|d| d.join(FINALS)).find(|f| f.is_file()) {
        return Ok(f);
    }
    let looked: Vec<String> = dirs.iter().map(|d| d.display().to_string()).collect();
    anyhow::bail!(
        "no IERS file {FINALS} found (looked in {}); pass --eop FILE",
        looked.join(", ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d =
            std::env::temp_dir().join(format!("starfix-simulate-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("scratch dir");
        d
    }

    #[test]
    fn an_installed_package_finds_its_share_directory_first() {
        let prefix = scratch("prefix");
        let share = prefix.join("share/starfix");
        std::fs::create_dir_all(&share).expect("share");
        std::fs::write(share.join(FINALS), "").expect("finals");
        let dirs = eop_dirs(Some(&prefix.join("bin/starfix")));
        assert_eq!(dirs[0], share);
        assert_eq!(default_eop_file(&dirs).expect("found"), share.join(FINALS));
        let _ = std::fs::remove_dir_all(&prefix);
    }

    #[test]
    fn the_package_path_is_looked_at_once() {
        let dirs = eop_dirs(Some(Path::new("/usr/bin/starfix")));
        assert_eq!(dirs[0], Path::new("/usr/share/starfix"));
        let usr = dirs
            .iter()
            .filter(|d| d.ends_with("usr/share/starfix"))
            .count();
        assert_eq!(usr, 1, "{dirs:?}");
    }

    #[test]
    fn a_checkout_build_finds_the_repository_data() {
        // No executable path: the checkout comes before /usr/share/starfix.
        let dirs = eop_dirs(None);
        let found = default_eop_file(&dirs).expect("the checkout's data/eop");
        assert!(found.ends_with("data/eop/finals2000A.all"), "{found:?}");
    }

    #[test]
    fn nothing_found_names_every_place_looked_at() {
        let empty = scratch("empty");
        let dirs = vec![empty.join("a"), empty.join("b")];
        let e = default_eop_file(&dirs)
            .expect_err("nothing there")
            .to_string();
        assert!(e.contains(&empty.join("a").display().to_string()), "{e}");
        assert!(e.contains(&empty.join("b").display().to_string()), "{e}");
        assert!(e.contains("--eop"), "{e}");
        let _ = std::fs::remove_dir_all(&empty);
    }
}
