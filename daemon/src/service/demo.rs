//! `starfixd --demo`: the whole service on a built-in simulated rig, with no hardware and no
//! files: a level rig in Berlin (Sagitta at 10 Hz, a Jewell inclinometer at 20 Hz, NMEA
//! time), 100-frame windows (a FIX every 10 s), the bundled IERS file compiled in. Fixes,
//! sessions and discarded windows go to stdout, and gpsd-style to TCP on 127.0.0.1:2949.
//!
//! The rig turns by itself between two faces 180° apart ([`FACES`]): six windows at face I,
//! a 20 s turn with the tracker silent, six windows at face II, and so on for a day. Its
//! tracker is misaligned on its mount by the paper's σe = 0.01° per axis (drawn once, about
//! 1.5 km on the ground with this seed): body-fixed, so it turns with the rig. Each face's
//! fixes are off by it, the other face's the other way, and the SESSION that follows every
//! FIX estimates it as a calibration once there are two faces — from ~90 s on (face II's
//! first window), its σ tens of metres against a window's 1.1 km. The sensors carry the
//! paper's white noise (σc 15″, σb 100″, σa 100 µg, Table 1); there is no gravity deflection
//! (astronomical coordinates are defined by the plumb line) and the clock is NMEA's.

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

/// The face schedule: face I for [`FACE_S`], a turn of [`TURN_S`], face II, a turn back…
pub const FACES: [f64; 2] = [37.0, 217.0];
/// Time at each face: six 10 s windows.
pub const FACE_S: f64 = 60.0;
/// Time spent turning between faces, the tracker silent (more than `[session] turn_gap_s`,
/// so the pipeline closes the window at the turn).
pub const TURN_S: f64 = 20.0;
/// Length of the simulated day.
const DAY_S: f64 = 86400.0;

/// The `[[face]]` tables of a day: the faces alternate until the next would not fit.
fn face_tables() -> String {
    let mut t = String::new();
    let mut end = 0.0;
    for k in 0.. {
        let turn = if k == 0 { 0.0 } else { TURN_S };
        if end + turn + FACE_S > DAY_S {
            break;
        }
        t.push_str(&format!(
            "[[face]]\nazimuth_deg = {:?}\nturn_s = {turn:?}\nduration_s = {FACE_S:?}\n",
            FACES[k % 2]
        ));
        end += turn + FACE_S;
    }
    t
}

pub(crate) fn scenario(start_us: i64) -> anyhow::Result<Scenario> {
    let text = format!(
        r#"
seed = 2949
start = "{}"
duration_s = {DAY_S:?}
[site]
latitude_deg = 52.516
longitude_deg = 13.378
[attitude]
roll_deg = 0.4
pitch_deg = -0.3
azimuth_deg = {:?}
[errors]
tracker_cross_arcsec = 15.0
tracker_roll_arcsec = 100.0
accel_ug = 100.0
alignment_deg = 0.01
{}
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
        pipeline::timefmt::iso_posix_micros(start_us, false),
        FACES[0],
        face_tables()
    );
    Scenario::from_toml(&text, "<built-in demo scenario>")
}

/// The demo's rig configuration, with the sources' protocol keys as the simulator writes them.
pub(crate) fn config(sc: &Scenario, keys: &[toml::Table], tcp: &str) -> anyhow::Result<Config> {
    let mut t = format!(
        "[eop]\nfile = \"<built-in>\"\n\n[mount]\nroll_deg = 180.0\npitch_deg = 0.0\nyaw_deg = 0.0\n\n\
         [window]\nframes = 100\n\n[refraction]\nmodel = \"bennett\"\npressure_kpa = {:?}\ntemperature_c = {:?}\n\n\
         [errors]\ntracker_cross_arcsec = {:?}\ntracker_roll_arcsec = {:?}\naccel_ug = {:?}\n\
         alignment_deg = {:?}\ngravity_ug = {:?}\n",
        sc.atmosphere.pressure_kpa,
        sc.atmosphere.temperature_c,
        sc.errors.tracker_cross_arcsec,
        sc.errors.tracker_roll_arcsec,
        sc.errors.accel_ug,
        sc.errors.alignment_deg,
        sc.errors.gravity_ug
    );
    for (s, k) in sc.sensors.iter().zip(keys) {
        let role = s.role.key();
        t.push_str(&format!(
            "\n[[source]]\nname = {:?}\nrole = \"{role}\"\nprotocol = {:?}\ndevice = \"sim:{}\"\n",
            s.name, s.protocol, s.name
        ));
        for (key, v) in k {
            t.push_str(&format!("{key} = {v}\n"));
        }
    }
    t.push_str(&format!("\n[publish]\ntcp = \"{tcp}\"\nstdout = true\n"));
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

/// How the demo runs: its pace and where it serves.
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// Simulated seconds per second (1: real time, as a newcomer sees it).
    pub pace: f64,
    /// The TCP address ([`ADDR`] by default).
    pub tcp: String,
}

impl Default for DemoOptions {
    fn default() -> Self {
        DemoOptions {
            pace: 1.0,
            tcp: ADDR.into(),
        }
    }
}

/// Runs the demo until SIGTERM/SIGINT.
pub fn run(demo: DemoOptions) -> anyhow::Result<ExitCode> {
    crate::logging::init();
    // Start on a whole second, one to two seconds from now: simulated time is host time (times
    // the pace), and the simulator sets up its sky meanwhile instead of skipping the first
    // frames.
    let now = crate::clock::posix_us(std::time::SystemTime::now());
    let sc = scenario((now / 1_000_000 + 2) * 1_000_000)?;
    let keys = {
        let sky = StarSky::from_text(&sc, FINALS, Some(LEAP))?;
        Generator::new(&sc, &sky)?.source_keys()
    };
    let cfg = config(&sc, &keys, &demo.tcp)?;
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
    let at = |s: f64| s / demo.pace;
    tracing::info!(
        "demo: simulated rig at {:.3} N {:.3} E, pace x{}; a FIX every {:.1} s, each followed by \
         its SESSION, on stdout and tcp {}",
        sc.site.latitude_deg,
        sc.site.longitude_deg,
        demo.pace,
        at(10.0),
        demo.tcp
    );
    tracing::info!(
        "demo: face I at azimuth {:.0}° for {:.0} s, a {:.0} s turn (tracker silent), face II at \
         {:.0}° from {:.0} s, and back: the first SESSION of two faces, with a calibration, \
         at ~{:.0} s",
        FACES[0],
        at(FACE_S),
        at(TURN_S),
        FACES[1],
        at(FACE_S + TURN_S),
        at(FACE_S + TURN_S + 10.0)
    );
    let opts = super::Options {
        stdout: true,
        stdout_select: crate::publish::stdout::Select::Results,
        sim: Some(SimRig {
            scenario: sc,
            finals: FINALS,
            leap: Some(LEAP),
            pace: demo.pace,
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
