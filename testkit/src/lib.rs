//! What starfix's tests, benches and examples share (never shipped: `publish = false`).
//!
//! Writes the recordings of a
//! static rig — Sagitta raw serial capture, J1939 SSI2 candump log, NMEA ZDA stamped serial
//! recording — with the tracker attitudes from the star-level forward model
//! (`fusion::starfield::tracker_report`), and the rig.toml that reads them.
#![allow(dead_code)]

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use fusion::correct::Reducer;
use fusion::earth::Earth;
use fusion::eop::EopTable;
use fusion::rotation;
use fusion::sky::{Refraction, Site};
use fusion::solver::{self, Mount};
use fusion::tilt::{Slopes, Tilt};
use fusion::Utc;
use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use protocols::j1939::{encode_ssi2, Compensation, FigureOfMerit, Ssi2};
use protocols::nmea::{SentenceKind, TimeSentence};
use protocols::sagitta::{self, Solution};
use protocols::TimeMark;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

/// The repository's bundled IERS files (data/eop), so the tests need nothing outside the checkout.
pub const EOP_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/eop");

pub fn eop_file() -> PathBuf {
    PathBuf::from(EOP_DIR).join("finals2000A.all")
}

pub fn reducer(refraction: Refraction) -> Reducer {
    let f = eop_file();
    let finals = std::fs::read_to_string(&f).expect("finals2000A.all");
    let leap = std::fs::read_to_string(f.with_file_name("Leap_Second.dat")).ok();
    let table = EopTable::from_files(&finals, leap.as_deref()).expect("eop table");
    Reducer::new(Earth::new(table), refraction).expect("reducer")
}

pub const AS: f64 = std::f64::consts::PI / 648_000.0;

/// 1/32768°: the SSI2 resolution; slopes on this grid are sent exactly.
pub const SSI2_LSB_DEG: f64 = 1.0 / 32768.0;

/// What is simulated.
#[derive(Debug, Clone)]
pub struct Rig {
    /// Astronomical latitude, longitude (degrees) and azimuth of body +x (degrees).
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub azimuth_deg: f64,
    /// Slopes of body x and y (docs/interface.md convention), degrees — keep them on the SSI2 grid.
    pub slopes_deg: [f64; 2],
    /// `[mount]` roll, pitch, yaw, degrees.
    pub mount_deg: [f64; 3],
    /// POSIX µs of the first tracker frame.
    pub start_us: i64,
    /// Tracker frames and their period.
    pub frames: usize,
    pub tracker_period_us: i64,
    /// Inclinometer period.
    pub tilt_period_us: i64,
    /// White noise: tracker cross, roll (arcsec), accelerometer (µg); 0 = noise-free.
    pub sigma_cross_arcsec: f64,
    pub sigma_roll_arcsec: f64,
    pub sigma_accel_ug: f64,
    pub seed: u64,
    /// The rig turning in azimuth (motion), arcsec per second; 0 = static.
    pub azimuth_rate_arcsec_s: f64,
    /// The rig wobbling in azimuth with a 2 s period, amplitude arcsec; 0 = none.
    pub azimuth_wobble_arcsec: f64,
    /// Faults in the tracker stream.
    pub faults: Faults,
    /// Fixed tracker misalignment, arcsec, sensor frame as the simulator draws it
    /// (`C_s^b = M exp([δe×])`, sim::rig); 0 = the nominal mount exactly.
    pub misalignment_arcsec: [f64; 3],
    /// Fixed zero offset of the inclinometer's two angles as sent (slopes), arcsec.
    pub tilt_offset_arcsec: [f64; 2],
}

/// Faults injected into the Sagitta stream.
#[derive(Debug, Clone, Default)]
pub struct Faults {
    /// Frame indices after which garbage bytes are inserted.
    pub garbage_after: Vec<usize>,
    /// Frame indices sent with a corrupted checksum.
    pub corrupt: Vec<usize>,
    /// Frame indices sent truncated.
    pub truncate: Vec<usize>,
    /// First frame of a dropout and its length.
    pub dropout: Option<(usize, usize)>,
    /// Frame indices whose quaternion is sent negated.
    pub sign_flip: Vec<usize>,
    /// Frame indices whose star field is misidentified: (index, angle degrees).
    pub misidentified: Vec<(usize, f64)>,
}

impl Rig {
    pub fn zenith() -> Rig {
        Rig {
            lat_deg: 35.0,
            lon_deg: 50.0,
            azimuth_deg: 30.0,
            slopes_deg: [0.5, -0.25],
            mount_deg: [180.0, 0.0, 0.0],
            // 2024-06-15T20:00:00Z: inside the observed part of the EOP table.
            start_us: 1_718_481_600_000_000,
            frames: 300,
            tracker_period_us: 200_000,
            tilt_period_us: 50_000,
            sigma_cross_arcsec: 0.0,
            sigma_roll_arcsec: 0.0,
            sigma_accel_ug: 0.0,
            seed: 1,
            azimuth_rate_arcsec_s: 0.0,
            azimuth_wobble_arcsec: 0.0,
            faults: Faults::default(),
            misalignment_arcsec: [0.0; 3],
            tilt_offset_arcsec: [0.0; 2],
        }
    }

    pub fn tilt(&self) -> Tilt {
        Slopes::from_degrees(self.slopes_deg[0], self.slopes_deg[1])
            .to_tilt()
            .expect("tilt")
    }

    pub fn mount(&self) -> Mount {
        Mount::from_degrees(self.mount_deg[0], self.mount_deg[1], self.mount_deg[2])
    }

    /// The tracker's true mount: the nominal one times the misalignment (sensor frame).
    pub fn true_mount(&self) -> Mount {
        let d = Vector3::from(self.misalignment_arcsec) * AS;
        Mount {
            c_s_b: self.mount().c_s_b * rotation::exp(&d),
        }
    }

    pub fn end_us(&self) -> i64 {
        self.start_us + self.frames as i64 * self.tracker_period_us
    }
}

/// The three recordings' bytes.
pub struct Recordings {
    pub sagitta: Vec<u8>,
    pub candump: String,
    pub nmea: String,
}

fn sod(posix_us: i64) -> (i32, u8, u8, f64) {
    let u = Utc::from_posix_micros(posix_us, false).expect("utc");
    let c = u.to_calendar();
    (c.year, c.month, c.day, u.sod)
}

/// The rig's true sensor → ITRS attitude and its site.
pub fn truth(rig: &Rig) -> (Rotation3<f64>, Site) {
    let (lat, lon) = (rig.lat_deg.to_radians(), rig.lon_deg.to_radians());
    let c_s_e = solver::forward(
        lat,
        lon,
        &rig.tilt(),
        rig.azimuth_deg.to_radians(),
        &rig.true_mount(),
    );
    let site = Site {
        lat_rad: lat,
        lon_rad: lon,
        height_m: 0.0,
    };
    (c_s_e, site)
}

/// Appends the candump -l line of an SSI2 frame (source address 0xE2, slopes on the
/// 0.002° grid) received at POSIX µs `r_us`.
fn ssi2_candump(out: &mut String, m: &Slopes, r_us: i64) {
    let snap = |r: f64| (r.to_degrees() / SSI2_LSB_DEG).round() * SSI2_LSB_DEG;
    let f = Ssi2 {
        pitch_deg: snap(m.first),
        roll_deg: snap(m.second),
        pitch_compensation: Compensation::On,
        pitch_merit: FigureOfMerit::Normal,
        roll_compensation: Compensation::On,
        roll_merit: FigureOfMerit::Normal,
        latency_ms: Some(1.0),
    };
    let (id, data) = encode_ssi2(&f, 0xE2).expect("ssi2");
    let raw = match id {
        embedded_can::Id::Extended(e) => format!("{:08X}", e.as_raw()),
        embedded_can::Id::Standard(s) => format!("{:03X}", s.as_raw()),
    };
    let hex: String = data.iter().map(|b| format!("{b:02X}")).collect();
    let _ = writeln!(
        out,
        "({}.{:06}) can0 {raw}#{hex}",
        r_us.div_euclid(1_000_000),
        r_us.rem_euclid(1_000_000)
    );
}

/// Appends the stamped-recording line of a ZDA sentence for `mark`, read at POSIX µs `r_us`.
fn stamped_zda(out: &mut String, mark: TimeMark, r_us: i64) {
    let ts = TimeSentence {
        kind: SentenceKind::Zda,
        talker: *b"GP",
        mark,
        local_offset_min: Some(0),
    };
    let mut line = Vec::new();
    protocols::nmea::encode(&ts, 2, &mut line).expect("zda");
    let mut rec = Vec::new();
    protocols::stamped::encode(r_us, &line, &mut rec).expect("stamped");
    out.push_str(std::str::from_utf8(&rec).expect("ascii"));
}

/// The header of the stamped NMEA recording.
const NMEA_HEADER: &str = "# starfix-stamped v1 protocol=nmea device=/dev/ttyS1\n";

/// Simulates the rig.
pub fn record(rig: &Rig, reducer: &Reducer) -> Recordings {
    let mut rng = StdRng::seed_from_u64(rig.seed);
    let (lat, lon) = (rig.lat_deg.to_radians(), rig.lon_deg.to_radians());
    let tilt = rig.tilt();
    let (c_s_e, site) = truth(rig);
    let f = &rig.faults;

    // Tracker: Sagitta SLIP frames, raw capture.
    let mut sag = Vec::new();
    for k in 0..rig.frames {
        if let Some((a, n)) = f.dropout {
            if (a..a + n).contains(&k) {
                continue;
            }
        }
        let t_us = rig.start_us + k as i64 * rig.tracker_period_us;
        let t = Utc::from_posix_micros(t_us, false).expect("utc");
        let c_s_e = if rig.azimuth_rate_arcsec_s != 0.0 || rig.azimuth_wobble_arcsec != 0.0 {
            let dt = (t_us - rig.start_us) as f64 * 1e-6;
            let az = rig.azimuth_deg.to_radians()
                + rig.azimuth_rate_arcsec_s * AS * dt
                + rig.azimuth_wobble_arcsec * AS * (std::f64::consts::PI * dt).sin();
            solver::forward(lat, lon, &tilt, az, &rig.true_mount())
        } else {
            c_s_e
        };
        let mut c_s_i: Rotation3<f64> =
            fusion::starfield::tracker_report(reducer, t, &c_s_e, &site).expect("report");
        if rig.sigma_cross_arcsec > 0.0 || rig.sigma_roll_arcsec > 0.0 {
            // Paper eq. (1): Ĉ = C (I + [δθ×]), per sensor axis.
            let n = |s: f64, rng: &mut StdRng| s * AS * rng.sample::<f64, _>(StandardNormal);
            let d = Vector3::new(
                n(rig.sigma_cross_arcsec, &mut rng),
                n(rig.sigma_cross_arcsec, &mut rng),
                n(rig.sigma_roll_arcsec, &mut rng),
            );
            c_s_i *= rotation::exp(&d);
        }
        if let Some(&(_, deg)) = f.misidentified.iter().find(|(i, _)| *i == k) {
            // A wrong star field: the whole attitude off by `deg` about a tilted axis.
            let axis = Vector3::new(0.6, -0.48, 0.64).normalize();
            c_s_i = Rotation3::new(axis * deg.to_radians()) * c_s_i;
        }
        let q = UnitQuaternion::from_rotation_matrix(&c_s_i);
        let mut qv = [q.w, q.i, q.j, q.k];
        if f.sign_flip.contains(&k) {
            qv = qv.map(|c| -c);
        }
        let sol = Solution {
            counter: k as u32,
            time_us: t_us as u64,
            quaternion: qv.map(|c| c as f32),
            stars_matched: 20,
            ..Solution::default()
        };
        let mut frame = Vec::new();
        sagitta::encode(&sol, &mut frame);
        if f.corrupt.contains(&k) {
            // Flip a bit in the quaternion: the XXH32 no longer matches.
            let i = frame.len() / 2;
            frame[i] ^= if frame[i] == 0xC0 || frame[i] == 0xDB {
                0
            } else {
                0x10
            };
        }
        if f.truncate.contains(&k) {
            frame.truncate(frame.len() / 2);
        }
        sag.extend_from_slice(&frame);
        if f.garbage_after.contains(&k) {
            sag.extend_from_slice(&[0x00, 0x55, 0xC0, 0x13, 0x37, 0xDB, 0x01, 0xC0, 0xFF]);
        }
    }

    // Inclinometer: SSI2 on CAN, candump -l log.
    let mut can = String::new();
    let g_ug = 1e6;
    let a_true = tilt.specific_force();
    let mut t_us = rig.start_us - 2 * rig.tilt_period_us;
    while t_us <= rig.end_us() + 2 * rig.tilt_period_us {
        let mut a = a_true * g_ug / a_true.norm();
        if rig.sigma_accel_ug > 0.0 {
            for i in 0..3 {
                a[i] += rig.sigma_accel_ug * rng.sample::<f64, _>(StandardNormal);
            }
        }
        let mut m = Tilt::from_specific_force(&a)
            .expect("tilt")
            .to_slopes()
            .expect("slopes");
        m.first += rig.tilt_offset_arcsec[0] * AS;
        m.second += rig.tilt_offset_arcsec[1] * AS;
        // Received 1 ms after the sample (the latency byte).
        ssi2_candump(&mut can, &m, t_us + 1_000);
        t_us += rig.tilt_period_us;
    }

    // Time: NMEA ZDA at 1 Hz, stamped, received 50 ms after the second it labels.
    let mut nmea = String::from(NMEA_HEADER);
    let mut s_us = (rig.start_us / 1_000_000 - 1) * 1_000_000;
    while s_us <= rig.end_us() + 1_000_000 {
        let (year, month, day, second_of_day) = sod(s_us);
        let mark = TimeMark {
            year,
            month,
            day,
            second_of_day,
            valid: true,
        };
        stamped_zda(&mut nmea, mark, s_us + 50_000);
        s_us += 1_000_000;
    }
    Recordings {
        sagitta: sag,
        candump: can,
        nmea,
    }
}

/// Writes the recordings and a rig.toml into `dir`; returns the config path.
pub fn write(dir: &Path, rig: &Rig, rec: &Recordings, extra: &str) -> PathBuf {
    write_rig(
        dir,
        rig,
        ("rec/tracker.bin", &rec.sagitta),
        "protocol = \"sagitta\"\nreplay = \"rec/tracker.bin\"",
        &rec.candump,
        &rec.nmea,
        "",
        extra,
    )
}

/// Writes a tracker recording (`file`, bytes), the SSI2 candump log and the stamped NMEA
/// recording into `dir/rec`, and the rig.toml that reads them (`tracker`: the tracker
/// source's protocol keys; `eop_extra` goes into `[eop]`, `extra` after `[mount]`).
#[allow(clippy::too_many_arguments)]
fn write_rig(
    dir: &Path,
    rig: &Rig,
    (file, bytes): (&str, &[u8]),
    tracker: &str,
    candump: &str,
    nmea: &str,
    eop_extra: &str,
    extra: &str,
) -> PathBuf {
    std::fs::create_dir_all(dir.join("rec")).expect("mkdir");
    std::fs::write(dir.join(file), bytes).expect("write");
    std::fs::write(dir.join("rec/tilt.log"), candump).expect("write");
    std::fs::write(dir.join("rec/gps.stamped"), nmea).expect("write");
    let [r, p, y] = rig.mount_deg;
    let toml = format!(
        r#"[eop]
file = "{eop}"
{eop_extra}

[mount]
roll_deg = {r:?}
pitch_deg = {p:?}
yaw_deg = {y:?}

{extra}

[[source]]
name = "tracker"
role = "tracker"
{tracker}

[[source]]
name = "tilt"
role = "inclinometer"
protocol = "j1939-ssi2"
replay = "rec/tilt.log"
source_address = 0xE2

[[source]]
name = "gps"
role = "time"
protocol = "nmea"
replay = "rec/gps.stamped"
time_latency_s = 0.05
"#,
        eop = eop_file().display()
    );
    let path = dir.join("rig.toml");
    std::fs::write(&path, toml).expect("write");
    path
}

/// The benchmarks' campaign rig (the paper's noise, Bennett refraction, 300-frame
/// windows) for `hours` at 5 Hz, written into `dir`: the config path.
pub fn campaign(hours: usize, dir: &Path) -> PathBuf {
    let mut rig = Rig::zenith();
    rig.frames = hours * 18_000;
    rig.sigma_cross_arcsec = 15.0;
    rig.sigma_roll_arcsec = 100.0;
    rig.sigma_accel_ug = 100.0;
    let red = reducer(Refraction::Bennett {
        pressure_kpa: 101.0,
        temperature_c: 10.0,
    });
    let rec = record(&rig, &red);
    write(dir, &rig, &rec, "[window]\nframes = 300\n")
}

/// A fresh scratch directory under the target dir.
pub fn scratch(name: &str) -> PathBuf {
    // Beside the running test binary (target/<profile>/deps/..): each checkout and target
    // directory has its own, so two checkouts testing at once never share a scratch file.
    let base = std::env::current_exe()
        .ok()
        .and_then(|exe| exe.parent()?.parent().map(|d| d.join("scratch")))
        .unwrap_or_else(std::env::temp_dir)
        .join(name);
    let _ = std::fs::remove_dir_all(&base);
    std::fs::create_dir_all(&base).expect("mkdir");
    base
}

/// Runs the in-process solve (config → recordings → pipeline) and returns the outputs.
pub fn solve(config: &Path) -> Vec<serde_json::Value> {
    let cfg = pipeline::config::Config::load(config).expect("config");
    cfg.for_solve().expect("for solve");
    let reducer = pipeline::eop::reducer_from_config(&cfg).expect("reducer");
    run_pipeline(config, std::sync::Arc::new(reducer), |_, _| {})
}

/// The configuration's recordings through a pipeline over `reducer`; `at(k, pipeline)` is
/// called before the k-th tracker observation (from 0). The outputs, in order.
pub fn run_pipeline(
    config: &Path,
    reducer: std::sync::Arc<Reducer>,
    mut at: impl FnMut(usize, &mut pipeline::Pipeline),
) -> Vec<serde_json::Value> {
    use pipeline::config::Config;
    let cfg = Config::load(config).expect("config");
    let events = pipeline::recording::open_sources(&cfg, reducer.earth().leaps()).expect("open");
    let mut p = pipeline::Pipeline::new(reducer, pipeline::Settings::from_config(&cfg));
    let mut out = Vec::new();
    let mut k = 0;
    for e in events {
        let e = e.expect("read");
        if matches!(e.obs, protocols::Observation::Attitude(_)) {
            at(k, &mut p);
            k += 1;
        }
        p.handle_observation(e.source, e.receive_us, e.obs);
        while let Some(o) = p.poll_output() {
            out.push(serde_json::from_str(&o.to_json()).expect("json"));
        }
    }
    p.finish();
    while let Some(o) = p.poll_output() {
        out.push(serde_json::from_str(&o.to_json()).expect("json"));
    }
    out
}

/// The bundled finals2000A.all with every row after MJD `last` removed (MJD in columns
/// 8–15, the IERS ReadMe's layout): a table that ends when a test needs it to.
pub fn trimmed_finals(last: i64) -> String {
    let finals = std::fs::read_to_string(eop_file()).expect("finals");
    finals
        .lines()
        .filter(|l| {
            l.get(7..15)
                .and_then(|m| m.trim().parse::<f64>().ok())
                .is_some_and(|m| (m as i64) <= last)
        })
        .map(|l| format!("{l}\n"))
        .collect()
}

pub fn fixes(out: &[serde_json::Value]) -> Vec<&serde_json::Value> {
    out.iter().filter(|o| o["class"] == "FIX").collect()
}

/// Angular differences of a fix from the truth, arcsec: (north, east on the sphere,
/// azimuth).
pub fn errors_arcsec(fix: &serde_json::Value, rig: &Rig) -> [f64; 3] {
    let lat = fix["lat"].as_f64().expect("lat");
    let lon = fix["lon"].as_f64().expect("lon");
    let az = fix["azimuth"].as_f64().expect("azimuth");
    let mut daz = az - rig.azimuth_deg;
    daz -= 360.0 * (daz / 360.0).round();
    [
        (lat - rig.lat_deg) * 3600.0,
        (lon - rig.lon_deg) * 3600.0 * rig.lat_deg.to_radians().cos(),
        daz * 3600.0,
    ]
}

// ---------------------------------------------------------------------------------------
// Across a leap second (`solve_leap.rs`): the rig's instants are counted in SI seconds with
// fusion's leap-second table, so frames, tilt samples and time marks fall inside 23:59:60
// as a real rig's would; each clock then labels them as it can.

/// The leap-second table beside the EOP file (IERS `Leap_Second.dat`).
pub fn leap_table() -> fusion::time::LeapTable {
    let text = std::fs::read_to_string(eop_file().with_file_name("Leap_Second.dat"))
        .expect("Leap_Second.dat");
    fusion::time::LeapTable::parse(&text).expect("leap table")
}

/// How the tracker labels its frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Label {
    /// Native frame, UTC scale (POSIX µs): inside 23:59:60 the following second's value,
    /// with the leap flag (status bit 1, docs/protocols/serial.md) when `flag`, else without.
    NativeUtc { flag: bool },
    /// Native frame, TAI scale: µs since 1970 on TAI, i.e. POSIX + (TAI − UTC) of the UTC
    /// day (Linux's `CLOCK_TAI` = `CLOCK_REALTIME` + the TAI offset), continuous across the
    /// leap second.
    NativeTai,
    /// Native frame, GPS scale: the TAI count less 19 s (GPS = TAI − 19 s, IS-GPS-200).
    NativeGps,
    /// Sagitta frames in a stamped recording, placed by the host's receive time
    /// (`timestamps = "receive"`): the rig relies on its time source.
    SagittaReceived,
}

/// The host clock that stamps receive times (candump log, stamped recordings).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Host {
    /// Kept on UTC: the POSIX time of the instant; inside 23:59:60 the following second's
    /// value (`Utc::to_posix_micros`, the reading pipeline/src/clock.rs assumes).
    Utc,
    /// Free-running, unaware of leap seconds: `offset_s` ahead of UTC at the first frame,
    /// then one second per SI second.
    FreeRunning { offset_s: f64 },
}

/// The recordings of a rig across a leap second.
pub struct Across {
    /// The tracker's recording (raw capture or stamped text).
    pub tracker: Vec<u8>,
    pub candump: String,
    pub nmea: String,
    /// True UTC of every tracker frame.
    pub frame_utc: Vec<Utc>,
}

/// Simulates `rig` (noise-free and static: its noise, motion and fault fields are not used)
/// from `start`, `rig.frames` frames `rig.tracker_period_us` SI microseconds apart.
pub fn record_across(rig: &Rig, start: Utc, label: Label, host: Host, reducer: &Reducer) -> Across {
    let leaps = leap_table();
    let at = |dt_us: i64| {
        leaps
            .add_seconds(start, dt_us as f64 * 1e-6)
            .expect("add seconds")
    };
    let start_posix = start.to_posix_micros().0;
    let host_us = |u: Utc| -> i64 {
        match host {
            Host::Utc => u.to_posix_micros().0,
            Host::FreeRunning { offset_s } => {
                let dt = leaps.seconds_between(start, u).expect("seconds between");
                start_posix + ((offset_s + dt) * 1e6).round() as i64
            }
        }
    };
    let tilt = rig.tilt();
    let (c_s_e, site) = truth(rig);

    let mut tracker = Vec::new();
    if label == Label::SagittaReceived {
        tracker.extend_from_slice(b"# starfix-stamped v1 protocol=sagitta device=/dev/ttyUSB0\n");
    }
    let mut frame_utc = Vec::new();
    for k in 0..rig.frames {
        let u = at(k as i64 * rig.tracker_period_us);
        frame_utc.push(u);
        let c_s_i = fusion::starfield::tracker_report(reducer, u, &c_s_e, &site).expect("report");
        let q = UnitQuaternion::from_rotation_matrix(&c_s_i);
        let (posix, in_leap) = u.to_posix_micros();
        match label {
            Label::NativeUtc { .. } | Label::NativeTai | Label::NativeGps => {
                let time = match label {
                    Label::NativeUtc { flag } => protocols::DeviceTime {
                        scale: protocols::TimeScale::Utc,
                        micros: posix,
                        leap: flag && in_leap,
                    },
                    _ => {
                        let dat = leaps.tai_minus_utc(u.mjd).expect("TAI - UTC");
                        let tai = posix + (dat * 1e6).round() as i64;
                        let (scale, micros) = if label == Label::NativeGps {
                            (protocols::TimeScale::Gps, tai - 19_000_000)
                        } else {
                            (protocols::TimeScale::Tai, tai)
                        };
                        protocols::DeviceTime {
                            scale,
                            micros,
                            leap: false,
                        }
                    }
                };
                let s = protocols::native::Solution {
                    counter: k as u32,
                    time,
                    q: [q.w, q.i, q.j, q.k],
                    sigma_arcsec: None,
                    stars: 20,
                    valid: true,
                };
                protocols::native::encode_serial(&s, &mut tracker).expect("native");
            }
            Label::SagittaReceived => {
                let h = host_us(u);
                let sol = Solution {
                    counter: k as u32,
                    time_us: h as u64,
                    quaternion: [q.w, q.i, q.j, q.k].map(|c| c as f32),
                    stars_matched: 20,
                    ..Solution::default()
                };
                let mut frame = Vec::new();
                sagitta::encode(&sol, &mut frame);
                protocols::stamped::encode(h, &frame, &mut tracker).expect("stamped");
            }
        }
    }
    let end_us = rig.frames as i64 * rig.tracker_period_us;

    // Inclinometer: SSI2 (exact on its grid), received 1 ms after the sample.
    let mut candump = String::new();
    let a = tilt.specific_force();
    let m = Tilt::from_specific_force(&a)
        .expect("tilt")
        .to_slopes()
        .expect("slopes");
    let mut dt = -2 * rig.tilt_period_us;
    while dt <= end_us + 2 * rig.tilt_period_us {
        ssi2_candump(&mut candump, &m, host_us(at(dt)) + 1_000);
        dt += rig.tilt_period_us;
    }

    // Time: ZDA on every UTC second (23:59:60 included), received 50 ms after it.
    let mut nmea = String::from(NMEA_HEADER);
    let first = leaps.add_seconds(start, -1.0).expect("add seconds");
    let mut u = Utc {
        mjd: first.mjd,
        sod: first.sod.floor(),
    };
    let last = at(end_us + 1_000_000);
    while leaps.seconds_between(u, last).expect("seconds between") >= 0.0 {
        let c = u.to_calendar();
        let mark = TimeMark {
            year: c.year,
            month: c.month,
            day: c.day,
            second_of_day: u.sod,
            valid: true,
        };
        stamped_zda(&mut nmea, mark, host_us(u) + 50_000);
        u = leaps.add_seconds(u, 1.0).expect("add seconds");
    }
    Across {
        tracker,
        candump,
        nmea,
        frame_utc,
    }
}

/// Writes the recordings of [`record_across`] and a rig.toml into `dir`; `eop_extra` goes
/// into `[eop]` (e.g. a `leap_seconds` path), `extra` after `[mount]`.
pub fn write_across(
    dir: &Path,
    rig: &Rig,
    rec: &Across,
    label: Label,
    eop_extra: &str,
    extra: &str,
) -> PathBuf {
    let (file, tracker) = match label {
        Label::SagittaReceived => (
            "rec/tracker.stamped",
            "protocol = \"sagitta\"\nreplay = \"rec/tracker.stamped\"\ntimestamps = \"receive\"",
        ),
        _ => (
            "rec/tracker.bin",
            "protocol = \"native\"\nreplay = \"rec/tracker.bin\"",
        ),
    };
    write_rig(
        dir,
        rig,
        (file, &rec.tracker),
        tracker,
        &rec.candump,
        &rec.nmea,
        eop_extra,
        extra,
    )
}

// ---------------------------------------------------------------------------------------
// Several faces (`session_faces.rs`): the rig measured at several azimuths one after the
// other, the tracker silent while it turns.

/// Records `rig` once per azimuth in `azimuths_deg`, each face `rig.frames` frames long and
/// `turn_s` seconds after the previous one ends (no frames, tilt or time marks meanwhile),
/// and concatenates the recordings into one of each kind.
pub fn record_faces(rig: &Rig, azimuths_deg: &[f64], turn_s: f64, reducer: &Reducer) -> Recordings {
    let mut all = Recordings {
        sagitta: Vec::new(),
        candump: String::new(),
        nmea: String::from(NMEA_HEADER),
    };
    let mut face = rig.clone();
    for (i, az) in azimuths_deg.iter().enumerate() {
        face.azimuth_deg = *az;
        face.seed = rig.seed + i as u64;
        let r = record(&face, reducer);
        all.sagitta.extend_from_slice(&r.sagitta);
        all.candump.push_str(&r.candump);
        all.nmea
            .push_str(r.nmea.strip_prefix(NMEA_HEADER).unwrap_or(&r.nmea));
        face.start_us = face.end_us() + (turn_s * 1e6) as i64;
    }
    all
}

/// Angular error of an object's `lat`/`lon` from the rig's truth, arcsec (north, east).
pub fn position_error_arcsec(o: &serde_json::Value, rig: &Rig) -> [f64; 2] {
    let lat = o["lat"].as_f64().expect("lat");
    let lon = o["lon"].as_f64().expect("lon");
    [
        (lat - rig.lat_deg) * 3600.0,
        (lon - rig.lon_deg) * 3600.0 * rig.lat_deg.to_radians().cos(),
    ]
}

/// The in-process solve of `config` and the session its FIX objects make, as `starfix session`
/// rebuilds it from a fix log (every FIX through `WindowRecord::from_json`).
pub fn solve_session(config: &Path) -> (Vec<serde_json::Value>, Option<serde_json::Value>) {
    use pipeline::session::{SessionSettings, SessionState, WindowRecord};
    let out = solve(config);
    let cfg = pipeline::config::Config::load(config).expect("config");
    let mut s = SessionState::new(SessionSettings::from_config(&cfg));
    for o in &out {
        if let Some(w) = WindowRecord::from_json(o) {
            s.handle_fix(w);
        }
    }
    let session = s
        .current()
        .map(|x| serde_json::from_str(&x.to_json()).expect("json"));
    (out, session)
}
