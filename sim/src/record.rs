//! Recordings: the generator's events written per sensor in each protocol's recording
//! format, the `rig.toml` that `starfix solve` accepts, and `truth.json`.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;
use protocols::candump;

use fusion::units::ARCSEC;
use pipeline::timefmt::iso_posix_micros;

use crate::events::{Event, Generator};
use crate::kinds::{Protocol, Transport};
use crate::rig::GAMMA;
use crate::scenario::Scenario;
use crate::sky::{repo_eop_file, Sky, StarSky};
use crate::writers::Wire;

/// Everything `starfix simulate` writes, in memory.
#[derive(Debug, Clone)]
pub struct Recordings {
    /// Files by path relative to the output directory (recordings, EOP copies).
    pub files: Vec<(String, Vec<u8>)>,
    /// The rig configuration.
    pub rig_toml: String,
    /// The truth.
    pub truth: Truth,
}

/// The truth of a simulated recording (`truth.json`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct Truth {
    /// Start, ISO-8601 UTC.
    pub start: String,
    /// End, ISO-8601 UTC.
    pub end: String,
    /// Astronomical latitude, degrees (of bias epoch 0; see `epochs`).
    pub lat: f64,
    /// Astronomical longitude, degrees east (of bias epoch 0).
    pub lon: f64,
    /// Azimuth of body +x from astronomical north, degrees, [0, 360).
    pub azimuth: f64,
    /// Roll φb, degrees.
    pub roll: f64,
    /// Pitch θb, degrees.
    pub pitch: f64,
    /// Geodetic latitude, degrees.
    pub lat_geodetic: f64,
    /// Geodetic longitude, degrees east.
    pub lon_geodetic: f64,
    /// Height above the ellipsoid, m.
    pub height_m: f64,
    /// Length of a bias epoch, seconds (0: one epoch).
    pub bias_epoch_s: f64,
    /// The bias draws of each epoch.
    pub epochs: Vec<EpochTruth>,
    /// The motion episode, ISO-8601 start and end.
    pub motion: Option<[String; 2]>,
    /// Per sensor: what was written and which faults.
    pub sensors: Vec<SensorTruth>,
}

/// The biases of one epoch.
#[derive(Debug, Clone, serde::Serialize)]
pub struct EpochTruth {
    /// Start, ISO-8601 UTC (rig clock).
    pub start: String,
    /// Astronomical latitude, degrees.
    pub lat: f64,
    /// Astronomical longitude, degrees.
    pub lon: f64,
    /// Deflection of the vertical ξ, η, arcseconds.
    pub deflection_arcsec: [f64; 2],
    /// Tracker misalignment δe, arcseconds (sensor frame).
    pub misalignment_arcsec: [f64; 3],
    /// Accelerometer bias per body axis, µg.
    pub accel_bias_ug: [f64; 3],
    /// Clock error δT of the rig clock, seconds.
    pub clock_error_s: f64,
}

/// What one sensor's recording holds.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct SensorTruth {
    /// Source name.
    pub name: String,
    /// Protocol key.
    pub protocol: String,
    /// Recording file, relative to the output directory.
    pub file: String,
    /// Frames (samples) written.
    pub frames: u64,
    /// Tracker frames with a misidentified star field.
    pub misidentified: u64,
    /// Tracker frames sent as −q.
    pub sign_flipped: u64,
    /// Frames written during the motion episode.
    pub moving: u64,
    /// Error frames logged (CAN).
    pub error_frames: u64,
}

fn file_name(name: &str, p: Protocol) -> String {
    match (p.transport(), p) {
        (_, Protocol::Nmea) => format!("{name}.nmea"),
        (Transport::Serial, _) => format!("{name}.bin"),
        (Transport::StampedSerial, _) => format!("{name}.stamped"),
        (Transport::Can, _) => format!("{name}.log"),
    }
}

/// Simulates a scenario with the repository's bundled EOP data (`data/eop/`).
pub fn simulate(sc: &Scenario) -> anyhow::Result<Recordings> {
    let eop = repo_eop_file();
    let sky = StarSky::from_eop_file(sc, &eop)?;
    simulate_with(sc, &sky, &eop)
}

/// Simulates a scenario over `sky`; `eop_file` is what `rig.toml` points at (copied into the
/// recordings when `rig.eop = "copy"`, with `Leap_Second.dat` if it sits beside it).
pub fn simulate_with(sc: &Scenario, sky: &dyn Sky, eop_file: &Path) -> anyhow::Result<Recordings> {
    let mut gen = Generator::new(sc, sky)?;
    let protocols: Vec<Protocol> = sc
        .sensors
        .iter()
        .map(|s| {
            Protocol::parse(&s.protocol).ok_or_else(|| anyhow::anyhow!("protocol {}", s.protocol))
        })
        .collect::<anyhow::Result<_>>()?;
    let mut bodies: Vec<Vec<u8>> = protocols
        .iter()
        .map(|p| match p.transport() {
            Transport::StampedSerial => format!("{}\n", protocols::stamped::HEADER).into(),
            _ => Vec::new(),
        })
        .collect();
    let mut truth_sensors: Vec<SensorTruth> = sc
        .sensors
        .iter()
        .zip(&protocols)
        .map(|(s, p)| SensorTruth {
            name: s.name.clone(),
            protocol: s.protocol.clone(),
            file: file_name(&s.name, *p),
            ..SensorTruth::default()
        })
        .collect();
    let iface = candump::Iface::new("can0").ok_or_else(|| anyhow::anyhow!("iface name"))?;
    for ev in gen.by_ref() {
        let ev: Event = ev?;
        let i = ev.sensor;
        let body = &mut bodies[i];
        let st = &mut truth_sensors[i];
        match &ev.wire {
            Wire::CanError { .. } => st.error_frames += 1,
            _ if ev.starts_sample => {
                st.frames += 1;
                st.misidentified += u64::from(ev.faults.misidentified);
                st.sign_flipped += u64::from(ev.faults.sign_flipped);
                st.moving += u64::from(ev.faults.moving);
            }
            _ => {}
        }
        write_event(body, &ev, protocols[i], iface)?;
    }
    let rig = gen.rig().clone();
    let keys = gen.source_keys();

    // The EOP data the rig reads.
    let mut files: Vec<(String, Vec<u8>)> = Vec::new();
    let eop_path = if sc.rig.eop == "copy" {
        let data = std::fs::read(eop_file)
            .with_context(|| format!("cannot read EOP file {}", eop_file.display()))?;
        files.push(("eop/finals2000A.all".into(), data));
        if let Some(leap) = eop_file.parent().map(|d| d.join("Leap_Second.dat")) {
            if let Ok(d) = std::fs::read(&leap) {
                files.push(("eop/Leap_Second.dat".into(), d));
            }
        }
        "eop/finals2000A.all".to_string()
    } else if sc.rig.eop == "repo" {
        std::fs::canonicalize(eop_file)
            .unwrap_or_else(|_| eop_file.to_path_buf())
            .display()
            .to_string()
    } else {
        sc.rig.eop.clone()
    };
    for (s, body) in truth_sensors.iter().zip(bodies) {
        files.push((s.file.clone(), body));
    }

    let rig_toml = rig_toml(sc, &eop_path, &truth_sensors, &keys);
    let start = sc.start_us()?;
    let end = start + (sc.duration_s * 1e6) as i64;
    let last_epoch = rig.epoch_index(end - 1);
    // x · (180/π), not x / DEG: the two differ in the last bit, and truth.json keeps every digit.
    let d = 180.0 / std::f64::consts::PI;
    let epochs: Vec<EpochTruth> = (0..=last_epoch)
        .map(|k| {
            let e = rig.epoch(k);
            let b = e.biases;
            EpochTruth {
                start: iso_posix_micros(rig.epoch_start(k), false),
                lat: e.lat_astro * d,
                lon: wrap180(e.lon_astro * d),
                deflection_arcsec: b.deflection_rad.map(|v| v / ARCSEC),
                misalignment_arcsec: b.misalignment_rad.map(|v| v / ARCSEC),
                accel_bias_ug: b.accel_bias.map(|v| v / GAMMA * 1e6),
                clock_error_s: b.clock_error_s,
            }
        })
        .collect();
    let (lat_g, lon_g) = rig.geodetic();
    let truth = Truth {
        start: iso_posix_micros(start, false),
        end: iso_posix_micros(end, false),
        lat: epochs.first().map(|e| e.lat).unwrap_or(lat_g * d),
        lon: epochs.first().map(|e| e.lon).unwrap_or(lon_g * d),
        azimuth: sc.attitude.azimuth_deg.rem_euclid(360.0),
        roll: sc.attitude.roll_deg,
        pitch: sc.attitude.pitch_deg,
        lat_geodetic: lat_g * d,
        lon_geodetic: wrap180(lon_g * d),
        height_m: sc.site.height_m,
        bias_epoch_s: sc.bias_epoch_s,
        epochs,
        motion: sc.motion.as_ref().map(|m| {
            [
                iso_posix_micros(start + (m.start_s * 1e6) as i64, false),
                iso_posix_micros(start + ((m.start_s + m.duration_s) * 1e6) as i64, false),
            ]
        }),
        sensors: truth_sensors,
    };
    Ok(Recordings {
        files,
        rig_toml,
        truth,
    })
}

fn wrap180(x: f64) -> f64 {
    (x + 180.0).rem_euclid(360.0) - 180.0
}

/// Appends one event to its sensor's recording.
fn write_event(
    body: &mut Vec<u8>,
    ev: &Event,
    p: Protocol,
    iface: candump::Iface,
) -> anyhow::Result<()> {
    let stamp = candump::Timestamp::from_micros(u64::try_from(ev.time_us).unwrap_or(0));
    match (&ev.wire, p.transport()) {
        (Wire::Bytes(b), Transport::Serial) => body.extend_from_slice(b),
        (Wire::Bytes(b), Transport::StampedSerial) => {
            protocols::stamped::encode(ev.time_us, b, body)?
        }
        (Wire::Can { id, data }, Transport::Can) => {
            let data = candump::Payload::new(data)
                .ok_or_else(|| anyhow::anyhow!("CAN payload over 64 bytes"))?;
            candump::write_record(
                body,
                &candump::Record {
                    time: stamp,
                    iface,
                    frame: candump::CanFrame::Data { id: *id, data },
                },
            );
        }
        (Wire::CanError { class }, Transport::Can) => {
            let mut d = [0u8; 8];
            if class & candump::ErrorFrame::CONTROLLER != 0 {
                d[1] = 0x01; // CAN_ERR_CRTL_RX_OVERFLOW
            }
            let data = candump::Payload::new(&d).ok_or_else(|| anyhow::anyhow!("payload"))?;
            candump::write_record(
                body,
                &candump::Record {
                    time: stamp,
                    iface,
                    frame: candump::CanFrame::Error(candump::ErrorFrame {
                        class: *class,
                        data,
                    }),
                },
            );
        }
        (w, t) => anyhow::bail!("{w:?} cannot travel on {t:?}"),
    }
    Ok(())
}

fn toml_str(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

/// The `rig.toml` of a scenario: docs/interface.md keys, relative replay paths.
fn rig_toml(sc: &Scenario, eop: &str, sensors: &[SensorTruth], keys: &[toml::Table]) -> String {
    let e = &sc.errors;
    let mut t = String::new();
    let _ = writeln!(
        t,
        "# Written by `starfix simulate` (seed {}). Replay paths are relative to this file.",
        sc.seed
    );
    let _ = writeln!(t, "\n[eop]\nfile = {}", toml_str(eop));
    let _ = writeln!(
        t,
        "\n[mount]\nroll_deg = {:?}\npitch_deg = {:?}\nyaw_deg = {:?}",
        sc.mount.roll_deg, sc.mount.pitch_deg, sc.mount.yaw_deg
    );
    let _ = writeln!(t, "\n[window]\nframes = {}", sc.rig.window_frames);
    let _ = writeln!(
        t,
        "\n[refraction]\nmodel = {}\npressure_kpa = {:?}\ntemperature_c = {:?}",
        toml_str(&sc.atmosphere.refraction),
        sc.atmosphere.pressure_kpa,
        sc.atmosphere.temperature_c
    );
    match &sc.rig.errors {
        Some(table) => {
            let _ = writeln!(t, "\n[errors]\n{table}");
        }
        None => {
            let _ = writeln!(
                t,
                "\n[errors]\n# The scenario's error model. An accelerometer bias (accel_bias_ug = {:?}) \
                 has no configuration key: accel_ug is the white part.\n\
                 tracker_cross_arcsec = {:?}\ntracker_roll_arcsec = {:?}\naccel_ug = {:?}\n\
                 alignment_deg = {:?}\ngravity_ug = {:?}\nclock_s = {:?}",
                e.accel_bias_ug,
                e.tracker_cross_arcsec,
                e.tracker_roll_arcsec,
                e.accel_ug,
                e.alignment_deg,
                e.gravity_ug,
                e.clock_s
            );
        }
    }
    if sc.rig.declare_deflection {
        if let (Some(xi), Some(eta)) = (sc.site.deflection_xi_arcsec, sc.site.deflection_eta_arcsec)
        {
            let _ = writeln!(
                t,
                "\n[site]\ndeflection_xi_arcsec = {xi:?}\ndeflection_eta_arcsec = {eta:?}"
            );
        }
    }
    let _ = writeln!(
        t,
        "\n[budget]\nlatitude_deg = {:?}\nlongitude_deg = {:?}\nroll_deg = {:?}\npitch_deg = {:?}\n\
         yaw_deg = {:?}\nframes = {}",
        sc.site.latitude_deg,
        sc.site.longitude_deg,
        sc.attitude.roll_deg,
        sc.attitude.pitch_deg,
        sc.attitude.azimuth_deg,
        sc.rig.window_frames
    );
    for ((s, spec), k) in sensors.iter().zip(&sc.sensors).zip(keys) {
        let role = spec.role.key();
        let _ = writeln!(
            t,
            "\n[[source]]\nname = {}\nrole = \"{role}\"\nprotocol = {}\nreplay = {}",
            toml_str(&s.name),
            toml_str(&s.protocol),
            toml_str(&s.file)
        );
        for (key, v) in k {
            let _ = writeln!(t, "{key} = {v}");
        }
    }
    t
}

impl Recordings {
    /// Writes every file, `rig.toml` and `truth.json` into `dir` (created if missing).
    pub fn write(&self, dir: &Path) -> anyhow::Result<()> {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        for (rel, data) in &self.files {
            let p = dir.join(rel);
            if let Some(parent) = p.parent() {
                std::fs::create_dir_all(parent)
                    .with_context(|| format!("cannot create {}", parent.display()))?;
            }
            std::fs::write(&p, data).with_context(|| format!("cannot write {}", p.display()))?;
        }
        let rig = dir.join("rig.toml");
        std::fs::write(&rig, &self.rig_toml)
            .with_context(|| format!("cannot write {}", rig.display()))?;
        let truth = dir.join("truth.json");
        let json = serde_json::to_string_pretty(&self.truth)?;
        std::fs::write(&truth, json + "\n")
            .with_context(|| format!("cannot write {}", truth.display()))?;
        Ok(())
    }
}
