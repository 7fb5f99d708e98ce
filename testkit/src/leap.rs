//! Across a leap second (`daemon/tests/solve/leap.rs`): the rig's instants are counted in SI
//! seconds with fusion's leap-second table, so frames, tilt samples and time marks fall
//! inside 23:59:60 as a real rig's would; each clock then labels them as it can.

use std::path::{Path, PathBuf};

use fusion::correct::Reducer;
use fusion::tilt::Tilt;
use fusion::Utc;
use nalgebra::UnitQuaternion;
use protocols::sagitta::{self, Solution};
use protocols::TimeMark;

use crate::eop::leap_table;
use crate::record::write_rig;
use crate::rig::{truth, Rig};
use crate::wire::{nmea_header, ssi2_candump, stamped_header, stamped_zda};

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
    /// J1939 SSI2 `candump -l` log.
    pub candump: String,
    /// NMEA ZDA stamped serial recording.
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
        tracker.extend_from_slice(stamped_header("sagitta", "/dev/ttyUSB0").as_bytes());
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
    let mut nmea = nmea_header();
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
