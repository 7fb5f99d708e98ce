//! STATUS `eop`: the IERS table in use, how long it lasts, the last reload's outcome, and the
//! journal warnings as it runs out.
//!
//! `days_left` counts from the UTC day of the latest tracker frame (the data's own time, so a
//! recording replayed years later is judged by its dates), or from the host clock before the
//! first frame. `ends` is the last UTC day the table covers in full
//! ([`pipeline::eop::ends_mjd`]; predictions count).

use std::sync::Mutex;
use std::time::SystemTime;

use serde_json::{json, Value};

use crate::clock::iso;

#[derive(Debug, Default)]
struct State {
    file: String,
    warn_days: f64,
    /// Last day covered, MJD; `None` before a table is known.
    ends_mjd: Option<i64>,
    loaded: Option<SystemTime>,
    error: Option<String>,
    days_left: Option<i64>,
    /// The UTC day (MJD) of the last expiry warning in the journal.
    warned_day: Option<i64>,
    reloads: u64,
    reloads_refused: u64,
}

/// The `eop` member of STATUS, shared by the fusion task (days left), the signal loop
/// (reloads) and the clients (STATUS).
#[derive(Debug, Default)]
pub struct EopBoard {
    state: Mutex<State>,
}

/// What to tell the operator for `days_left` under `warn_days`, if anything.
fn advice(s: &State) -> Option<String> {
    let ends = pipeline::eop::mjd_date(s.ends_mjd?);
    let d = s.days_left?;
    let todo = format!(
        "install a newer finals2000A.all (IERS Bulletin A) as {} and run `systemctl reload starfixd`",
        s.file
    );
    if d < 0 {
        Some(format!(
            "the IERS table ended {ends}: no fixes until then; {todo}"
        ))
    } else if (d as f64) < s.warn_days {
        Some(format!("the IERS table ends {ends}, {d} days left: {todo}"))
    } else {
        None
    }
}

impl EopBoard {
    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The table read at start from `file`, covering up to `ends_mjd`.
    pub fn start(&self, file: String, warn_days: f64, ends_mjd: Option<i64>) {
        let mut s = self.lock();
        s.file = file;
        s.warn_days = warn_days;
        s.ends_mjd = ends_mjd;
        s.loaded = Some(SystemTime::now());
    }

    /// A reload installed a table covering up to `ends_mjd`.
    pub fn reloaded(&self, ends_mjd: i64) {
        let mut s = self.lock();
        s.ends_mjd = Some(ends_mjd);
        s.loaded = Some(SystemTime::now());
        s.error = None;
        s.reloads += 1;
        // A new end date: warn afresh on the next tick if still short.
        s.warned_day = None;
    }

    /// A reload was refused: the table in use stays.
    pub fn refused(&self, why: String) {
        let mut s = self.lock();
        s.error = Some(why);
        s.reloads_refused += 1;
    }

    /// Days left now (`today_mjd`: the UTC day they count from). Returns the journal warning
    /// when one is due: the first time on each UTC day that the table is short or over.
    pub fn update(&self, days_left: i64, today_mjd: i64) -> Option<String> {
        let mut s = self.lock();
        s.days_left = Some(days_left);
        let msg = advice(&s)?;
        if s.warned_day == Some(today_mjd) {
            return None;
        }
        s.warned_day = Some(today_mjd);
        Some(msg)
    }

    /// The last day covered, MJD.
    pub fn ends_mjd(&self) -> Option<i64> {
        self.lock().ends_mjd
    }

    /// For `systemctl status`: `EOP to 2027-12-02, 412 days left`.
    pub fn notify_line(&self) -> Option<String> {
        let s = self.lock();
        let ends = pipeline::eop::mjd_date(s.ends_mjd?);
        Some(match s.days_left {
            Some(d) if d < 0 => format!("EOP ENDED {ends}: reload a newer file"),
            Some(d) => format!("EOP to {ends}, {d} days left"),
            None => format!("EOP to {ends}"),
        })
    }

    /// STATUS `eop`; `null` where the service has no table (no `[eop]`).
    pub fn to_json(&self) -> Value {
        let s = self.lock();
        let Some(ends) = s.ends_mjd else {
            return Value::Null;
        };
        json!({
            "file": s.file,
            "ends": pipeline::eop::mjd_date(ends),
            "days_left": s.days_left,
            "loaded": s.loaded.map(iso),
            "error": s.error,
            "warn_days": s.warn_days,
            "expiring": s.days_left.is_some_and(|d| (d as f64) < s.warn_days),
            "advice": advice(&s),
            "reloads": s.reloads,
            "reloads_refused": s.reloads_refused,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn warns_once_a_day_below_the_threshold_and_says_what_to_do() {
        let b = EopBoard::default();
        // MJD 61741 = 2027-12-02 (pipeline::eop's test).
        b.start(
            "/var/lib/starfix/finals2000A.all".into(),
            30.0,
            Some(61_741),
        );
        assert_eq!(
            b.update(31, 61_710),
            None,
            "31 days left is not short of 30"
        );
        let w = b.update(10, 61_731).expect("10 days left warns");
        assert!(
            w.contains("2027-12-02") && w.contains("10 days left"),
            "{w}"
        );
        assert_eq!(b.update(10, 61_731), None, "once a day");
        assert!(b.update(9, 61_732).is_some(), "again the next day");
        assert_eq!(b.to_json()["expiring"], true);
        assert!(b.update(-1, 61_742).unwrap().contains("ended"));
        b.refused("x line 3: MJD: not a number".into());
        let j = b.to_json();
        assert_eq!(j["error"], "x line 3: MJD: not a number");
        assert_eq!(j["ends"], "2027-12-02");
        b.reloaded(61_800);
        assert_eq!(b.to_json()["error"], Value::Null);
    }
}
