//! What the tasks hand each other: every published object as an [`Event`] (the fusion task
//! to the publishers), the non-FIX objects of the gpsd-style stream (`VERSION`, `DEVICES`,
//! `SOURCE`, `STATUS`, `WATCH`, `POLL` and `ERROR`), and clients' requests to the fusion task
//! ([`Control`]).
//!
//! Every object is built with `serde_json`, so what goes on the wire is always valid JSON:
//! a non-finite number becomes `null` and strings are escaped. One object per line; the
//! newline is added by the writer.

use std::sync::Arc;
use std::time::SystemTime;

use protocols::DecodeStats;
use serde_json::{json, Map, Value};

/// Protocol version of the request/response language (gpsd's `proto_major/minor`).
pub const PROTO_MAJOR: u32 = 1;
/// Minor protocol version: bumped when objects gain fields.
pub const PROTO_MINOR: u32 = 0;

/// One published object, serialised once and shared by every publisher.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// The object's `class` (`FIX`, `SOURCE`, `STATUS`, …).
    pub class: &'static str,
    /// The object as one line of JSON, without the trailing newline.
    pub line: Arc<str>,
}

impl Event {
    /// Serialises `value` (whose `class` is `class`) into an event.
    pub fn new(class: &'static str, value: &Value) -> Self {
        // Serialising a `Value` cannot fail: its map keys are strings.
        let line = serde_json::to_string(value).unwrap_or_else(|_| String::from("{}"));
        Event {
            class,
            line: Arc::from(line),
        }
    }

    /// An event from an already serialised line (the pipeline's FIX), checked to be one
    /// JSON object on one line; `None` otherwise (never publish invalid JSON).
    pub fn from_line(class: &'static str, line: String) -> Option<Self> {
        if line.contains('\n') {
            return None;
        }
        match serde_json::from_str::<Value>(&line) {
            Ok(Value::Object(_)) => Some(Event {
                class,
                line: Arc::from(line),
            }),
            _ => None,
        }
    }
}

/// The `VERSION` object sent to every client on connect: `release` is the crate version,
/// `rev` the build's source revision (as gpsd's).
pub fn version() -> Event {
    Event::new(
        "VERSION",
        &json!({
            "class": "VERSION",
            "release": env!("CARGO_PKG_VERSION"),
            "rev": crate::REV,
            "proto_major": PROTO_MAJOR,
            "proto_minor": PROTO_MINOR,
        }),
    )
}

/// A decoder's counters as JSON members (`SOURCE`'s `decode`, `starfix decode`'s `SUMMARY`),
/// plus `unknown`, the deprecated name of `ignored` (what both carried before 0.2; kept a
/// release so scripts reading it do not break, per the stream conventions: only add fields).
pub fn decode_counts(s: &DecodeStats) -> Map<String, Value> {
    let mut m: Map<String, Value> = s
        .counts()
        .iter()
        .map(|(k, v)| (k.to_string(), Value::from(*v)))
        .collect();
    m.insert("unknown".into(), s.ignored.into());
    m
}

/// Requests from clients to the fusion task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Control {
    /// Start a new session (a new station).
    ResetSession,
}

/// Capacity of the client → fusion control channel (requests are rare; a full queue
/// refuses the request rather than blocking the client).
pub const CONTROL_CAPACITY: usize = 16;

/// An `ERROR` object for a bad request.
pub fn error(message: &str) -> Event {
    Event::new("ERROR", &json!({"class": "ERROR", "message": message}))
}

/// The `WATCH` object that answers `?WATCH`: the client's watch policy.
pub fn watch(enable: bool) -> Event {
    Event::new(
        "WATCH",
        &json!({"class": "WATCH", "enable": enable, "json": true}),
    )
}

/// The `DEVICES` object: every source's `SOURCE` object.
pub fn devices(sources: Vec<Value>) -> Event {
    Event::new("DEVICES", &json!({"class": "DEVICES", "devices": sources}))
}

/// The `POLL` object answering `?POLL;`: the time, the number of sources open, and the
/// latest FIX (`null` before the first).
pub fn poll(now: SystemTime, active: usize, latest: Option<&Event>) -> Event {
    let fix = latest
        .and_then(|e| serde_json::from_str::<Value>(&e.line).ok())
        .unwrap_or(Value::Null);
    Event::new(
        "POLL",
        &json!({"class": "POLL", "time": crate::clock::iso(now), "active": active, "fix": fix}),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn non_finite_numbers_stay_valid_json() {
        let e = Event::new("X", &json!({"class": "X", "v": f64::NAN}));
        let v: Value = serde_json::from_str(&e.line).expect("valid JSON");
        assert!(v["v"].is_null());
    }

    #[test]
    fn from_line_rejects_what_is_not_one_object() {
        assert!(Event::from_line("FIX", "{\"class\":\"FIX\"}".into()).is_some());
        assert!(Event::from_line("FIX", "{\"a\":1}\n{\"b\":2}".into()).is_none());
        assert!(Event::from_line("FIX", "{\"a\":".into()).is_none());
        assert!(Event::from_line("FIX", "[1]".into()).is_none());
    }

    #[test]
    fn error_escapes_the_message() {
        let e = error("bad \"request\"\n\u{0}");
        let v: Value = serde_json::from_str(&e.line).expect("valid JSON");
        assert_eq!(v["message"], "bad \"request\"\n\u{0}");
        assert!(!e.line.contains('\n'));
    }
}
