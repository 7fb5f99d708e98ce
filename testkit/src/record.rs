//! The recordings of a static rig — Sagitta raw serial capture, J1939 SSI2 candump log, NMEA
//! ZDA stamped serial recording — and the rig.toml that reads them.

use std::path::{Path, PathBuf};

use fusion::correct::Reducer;
use fusion::rotation;
use fusion::sky::Refraction;
use fusion::solver;
use fusion::tilt::Tilt;
use fusion::units::ARCSEC;
use fusion::Utc;
use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use protocols::sagitta::{self, Solution};
use protocols::TimeMark;
use rand::rngs::StdRng;
use rand::SeedableRng;
use sim::random::normal;

use crate::eop::{eop_file, reducer};
use crate::rig::{truth, Rig};
use crate::wire::{nmea_header, sod, ssi2_candump, stamped_zda};

/// The three recordings' bytes.
pub struct Recordings {
    /// Sagitta raw serial capture.
    pub sagitta: Vec<u8>,
    /// J1939 SSI2 `candump -l` log.
    pub candump: String,
    /// NMEA ZDA stamped serial recording.
    pub nmea: String,
}

/// Simulates the rig.
pub fn record(rig: &Rig, reducer: &Reducer) -> Recordings {
    record_with(rig, reducer, |_| None)
}

/// Simulates the rig, the tracker seeing at POSIX µs `t` the refraction `refraction_at(t)`
/// (the air changing over the recording; `None`: `reducer`'s own).
pub fn record_with(
    rig: &Rig,
    reducer: &Reducer,
    refraction_at: impl Fn(i64) -> Option<Refraction>,
) -> Recordings {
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
                + rig.azimuth_rate_arcsec_s * ARCSEC * dt
                + rig.azimuth_wobble_arcsec * ARCSEC * (std::f64::consts::PI * dt).sin();
            solver::forward(lat, lon, &tilt, az, &rig.true_mount())
        } else {
            c_s_e
        };
        let aired;
        let red = match refraction_at(t_us) {
            Some(r) => {
                aired = reducer.with_refraction(r).expect("refraction");
                &aired
            }
            None => reducer,
        };
        let mut c_s_i: Rotation3<f64> =
            fusion::starfield::tracker_report(red, t, &c_s_e, &site).expect("report");
        if rig.sigma_cross_arcsec > 0.0 || rig.sigma_roll_arcsec > 0.0 {
            // Paper eq. (1): Ĉ = C (I + [δθ×]), per sensor axis, drawn as the simulator does.
            let d = Vector3::new(
                normal(&mut rng, rig.sigma_cross_arcsec * ARCSEC),
                normal(&mut rng, rig.sigma_cross_arcsec * ARCSEC),
                normal(&mut rng, rig.sigma_roll_arcsec * ARCSEC),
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
                a[i] += normal(&mut rng, rig.sigma_accel_ug);
            }
        }
        let mut m = Tilt::from_specific_force(&a)
            .expect("tilt")
            .to_slopes()
            .expect("slopes");
        m.first += rig.tilt_offset_arcsec[0] * ARCSEC;
        m.second += rig.tilt_offset_arcsec[1] * ARCSEC;
        // Received 1 ms after the sample (the latency byte).
        ssi2_candump(&mut can, &m, t_us + 1_000);
        t_us += rig.tilt_period_us;
    }

    // Time: NMEA ZDA at 1 Hz, stamped, received 50 ms after the second it labels.
    let mut nmea = nmea_header();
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
pub(crate) fn write_rig(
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

/// Records `rig` once per azimuth in `azimuths_deg`, each face `rig.frames` frames long and
/// `turn_s` seconds after the previous one ends (no frames, tilt or time marks meanwhile),
/// and concatenates the recordings into one of each kind.
pub fn record_faces(rig: &Rig, azimuths_deg: &[f64], turn_s: f64, reducer: &Reducer) -> Recordings {
    let header = nmea_header();
    let mut all = Recordings {
        sagitta: Vec::new(),
        candump: String::new(),
        nmea: header.clone(),
    };
    let mut face = rig.clone();
    for (i, az) in azimuths_deg.iter().enumerate() {
        face.azimuth_deg = *az;
        face.seed = rig.seed + i as u64;
        let r = record(&face, reducer);
        all.sagitta.extend_from_slice(&r.sagitta);
        all.candump.push_str(&r.candump);
        all.nmea
            .push_str(r.nmea.strip_prefix(header.as_str()).unwrap_or(&r.nmea));
        face.start_us = face.end_us() + (turn_s * 1e6) as i64;
    }
    all
}
