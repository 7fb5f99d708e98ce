//! The IERS table changing under a running pipeline (`Pipeline::replace_reducer`, what a
//! SIGHUP reload does): a window is solved with the table in effect when it opened, windows
//! opened after a reload use the new one; a table about to end flags fixes `eop-expiring`, a
//! table that has ended yields a WINDOW saying so instead of a fix.

use std::sync::Arc;

use fusion::correct::Reducer;
use fusion::sky::Refraction;
use starfix_testkit::{
    fixes, record, reducer, reducer_from, run_pipeline, scratch, trimmed_finals, write, Rig,
};

/// MJD of a POSIX time (µs), whole days: 1970-01-01 is MJD 40587.
fn mjd_of(us: i64) -> i64 {
    40_587 + us.div_euclid(86_400_000_000)
}

/// The bundled table ending with the row of MJD `last`.
fn trimmed(last: i64) -> Arc<Reducer> {
    let r = reducer_from(&trimmed_finals(last), Refraction::None);
    assert_eq!(
        r.earth().eop().range().1,
        last,
        "the trimmed table's last row"
    );
    Arc::new(r)
}

/// The rig's recordings (100-frame windows, no refraction) through a pipeline starting on
/// `first`; `at` as [`run_pipeline`].
fn run(
    name: &str,
    rig: &Rig,
    first: Arc<Reducer>,
    at: impl FnMut(usize, &mut pipeline::Pipeline),
) -> Vec<serde_json::Value> {
    let rec = record(rig, &reducer(Refraction::None));
    let dir = scratch(name);
    let path = write(
        &dir,
        rig,
        &rec,
        "[window]\nframes = 100\n[refraction]\nmodel = \"none\"\n",
    );
    run_pipeline(&path, first, at)
}

/// 300 frames at 5 Hz: three windows of 100 frames (20 s each).
fn rig() -> Rig {
    Rig::zenith()
}

#[test]
fn a_window_spanning_a_reload_is_solved_with_the_table_it_opened_with() {
    let rig = rig();
    let day = mjd_of(rig.start_us);
    // Reload, before tracker frame 150 (the middle of window 2), a table that ended a week
    // before the data: the windows opened after it cannot be solved.
    let ended = trimmed(day - 7);
    let out = run(
        "reload-span",
        &rig,
        Arc::new(reducer(Refraction::None)),
        |k, p| {
            if k == 150 {
                p.replace_reducer(ended.clone());
            }
        },
    );
    let classes: Vec<&str> = out.iter().filter_map(|o| o["class"].as_str()).collect();
    // Window 1 closed before the reload, window 2 spans it: both fixes from the table they
    // opened with; window 3 opened after it: refused, naming the table's last day.
    assert_eq!(classes, ["FIX", "FIX", "WINDOW"], "{out:#?}");
    assert_eq!(out[2]["reason"], "eop-expired", "{:#}", out[2]);
    let ends = pipeline::eop::mjd_date(day - 8);
    let detail = out[2]["detail"].as_str().expect("detail");
    assert!(
        detail.contains(&ends) && detail.contains("reload"),
        "{detail}"
    );
    // The control: the same reload before frame 50 (inside window 1) spares only window 1.
    let out = run(
        "reload-early",
        &rig,
        Arc::new(reducer(Refraction::None)),
        |k, p| {
            if k == 50 {
                p.replace_reducer(ended.clone());
            }
        },
    );
    let classes: Vec<&str> = out.iter().filter_map(|o| o["class"].as_str()).collect();
    assert_eq!(classes, ["FIX", "WINDOW", "WINDOW"], "{out:#?}");
}

#[test]
fn a_table_ending_in_ten_days_flags_every_fix_expiring() {
    let rig = rig();
    let day = mjd_of(rig.start_us);
    // Last row at 0h of day + 11: the last full day is day + 10, 10 days left (< 30).
    let out = run("expiring", &rig, trimmed(day + 11), |_, _| {});
    let fx = fixes(&out);
    assert_eq!(fx.len(), 3, "{out:#?}");
    for f in &fx {
        let flags = f["flags"].as_array().expect("flags");
        assert!(flags.iter().any(|x| x == "eop-expiring"), "{f:#}");
    }
    // The whole bundled table (to 2027) is no reason to warn in 2024.
    let out = run(
        "not-expiring",
        &rig,
        Arc::new(reducer(Refraction::None)),
        |_, _| {},
    );
    for f in fixes(&out) {
        let flags = f["flags"].as_array().expect("flags");
        assert!(!flags.iter().any(|x| x == "eop-expiring"), "{f:#}");
    }
}

#[test]
fn a_reload_reaches_the_days_left() {
    let rig = rig();
    let day = mjd_of(rig.start_us);
    let mut seen = Vec::new();
    run(
        "days-left",
        &rig,
        Arc::new(reducer(Refraction::None)),
        |k, p| {
            if k == 150 {
                seen.push(p.eop_days_left());
                p.replace_reducer(trimmed(day + 11));
                seen.push(p.eop_days_left());
            }
        },
    );
    // Before: to the bundled table's last full day, 2027-12-02 (MJD 61741); after: 10.
    assert_eq!(seen, [Some(61_741 - day), Some(10)]);
}
