//! Windows: a rig turning in azimuth is discarded as motion, never published; windows by
//! duration; the partial window at the end of a recording is published only when it meets
//! the minimum, and flagged.

use fusion::sky::Refraction;
use starfix_testkit::{errors_arcsec, fixes, record, reducer, scratch, solve, write, Rig};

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

/// The pipeline `config` describes, and its recordings' events in time order.
fn open(
    config: &std::path::Path,
) -> (
    pipeline::Pipeline,
    impl Iterator<Item = pipeline::recording::Event>,
) {
    let cfg = pipeline::config::Config::load(config).expect("config");
    let reducer = pipeline::eop::reducer_from_config(&cfg).expect("reducer");
    let events = pipeline::recording::open_sources(&cfg, reducer.earth().leaps()).expect("open");
    let p = pipeline::Pipeline::new(reducer, pipeline::Settings::from_config(&cfg));
    (p, events.map(|e| e.expect("read")))
}

/// The job API as a worker uses it: ready windows taken out, solved elsewhere and handed
/// back, here two at a time in reverse order; the outputs are the pipeline's own inline ones.
fn solve_by_jobs(config: &std::path::Path) -> Vec<String> {
    fn sendable<T: Send>(_: &T) {}
    let (mut p, events) = open(config);
    let mut taken = Vec::new();
    let mut out = Vec::new();
    let hand_back = |p: &mut pipeline::Pipeline, taken: &mut Vec<pipeline::WindowJob>| {
        let done: Vec<_> = taken.drain(..).map(pipeline::WindowJob::solve).collect();
        for d in done.into_iter().rev() {
            p.complete(d);
        }
    };
    for e in events {
        p.handle_observation(e.source, e.receive_us, e.obs);
        while let Some(j) = p.take_job() {
            sendable(&j);
            taken.push(j);
        }
        if taken.len() >= 2 {
            hand_back(&mut p, &mut taken);
        }
        // Nothing comes out while a taken window is out, however many are ready.
        if p.jobs_out() > 0 {
            assert!(p.poll_output().is_none());
        }
        while let Some(o) = p.poll_output() {
            out.push(o.to_json());
        }
    }
    p.finish();
    while let Some(j) = p.take_job() {
        taken.push(j);
    }
    hand_back(&mut p, &mut taken);
    while let Some(o) = p.poll_output() {
        out.push(o.to_json());
    }
    out
}

/// A recording of five 100-frame windows and a 30-frame partial one, discarded (below the
/// default minimum of half a window): 5 FIX, then a WINDOW, so both numberings are checked.
/// Its configuration.
fn five_and_a_partial(name: &str) -> std::path::PathBuf {
    let mut rig = Rig::zenith();
    rig.frames = 530;
    let red = reducer(Refraction::None);
    let rec = record(&rig, &red);
    let dir = scratch(name);
    write(
        &dir,
        &rig,
        &rec,
        "[window]\nframes = 100\n[refraction]\nmodel = \"none\"\n",
    )
}

#[test]
fn windows_solved_as_jobs_out_of_order_give_the_inline_outputs() {
    let cfg = five_and_a_partial("jobs");
    let inline: Vec<String> = solve(&cfg).iter().map(|v| v.to_string()).collect();
    let jobs: Vec<String> = solve_by_jobs(&cfg)
        .iter()
        .map(|s| {
            serde_json::from_str::<serde_json::Value>(s)
                .expect("json")
                .to_string()
        })
        .collect();
    assert_eq!(inline.len(), 6, "{inline:#?}");
    assert!(inline.iter().any(|o| o.contains("\"WINDOW\"")));
    assert_eq!(jobs, inline);
}

/// The outputs and counters of a recording fed through `feed`.
fn fed(
    config: &std::path::Path,
    feed: impl Fn(&mut pipeline::Pipeline, pipeline::recording::Event),
) -> (Vec<String>, pipeline::Counters) {
    let (mut p, events) = open(config);
    let mut out = Vec::new();
    for e in events {
        feed(&mut p, e);
        while let Some(o) = p.poll_output() {
            out.push(o.to_json());
        }
    }
    p.finish();
    while let Some(o) = p.poll_output() {
        out.push(o.to_json());
    }
    (out, p.counters().clone())
}

/// What `starfix solve`'s reading thread does: each observation made ready
/// (`Settings::input`: an inclinometer's trigonometry) before the pipeline takes it. The
/// outputs and counters are those of `handle_observation`, also for inputs made by settings
/// in which the inclinometer is another role (the pipeline makes them again), and with tilt
/// samples the pipeline cannot use (a slope of 90°, counted as ignored either way).
#[test]
fn inputs_made_ahead_give_the_observations_outputs() {
    use protocols::Observation;
    let cfg = five_and_a_partial("inputs");
    let config = pipeline::config::Config::load(&cfg).expect("config");
    let settings = pipeline::Settings::from_config(&config);
    let mut other = settings.clone();
    let tilt_source = other
        .sources
        .iter()
        .position(|s| s.role == pipeline::config::Role::Inclinometer)
        .expect("an inclinometer");
    other.sources[tilt_source].role = pipeline::config::Role::Time;
    // Every 50th tilt sample at a slope no tilt below 90° has.
    let spoil = |e: &mut pipeline::recording::Event, n: &std::cell::Cell<u32>| {
        if let Observation::Tilt(t) = &mut e.obs {
            n.set(n.get() + 1);
            if n.get().is_multiple_of(50) {
                t.angles_deg[0] = 90.0;
            }
        }
    };
    let (n1, n2, n3) = Default::default();
    let observed = fed(&cfg, |p, mut e| {
        spoil(&mut e, &n1);
        p.handle_observation(e.source, e.receive_us, e.obs)
    });
    let ahead = fed(&cfg, |p, mut e| {
        spoil(&mut e, &n2);
        p.handle_input(e.source, e.receive_us, settings.input(e.source, e.obs))
    });
    let by_other = fed(&cfg, |p, mut e| {
        spoil(&mut e, &n3);
        p.handle_input(e.source, e.receive_us, other.input(e.source, e.obs))
    });
    assert_eq!(observed.0.len(), 6, "{:#?}", observed.0);
    assert!(observed.1.ignored[tilt_source] > 0, "{:?}", observed.1);
    assert_eq!(ahead, observed);
    assert_eq!(by_other, observed);
}
