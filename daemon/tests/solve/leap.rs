//! End to end across the leap second at the end of 2016-12-31 (IERS Bulletin C 52;
//! `Leap_Second.dat`: TAI − UTC 36 → 37 s at MJD 57754): the real `starfix solve` on
//! recordings whose frames, tilt samples and ZDA marks fall before, inside and after
//! 23:59:60 (frames inside 23:59:60 are not shifted by a second).
//!
//! Tolerance 0.05″ (noise-free). A one-second error in a frame's time turns the
//! Earth by ωe · 1 s = 15″ × 1.0027378 = 15.041″ (ERA rate, IERS Conventions 2010
//! eq. 5.15), i.e. 15.041″ × cos 35° = 12.32″ of arc east at the rig's latitude: 250× the
//! tolerance, and beyond the Karcher gate's 10″ floor (`fusion::karcher::Gate`), so a frame
//! one second off is either rejected or, in a window of such frames, moves the fix.

use crate::support::*;
use fusion::sky::Refraction;
use fusion::Utc;
use serde_json::Value;

const BENNETT: Refraction = Refraction::Bennett {
    pressure_kpa: 101.0,
    temperature_c: 10.0,
};

/// 2016-12-31: MJD 57753 (2016-12-31 is 17 166 days after 1970-01-01, MJD 40587).
const MJD_DEC31: i64 = 57_753;

/// ωe · 1 s in arcsec: 15″ of ERA per second of UT1 × 1.00273781191135448 (eq. 5.15).
const EARTH_TURN_1S_ARCSEC: f64 = 15.0 * 1.002_737_811_911_354_5;

const TOL_ARCSEC: f64 = 0.05;

/// `sod` seconds into 2016-12-31 (86 400.x is inside the leap second).
fn dec31(sod: f64) -> Utc {
    Utc {
        mjd: MJD_DEC31,
        sod,
    }
}

/// A static rig at 35°N 50°E, tracker at the zenith, 5 Hz tracker, 20 Hz SSI2.
fn rig(frames: usize) -> Rig {
    Rig {
        frames,
        ..Rig::zenith()
    }
}

/// A fix as the tests print it: time, errors (north, east, azimuth; arcsec), rejected.
type Row = (String, [f64; 3], u64);

/// Records and solves; returns the outputs and the fixes' rows.
fn run(
    name: &str,
    rig: &Rig,
    start: Utc,
    label: Label,
    host: Host,
    window: &str,
) -> (Vec<Value>, Vec<Row>) {
    let red = reducer(BENNETT);
    let rec = record_across(rig, start, label, host, &red);
    let dir = scratch(name);
    let cfg = write_across(&dir, rig, &rec, label, "", window);
    let out = solve_binary(&cfg, &["--quiet"]);
    for w in out.iter().filter(|o| o["class"] == "WINDOW") {
        eprintln!("  discarded {} {}: {}", w["time"], w["reason"], w["detail"]);
    }
    let summary = fixes(&out)
        .iter()
        .map(|f| {
            (
                f["time"].as_str().expect("time").to_string(),
                errors_arcsec(f, rig),
                f["rejected"].as_u64().expect("rejected"),
            )
        })
        .collect();
    (out, summary)
}

fn worst(e: &[f64; 3]) -> f64 {
    e.iter().fold(0.0f64, |m, v| m.max(v.abs()))
}

fn print(what: &str, s: &[Row]) {
    eprintln!("{what}:");
    for (t, e, r) in s {
        eprintln!(
            "  {t}  N {:+.4}\"  E {:+.4}\"  az {:+.4}\"  rejected {r}",
            e[0], e[1], e[2]
        );
    }
}

/// Four minute-long windows (300 frames at 5 Hz = 59.8 s of frames); the third starts at
/// 23:59:30.5 so its centre, 29.9 SI seconds later, is 23:59:60.4 — it holds the leap
/// second's 5 frames and ends at 00:00:29.3 (59.8 SI s, one of them 23:59:60).
const MINUTE_START_SOD: f64 = 86_250.5; // 23:57:30.5
const MINUTE_WINDOW: &str = "[window]\nframes = 300\n";

/// Records and solves the four minute windows of a 1200-frame rig from 23:57:30.5 (see
/// [`MINUTE_START_SOD`]), printing the fixes under `what`; returns the rig and the outputs.
fn minute_windows(name: &str, label: Label, host: Host, what: &str) -> (Rig, Vec<Value>) {
    let rig = rig(1200);
    let start = dec31(MINUTE_START_SOD);
    let (out, s) = run(name, &rig, start, label, host, MINUTE_WINDOW);
    print(what, &s);
    (rig, out)
}

/// The minute windows' expected (time, start, end): frame k at start + 0.2 k SI seconds.
const MINUTE_TIMES: [(&str, &str, &str); 4] = [
    (
        "2016-12-31T23:58:00.400000Z",
        "2016-12-31T23:57:30.500000Z",
        "2016-12-31T23:58:30.300000Z",
    ),
    (
        "2016-12-31T23:59:00.400000Z",
        "2016-12-31T23:58:30.500000Z",
        "2016-12-31T23:59:30.300000Z",
    ),
    (
        "2016-12-31T23:59:60.400000Z",
        "2016-12-31T23:59:30.500000Z",
        "2017-01-01T00:00:29.300000Z",
    ),
    (
        "2017-01-01T00:00:59.400000Z",
        "2017-01-01T00:00:29.500000Z",
        "2017-01-01T00:01:29.300000Z",
    ),
];

/// Every window published, within 0.05″, at its time; `rejected`: the frames expected to
/// be gated per window (`None`: not checked, only that frames + rejected = 300).
fn check_minute_windows(out: &[Value], rig: &Rig, rejected: Option<[u64; 4]>) {
    let f = fixes(out);
    assert_eq!(f.len(), 4, "{out:#?}");
    for (k, (fix, (time, start, end))) in f.iter().zip(MINUTE_TIMES).enumerate() {
        let e = errors_arcsec(fix, rig);
        assert!(worst(&e) <= TOL_ARCSEC, "{e:?} in {fix:#}");
        assert_eq!(fix["time"], time, "{fix:#}");
        assert_eq!(fix["start"], start, "{fix:#}");
        assert_eq!(fix["end"], end, "{fix:#}");
        let used = fix["frames"].as_u64().expect("frames");
        let gated = fix["rejected"].as_u64().expect("rejected");
        assert_eq!(used + gated, 300, "{fix:#}");
        if let Some(r) = rejected {
            assert_eq!(gated, r[k], "{fix:#}");
        }
        // Tilt over the frames' 59.8 s widened by half a frame interval (0.1 s) at each
        // end: 60.0 s of SSI2 samples every 50 ms, 1200 ± 1 by phase (as solve_static.rs).
        let samples = fix["samples"].as_u64().expect("samples");
        assert!((1199..=1201).contains(&samples), "{samples} in {fix:#}");
    }
}

/// The native tracker flags its frames inside 23:59:60 (UTC scale, status bit 1): every
/// window is within 0.05″, the one centred in the leap second says 23:59:60.4. The same
/// recording with the flag left off puts those 5 frames one second late — 12.3″ away, the
/// gate rejects exactly them — and a frame (so a window of such frames) reduced one second
/// late is 12.3″ off in longitude through the reducer the pipeline uses: the tolerance
/// would catch it.
#[test]
fn native_utc_leap_flag_minute_windows() {
    let (rig, out) = minute_windows(
        "leap_utc_min",
        Label::NativeUtc { flag: true },
        Host::Utc,
        "native UTC, leap flag, minute windows",
    );
    check_minute_windows(&out, &rig, Some([0; 4]));

    // Without the flag: the leap second's 5 frames read as 00:00:00.x, one second late.
    let (rig, out) = minute_windows(
        "leap_utc_noflag",
        Label::NativeUtc { flag: false },
        Host::Utc,
        "native UTC, no leap flag",
    );
    check_minute_windows(&out, &rig, Some([0, 0, 5, 0]));
    assert_eq!(fixes(&out)[2]["rejected_by"]["outlier"], 5);

    // What one second does to a fix: the leap second's middle frame (23:59:60.4) as the
    // tracker reported it, reduced at 00:00:00.4 and solved.
    let red = reducer(BENNETT);
    let (c_s_e, site) = truth(&rig);
    let t = dec31(86_400.4);
    let c_s_i = fusion::starfield::tracker_report(&red, t, &c_s_e, &site).expect("report");
    let solved = |u: Utc| {
        let c = red.reduce(u, &c_s_i, Some(&site)).expect("reduce");
        fusion::solver::solve(&c, &rig.tilt(), &rig.mount()).expect("solve")
    };
    let right = solved(t);
    let late = solved(Utc {
        mjd: MJD_DEC31 + 1,
        sod: 0.4,
    });
    let east = |s: &fusion::solver::Solution| {
        (s.lon - site.lon_rad).to_degrees() * 3600.0 * rig.lat_deg.to_radians().cos()
    };
    let (e_right, e_late) = (east(&right), east(&late));
    eprintln!("one frame: east error {e_right:+.4}\" at its time, {e_late:+.4}\" one second late");
    assert!(e_right.abs() <= TOL_ARCSEC, "{e_right}");
    // Later time → Earth turned further east → the attitude maps to a longitude further west.
    // 1 %: all else that changes in 1 s (annual aberration, 20.5″ × 2π / 1 yr) is < 1e-5″.
    let expected = -EARTH_TURN_1S_ARCSEC * rig.lat_deg.to_radians().cos();
    assert!(
        (e_late - expected).abs() <= 0.01 * expected.abs(),
        "{e_late} vs {expected}"
    );
    assert!(e_late.abs() > 100.0 * TOL_ARCSEC);
}

/// One-second windows (5 frames) from 23:59:50 to 00:00:09.8: 21 windows, the 11th made
/// only of the leap second's frames (23:59:60.0–60.8, centre 23:59:60.4). Every one must be
/// within 0.05″ and the times must run 23:59:50.4, …, 23:59:59.4, 23:59:60.4, 00:00:00.4, …
#[test]
fn native_utc_leap_flag_one_second_windows() {
    let rig = rig(105);
    let label = Label::NativeUtc { flag: true };
    let window = "[window]\nframes = 5\n";
    let (out, s) = run(
        "leap_utc_1s",
        &rig,
        dec31(86_390.0),
        label,
        Host::Utc,
        window,
    );
    print("native UTC, leap flag, 1-s windows", &s);
    assert_eq!(s.len(), 21, "{out:#?}");
    for (k, (time, e, rejected)) in s.iter().enumerate() {
        let expected = if k <= 10 {
            format!("2016-12-31T23:59:{:02}.400000Z", 50 + k)
        } else {
            format!("2017-01-01T00:00:{:02}.400000Z", k - 11)
        };
        assert_eq!(time, &expected);
        assert!(worst(e) <= TOL_ARCSEC, "{time}: {e:?}");
        assert_eq!(*rejected, 0, "{time}");
    }
}

/// The same four minute windows from a native tracker that stamps TAI (continuous: no
/// 23:59:60 to name). The pipeline converts to UTC with the leap-second table.
#[test]
fn native_tai_minute_windows() {
    let (rig, out) = minute_windows(
        "leap_tai_min",
        Label::NativeTai,
        Host::Utc,
        "native TAI, minute windows",
    );
    check_minute_windows(&out, &rig, Some([0; 4]));
}

/// A rig that relies on its NMEA ZDA source: Sagitta frames placed by the host's receive
/// time (`timestamps = "receive"`), the host kept on UTC. ZDA sends 23:59:60. The host's
/// POSIX stamps cannot name 23:59:60 (they read 00:00:00.x there; pipeline/src/clock.rs
/// documents it), so the leap second's 5 frames are placed one second late and the gate
/// rejects them: every fix is still within 0.05″ and the window centred in the leap second
/// says 23:59:60.4 (its first and last frames are outside the leap second).
#[test]
fn zda_rig_host_on_utc_minute_windows() {
    let (rig, out) = minute_windows(
        "leap_zda_utc",
        Label::SagittaReceived,
        Host::Utc,
        "ZDA rig, host on UTC, minute windows",
    );
    check_minute_windows(&out, &rig, Some([0, 0, 5, 0]));
    for fix in fixes(&out) {
        assert_eq!(fix["clock"]["basis"], "receive-measured", "{fix:#}");
    }
}

/// A rig that relies on its NMEA ZDA source with a host clock that runs free, 2.5 s behind
/// UTC (no NTP: the reason to have a time source). Its receive stamps are continuous, so the
/// ZDA marks measure UTC − host = +2.5 s up to the host's own reading of midnight; read as
/// POSIX, that reading skips the leap second the table knows of, so from then on the marks
/// say +1.5 s. Without the time source every fix would be 2.5 s × 12.32″/s = 30.8″ off.
#[test]
fn zda_rig_free_running_host_minute_windows() {
    let (rig, out) = minute_windows(
        "leap_zda_free",
        Label::SagittaReceived,
        Host::FreeRunning { offset_s: -2.5 },
        "ZDA rig, free-running host, minute windows",
    );
    // A model that follows the step may gate the few frames between the step and the marks
    // that reveal it, so rejections are not checked.
    check_minute_windows(&out, &rig, None);
}

/// What makes the free-running host fail, on the clock model alone: the ZDA marks of that
/// rig (UTC − host read as POSIX: +2.5 s, then +1.5 s from the host's own midnight on) are
/// taken up to the step and, after it, every one is refused as an outlier (> `outlier_s`
/// = 0.5 s) against a fit that only accepted marks can move — for as long as the marks
/// keep coming. A model that follows a sustained step takes the later marks again.
#[test]
fn host_fit_follows_a_sustained_step() {
    use pipeline::clock::{Clock, SourceClock};
    use pipeline::config::{ClockConfig, Timestamps};
    let leaps = leap_table();
    let src = SourceClock {
        timestamps: Timestamps::Device,
        latency_s: 0.0,
        mark_sigma_s: 0.02,
        mark_latency_s: 0.0,
        pps: None,
    };
    let mut clock = Clock::new(leaps.clone(), ClockConfig::default(), 0.5, vec![src]);
    // Marks on every UTC second from 23:59:00 for 120 s; the host lags 2.5 s and runs free.
    let start = dec31(86_340.0);
    let start_posix = start.to_posix_micros().0;
    let mut last = None;
    for k in 0..120 {
        let u = leaps.add_seconds(start, f64::from(k)).expect("add seconds");
        let host = start_posix + i64::from(k) * 1_000_000 - 2_500_000;
        let c = u.to_calendar();
        let mark = protocols::TimeMark {
            year: c.year,
            month: c.month,
            day: c.day,
            second_of_day: u.sod,
            valid: true,
        };
        last = clock.handle_mark(0, Some(host), &mark).expect("mark");
    }
    // The host reads its midnight (POSIX 1483228800) at k = 62.5 (60 s of the minute plus
    // its 2.5 s lag), i.e. at 00:00:01.5 UTC; the last mark, k = 119, is 56 marks later.
    eprintln!("marks taken/refused: {:?}", clock.mark_counts());
    let offset = last.expect("the last mark (56 s after the step) is taken");
    assert!((offset - 1.5).abs() < 1e-6, "{offset}");
}

/// As [`native_tai_minute_windows`] with GPS time (the same conversion path, 19 s apart).
#[test]
fn native_gps_minute_windows() {
    let (rig, out) = minute_windows(
        "leap_gps_min",
        Label::NativeGps,
        Host::Utc,
        "native GPS, minute windows",
    );
    check_minute_windows(&out, &rig, Some([0; 4]));
}
