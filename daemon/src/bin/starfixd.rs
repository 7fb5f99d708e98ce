//! `starfixd`: the service. Live sources → fusion → published fixes (see `docs/operations.md`).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::Parser;
use daemon::service;
use pipeline::config::Config;

/// starfixd: astronomical latitude, longitude and azimuth from a star tracker and an
/// inclinometer, served as gpsd-style JSON.
#[derive(Debug, Parser)]
#[command(name = "starfixd", version = daemon::LONG_VERSION)]
struct Cli {
    /// The rig configuration (TOML).
    #[arg(
        long,
        short = 'c',
        value_name = "FILE",
        required_unless_present = "demo"
    )]
    config: Option<PathBuf>,
    /// Check the configuration (keys, values, protocol options, EOP file) and exit:
    /// 0 when good, 78 with file, key and reason when not.
    #[arg(long)]
    check_config: bool,
    /// Run on the built-in simulated rig: no hardware, no files. Prints fixes on stdout and
    /// serves TCP on 127.0.0.1:2949.
    #[arg(long, conflicts_with_all = ["config", "check_config"])]
    demo: bool,
    /// With --demo: simulated seconds per second, `x4` or `4` (default real time). The rig's
    /// clock runs that much faster, so its sessions come that much sooner.
    #[arg(long, value_name = "xN", requires = "demo", value_parser = parse_pace)]
    pace: Option<f64>,
    /// With --demo: serve TCP on this address instead of 127.0.0.1:2949.
    #[arg(long, value_name = "ADDR", requires = "demo")]
    tcp: Option<String>,
    /// Also print FIX lines on stdout (as `[publish] stdout = true`).
    #[arg(long)]
    stdout: bool,
}

/// Largest demo pace. The simulator computes every tracker frame's star field, and what it
/// cannot produce in time is skipped with a warning (measured: a debug build keeps up at x10).
const PACE_MAX: f64 = 100.0;

fn parse_pace(s: &str) -> Result<f64, String> {
    let n: f64 = s
        .strip_prefix('x')
        .unwrap_or(s)
        .parse()
        .map_err(|_| format!("{s:?} is not a multiplier like x4"))?;
    if n.is_finite() && (1.0..=PACE_MAX).contains(&n) {
        Ok(n)
    } else {
        Err(format!("{s}: the pace must lie in [1, {PACE_MAX}]"))
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(e) => daemon::exit::report("starfixd", &e),
    }
}

fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    if cli.demo {
        let d = service::demo::DemoOptions::default();
        return service::demo::run(service::demo::DemoOptions {
            pace: cli.pace.unwrap_or(d.pace),
            tcp: cli.tcp.unwrap_or(d.tcp),
        });
    }
    let Some(path) = cli.config else {
        anyhow::bail!("--config FILE is required");
    };
    let cfg = Config::load(&path)?;
    let (core, decoders) = service::core::build(&cfg)?;
    if cli.check_config {
        println!(
            "{}: configuration OK ({} sources)",
            path.display(),
            cfg.sources.len()
        );
        return Ok(ExitCode::SUCCESS);
    }
    daemon::logging::init();
    let opts = service::Options {
        stdout: cli.stdout,
        fsync: service::fsync_policy(&cfg),
        ..service::Options::default()
    };
    // One thread: the load is a few hundred small messages a second, and a single-threaded
    // runtime spares the cross-thread wake-ups that dominate its CPU use (measured: 1.4% of
    // a core with two workers). File I/O still runs on tokio's blocking pool.
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the runtime")?;
    rt.block_on(service::run(
        cfg,
        core,
        decoders,
        opts,
        daemon::systemd::Notifier::from_env(),
    ))?;
    // Tasks still blocked (a client that never reads) must not hold the exit.
    rt.shutdown_timeout(std::time::Duration::from_millis(50));
    Ok(ExitCode::SUCCESS)
}
