//! Windows: a rig turning in azimuth is discarded as motion, never published; windows by
//! duration; the partial window at the end of a recording is published only when it meets
//! the minimum, and flagged.

#[path = "support/mod.rs"]
mod support;

use fusion::correct::Refraction;
use support::*;

fn run(name: &str, rig: &Rig, window: &str) -> Vec<serde_json::Value> {
    let red = reducer(Refraction::None);
    let rec = record(rig, &red);
    let dir = scratch(name);
    let cfg = write(
        &dir,
        rig,
        &rec,
        &format!("{window}\n[refraction]\nmodel = \"none\"\n"),
    );
    solve(&cfg)
}

#[test]
fn turning_rig_is_discarded_as_motion() {
    let mut rig = Rig::zenith();
    rig.frames = 100;
    // 1″/s over a 19.8 s window: ~20″ of azimuth (about the boresight at the zenith), far
    // beyond the noise-free residuals and the 0.5″ floor; a static fix would be ~10″ off.
    rig.azimuth_rate_arcsec_s = 1.0;
    let out = run("motion", &rig, "[window]\nframes = 100\n");
    assert!(fixes(&out).is_empty(), "{out:#?}");
    assert_eq!(out.len(), 1);
    assert_eq!(out[0]["class"], "WINDOW");
    assert_eq!(out[0]["reason"], "motion", "{:#}", out[0]);
    // The same rig standing still gives a fix.
    rig.azimuth_rate_arcsec_s = 0.0;
    let out = run("still", &rig, "[window]\nframes = 100\n");
    assert_eq!(fixes(&out).len(), 1, "{out:#?}");
}

#[test]
fn wobbling_rig_is_discarded_as_motion() {
    let mut rig = Rig::zenith();
    rig.frames = 100;
    // ±0.3° in azimuth with a 2 s period: no trend over 10 periods, but a roll scatter of
    // 1080″/√2 ≈ 764″, 7.6× the configured σb = 100″ (limit 3×).
    rig.azimuth_wobble_arcsec = 1080.0;
    let out = run("wobble", &rig, "[window]\nframes = 100\n");
    assert!(fixes(&out).is_empty(), "{out:#?}");
    assert_eq!(out[0]["reason"], "motion", "{:#}", out[0]);
    let detail = out[0]["detail"].as_str().expect("detail");
    assert!(detail.contains("tracker roll"), "{detail}");
}

#[test]
fn windows_by_duration() {
    let mut rig = Rig::zenith();
    rig.frames = 250; // 50 s at 5 Hz
    let out = run(
        "seconds",
        &rig,
        "[window]\nseconds = 20.0\nmin_frames = 60\n",
    );
    let f = fixes(&out);
    // Frames at 0.0 … 49.8 s: [0, 20) and [20, 40) are full (100 frames each); the last
    // 50 frames are a partial window below the minimum of 60: discarded, flagged.
    assert_eq!(f.len(), 2, "{out:#?}");
    assert_eq!(f[0]["frames"], 100);
    assert_eq!(f[1]["frames"], 100);
    let last = out.last().expect("outputs");
    assert_eq!(last["class"], "WINDOW");
    assert_eq!(last["reason"], "too-few-frames");
    assert_eq!(last["flags"][0], "partial");
    assert_eq!(last["frames"], 50);
    for fix in f {
        assert!(errors_arcsec(fix, &rig).iter().all(|e| e.abs() <= 0.05));
    }
}

#[test]
fn partial_window_meeting_the_minimum_is_published_flagged() {
    let mut rig = Rig::zenith();
    rig.frames = 160;
    let out = run("partial", &rig, "[window]\nframes = 100\nmin_frames = 50\n");
    let f = fixes(&out);
    assert_eq!(f.len(), 2, "{out:#?}");
    let flags = |f: &serde_json::Value| f["flags"].as_array().cloned().unwrap_or_default();
    assert!(!flags(f[0]).contains(&"partial".into()), "{:#}", f[0]);
    assert_eq!(f[1]["frames"], 60);
    assert!(flags(f[1]).contains(&"partial".into()), "{:#}", f[1]);
    assert!(errors_arcsec(f[1], &rig).iter().all(|e| e.abs() <= 0.05));
}
