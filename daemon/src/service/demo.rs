//! `starfixd --demo`: the whole service on a built-in simulated rig, with no hardware and no
//! files: a level rig in Berlin (Sagitta at 10 Hz, a Jewell inclinometer at 20 Hz, NMEA
//! time), 100-frame windows (a FIX every 10 s), the bundled IERS file compiled in. Fixes go
//! to stdout and to gpsd-style TCP on 127.0.0.1:2949. The sensors carry the paper's white
//! noise (σc 15″, σb 100″, σa 100 µg, Table 1) so the fixes scatter as a real rig's do; the
//! biases are left out, so the published σ (which includes them) is larger than the scatter.

use std::process::ExitCode;

use anyhow::Context;

use super::core::{Core, Decoders};
use crate::sources::sim::SimRig;
use ::sim::{Generator, Scenario, StarSky};
use pipeline::config::Config;
use pipeline::{Pipeline, Settings};

/// The bundled IERS Bulletin A file (data/eop/), so the demo needs no files.
pub(crate) const FINALS: &str = include_str!("../../../data/eop/finals2000A.all");
/// The bundled leap-second table.
pub(crate) const LEAP: &str = include_str!("../../../data/eop/Leap_Second.dat");
/// The demo's TCP address.
pub const ADDR: &str = "127.0.0.1:2949";

pub(crate) fn scenario(start_us: i64) -> anyhow::Result<Scenario> {
    let text = format!(
        r#"
seed = 2949
start = "{}"
duration_s = 86400.0
[site]
latitude_deg = 52.516
longitude_deg = 13.378
[attitude]
roll_deg = 0.4
pitch_deg = -0.3
azimuth_deg = 37.0
[errors]
tracker_cross_arcsec = 15.0
tracker_roll_arcsec = 100.0
accel_ug = 100.0
[[sensor]]
name = "tracker"
role = "tracker"
protocol = "sagitta"
rate_hz = 10.0
[[sensor]]
name = "inclinometer"
role = "inclinometer"
protocol = "jewell"
rate_hz = 20.0
[[sensor]]
name = "gnss"
role = "time"
protocol = "nmea"
rate_hz = 1.0
"#,
        pipeline::timefmt::iso_posix_micros(start_us, false)
    );
    Scenario::from_toml(&text, "<built-in demo scenario>")
}

/// The demo's rig configuration, with the sources' protocol keys as the simulator writes them.
pub(crate) fn config(sc: &Scenario, keys: &[toml::Table]) -> anyhow::Result<Config> {
    let mut t = format!(
        "[eop]\nfile = \"<built-in>\"\n\n[mount]\nroll_deg = 180.0\npitch_deg = 0.0\nyaw_deg = 0.0\n\n\
         [window]\nframes = 100\n\n[refraction]\nmodel = \"bennett\"\npressure_kpa = {:?}\ntemperature_c = {:?}\n",
        sc.atmosphere.pressure_kpa, sc.atmosphere.temperature_c
    );
    for (s, k) in sc.sensors.iter().zip(keys) {
        let role = match s.role {
            ::sim::kinds::Role::Tracker => "tracker",
            ::sim::kinds::Role::Inclinometer => "inclinometer",
            ::sim::kinds::Role::Time => "time",
        };
        t.push_str(&format!(
            "\n[[source]]\nname = {:?}\nrole = \"{role}\"\nprotocol = {:?}\ndevice = \"sim:{}\"\n",
            s.name, s.protocol, s.name
        ));
        for (key, v) in k {
            t.push_str(&format!("{key} = {v}\n"));
        }
    }
    t.push_str(&format!("\n[publish]\ntcp = \"{ADDR}\"\nstdout = true\n"));
    Ok(Config::parse(
        &t,
        "<built-in demo>",
        std::path::Path::new("."),
    )?)
}

/// The demo rig's pipeline, over the bundled EOP files.
pub(crate) fn pipeline(cfg: &Config) -> anyhow::Result<Pipeline> {
    let table =
        fusion::eop::EopTable::from_files(FINALS, Some(LEAP)).context("the bundled EOP file")?;
    let reducer = fusion::correct::Reducer::new(
        fusion::earth::Earth::new(table),
        fusion::sky::Refraction::Bennett {
            pressure_kpa: cfg.refraction.pressure_kpa,
            temperature_c: cfg.refraction.temperature_c,
        },
    )?;
    Ok(Pipeline::new(reducer, Settings::from_config(cfg)))
}

/// Runs the demo until SIGTERM/SIGINT.
pub fn run() -> anyhow::Result<ExitCode> {
    crate::logging::init();
    // Start on the next whole second: simulated time is host time.
    let now = crate::clock::posix_us(std::time::SystemTime::now());
    let sc = scenario((now / 1_000_000 + 1) * 1_000_000)?;
    let keys = {
        let sky = StarSky::from_text(&sc, FINALS, Some(LEAP))?;
        Generator::new(&sc, &sky)?.source_keys()
    };
    let cfg = config(&sc, &keys)?;
    let mut decoders = Decoders::new();
    for (i, s) in cfg.sources.iter().enumerate() {
        let d = pipeline::decoders::SourceDecoder::new(&s.protocol, &s.protocol_keys)
            .map_err(|e| e.into_config_error("<built-in demo>", &format!("source[{i}]")))?;
        decoders.push(d);
    }
    let core = Core::new(
        pipeline(&cfg)?,
        pipeline::session::SessionState::new(pipeline::session::SessionSettings::from_config(&cfg)),
    );
    tracing::info!(
        "demo: simulated rig at {:.3} N {:.3} E, azimuth {:.1}°; a FIX every 10 s on stdout and tcp {ADDR}",
        sc.site.latitude_deg,
        sc.site.longitude_deg,
        sc.attitude.azimuth_deg
    );
    let opts = super::Options {
        stdout: true,
        sim: Some(SimRig {
            scenario: sc,
            finals: FINALS,
            leap: Some(LEAP),
        }),
        ..super::Options::default()
    };
    // One thread: the load is a few hundred small messages a second, and a single-threaded
    // runtime spares the cross-thread wake-ups that dominate its CPU use (measured: 1.4% of
    // a core with two workers). File I/O still runs on tokio's blocking pool.
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the runtime")?;
    rt.block_on(super::run(
        cfg,
        core,
        decoders,
        opts,
        crate::systemd::Notifier::from_env(),
    ))?;
    rt.shutdown_timeout(std::time::Duration::from_millis(50));
    Ok(ExitCode::SUCCESS)
}
