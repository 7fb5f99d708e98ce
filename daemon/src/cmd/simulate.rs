//! `starfix simulate`: recordings of a simulated static rig, with `rig.toml` and `truth.json`.

use std::path::PathBuf;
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
    /// IERS finals2000A file for the simulated sky (default: the repository's data/eop).
    #[arg(long)]
    pub eop: Option<PathBuf>,
}

/// Runs `starfix simulate`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let mut sc = Scenario::from_file(&args.scenario)?;
    if let Some(seed) = args.seed {
        sc.seed = seed;
    }
    let eop = args.eop.unwrap_or_else(sim::sky::repo_eop_file);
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
