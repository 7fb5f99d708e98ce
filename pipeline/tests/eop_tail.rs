//! `starfix solve` reads the IERS file from a year before its first event
//! (`pipeline::eop::load_from`): the fixes are those of the whole file, a file whose lines
//! cannot be sought is read whole, and a window before the rows read is solved with the
//! whole file (`covers`, `WindowJob::with_reducer`: what the solver thread does).

use std::sync::Arc;

use pipeline::config::Config;
use pipeline::eop::{covers, load_from, MARGIN_DAYS};
use starfix_testkit::{eop_file, fixes, record, reducer, run_pipeline, scratch, solve, write, Rig};

/// MJD of a POSIX time (µs), whole days: 1970-01-01 is MJD 40587.
fn mjd_of(us: i64) -> i64 {
    40_587 + us.div_euclid(86_400_000_000)
}

/// 300 frames at 5 Hz in 100-frame windows, no refraction: the config path.
fn rig_config(name: &str, eop_text: Option<&str>) -> std::path::PathBuf {
    let rig = Rig::zenith();
    let rec = record(&rig, &reducer(fusion::sky::Refraction::None));
    let dir = scratch(name);
    let path = write(
        &dir,
        &rig,
        &rec,
        "[window]\nframes = 100\n[refraction]\nmodel = \"none\"\n",
    );
    if let Some(text) = eop_text {
        let finals = dir.join("finals2000A.all");
        std::fs::write(&finals, text).expect("write finals");
        let toml = std::fs::read_to_string(&path).expect("read");
        let eop = format!("file = {:?}", eop_file().display().to_string());
        let toml = toml.replace(&eop, &format!("file = {:?}", finals.display().to_string()));
        std::fs::write(&path, toml).expect("write");
    }
    path
}

/// `load_from` for the configuration at `path` and the first event's day `first`.
fn loaded(
    path: &std::path::Path,
    first: Option<i64>,
) -> (Arc<fusion::correct::Reducer>, Option<i64>) {
    let cfg = Config::load(path).expect("config");
    let eop = cfg.need_eop().expect("[eop]");
    let leaps = pipeline::eop::load_leaps(eop).expect("leaps");
    let (r, from) = load_from(leaps, eop, &cfg.refraction, first).expect("load");
    (Arc::new(r), from)
}

#[test]
fn the_rows_from_a_year_before_the_first_event_give_the_whole_files_fixes() {
    let day = mjd_of(Rig::zenith().start_us);
    let path = rig_config("eop-tail", None);
    let whole = solve(&path);
    assert_eq!(fixes(&whole).len(), 3, "{whole:#?}");

    let (tail, from) = loaded(&path, Some(day));
    assert_eq!(from, Some(day - MARGIN_DAYS));
    assert_eq!(tail.earth().eop().range().0, day - MARGIN_DAYS);
    assert!(covers(from, day));
    assert_eq!(run_pipeline(&path, tail, |_, _| {}), whole);

    // Without a first day, the whole file (from its first row, 1973-01-02).
    let (all, from) = loaded(&path, None);
    assert_eq!((from, all.earth().eop().range().0), (None, 41_684));
}

#[test]
fn a_file_whose_lines_differ_in_length_is_read_whole() {
    let day = mjd_of(Rig::zenith().start_us);
    // The bundled file with its tenth line's trailing blanks removed: the row at the offset
    // of the first day is no longer that day's.
    let finals = std::fs::read_to_string(eop_file()).expect("finals");
    let text: String = finals
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i == 9 {
                format!("{}\n", l.trim_end())
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    assert_ne!(text.len(), finals.len(), "the tenth line ends in blanks");
    let path = rig_config("eop-uneven", Some(&text));
    let (r, from) = loaded(&path, Some(day));
    assert_eq!((from, r.earth().eop().range().0), (None, 41_684));
    assert_eq!(run_pipeline(&path, r, |_, _| {}), solve(&path));
}

/// The recordings through a pipeline over `first`, every window taken out as a job (as the
/// solver thread does), checked against `from` with `covers`, and solved with `whole` in
/// place of its reducer when one is given.
fn by_jobs(
    path: &std::path::Path,
    first: Arc<fusion::correct::Reducer>,
    from: Option<i64>,
    whole: Option<&Arc<fusion::correct::Reducer>>,
) -> Vec<serde_json::Value> {
    let cfg = Config::load(path).expect("config");
    let events = pipeline::recording::open_sources(&cfg, first.earth().leaps()).expect("open");
    let mut p = pipeline::Pipeline::new(first, pipeline::Settings::from_config(&cfg));
    let mut out = Vec::new();
    let step = |p: &mut pipeline::Pipeline, out: &mut Vec<serde_json::Value>| {
        while let Some(mut job) = p.take_job() {
            let first = job.first_day().expect("frames");
            if let Some(w) = whole.filter(|_| !covers(from, first)) {
                job = job.with_reducer(Arc::clone(w));
            }
            p.complete(job.solve());
        }
        while let Some(o) = p.poll_output() {
            out.push(serde_json::from_str(&o.to_json()).expect("json"));
        }
    };
    for e in events {
        let e = e.expect("read");
        p.handle_observation(e.source, e.receive_us, e.obs);
        step(&mut p, &mut out);
    }
    p.finish();
    step(&mut p, &mut out);
    out
}

/// The solver thread's rule: a job whose frames start before `covers` allows is solved with
/// the whole file. Here the rows read start ten days after the data (a first event a year
/// and ten days later, as out-of-order files could give): solved with them, every window
/// fails; given the whole file, the outputs are the whole file's.
#[test]
fn a_window_before_the_rows_read_is_solved_with_the_whole_file() {
    let day = mjd_of(Rig::zenith().start_us);
    let path = rig_config("eop-before", None);
    let (late, from) = loaded(&path, Some(day + MARGIN_DAYS + 10));
    assert_eq!(from, Some(day + 10));
    assert!(!covers(from, day));
    let failed = by_jobs(&path, Arc::clone(&late), from, None);
    assert_eq!(failed.len(), 3, "{failed:#?}");
    for o in &failed {
        assert_eq!(o["reason"], "solve-failed", "{o:#}");
        let detail = o["detail"].as_str().unwrap_or_default();
        assert!(detail.contains("outside the EOP table"), "{o:#}");
    }
    let (all, _) = loaded(&path, None);
    assert_eq!(by_jobs(&path, late, from, Some(&all)), solve(&path));
}
