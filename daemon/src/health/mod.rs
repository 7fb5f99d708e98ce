//! Health of the sources and of the service, as the `SOURCE`, `DEVICES` and `STATUS` objects
//! report it.
//!
//! Each source task updates its own [`SourceHealth`] (a short critical section per read);
//! the fusion loop calls [`HealthBoard::tick`] once a second to turn frame counts into rates.
//! Publishers only read.

pub mod eop;

use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Instant, SystemTime};

use protocols::DecodeStats;
use serde_json::{json, Value};

use crate::clock::iso;
use crate::messages::{decode_counts, Event};

/// Where a source stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SourceState {
    /// Not opened yet, or being opened.
    Opening,
    /// Open and reading.
    Open,
    /// Lost (unplugged, read error, open failed): retrying with backoff.
    Down,
    /// A recording reached its end (the source is done, not failed).
    Finished,
}

impl SourceState {
    /// The name used in `SOURCE` objects.
    pub fn as_str(self) -> &'static str {
        match self {
            SourceState::Opening => "opening",
            SourceState::Open => "open",
            SourceState::Down => "down",
            SourceState::Finished => "finished",
        }
    }
}

/// What a source is, fixed at start.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SourceInfo {
    /// `[[source]] name`.
    pub name: String,
    /// `role`: tracker, inclinometer or time.
    pub role: String,
    /// `protocol` key.
    pub protocol: String,
    /// Transport: `serial`, `can` or `replay`.
    pub transport: &'static str,
    /// Device path, CAN interface or recording file.
    pub path: String,
}

/// Counts of CAN error frames by class (linux/can/error.h).
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct CanErrors {
    /// `CAN_ERR_BUSOFF`.
    pub bus_off: u64,
    /// `CAN_ERR_CRTL`: controller problems (error passive, overflow, …).
    pub controller: u64,
    /// `CAN_ERR_PROT`: protocol violations.
    pub protocol: u64,
    /// `CAN_ERR_RESTARTED`.
    pub restarted: u64,
    /// Every other class (lost arbitration, no ACK, transceiver, bus error, …).
    pub other: u64,
}

#[derive(Debug)]
struct Inner {
    state: SourceState,
    since: SystemTime,
    last_error: Option<String>,
    frames: u64,
    bytes: u64,
    dropped: u64,
    reconnects: u64,
    last_seen: Option<SystemTime>,
    decode: DecodeStats,
    can: Option<CanErrors>,
    timestamps: &'static str,
    fps: f64,
    mark: (Instant, u64),
}

/// One source's health, shared between its task (writer) and the publishers (readers).
#[derive(Debug)]
pub struct SourceHealth {
    /// What the source is.
    pub info: SourceInfo,
    inner: Mutex<Inner>,
}

impl SourceHealth {
    /// A source not yet opened.
    pub fn new(info: SourceInfo) -> Self {
        let can = (info.transport == "can").then(CanErrors::default);
        SourceHealth {
            info,
            inner: Mutex::new(Inner {
                state: SourceState::Opening,
                since: SystemTime::now(),
                last_error: None,
                frames: 0,
                bytes: 0,
                dropped: 0,
                reconnects: 0,
                last_seen: None,
                decode: DecodeStats::default(),
                can,
                timestamps: "host",
                fps: 0.0,
                mark: (Instant::now(), 0),
            }),
        }
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        // A poisoned lock only means a panic elsewhere while counting: the counts are still
        // usable, so carry on with them.
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Records a state change; returns whether the state changed. `error` is the reason for
    /// `Down`.
    pub fn set_state(&self, state: SourceState, error: Option<String>) -> bool {
        let mut g = self.lock();
        let changed = g.state != state;
        if changed {
            if state == SourceState::Open && g.state == SourceState::Down {
                g.reconnects += 1;
            }
            g.state = state;
            g.since = SystemTime::now();
        }
        if error.is_some() {
            g.last_error = error;
        }
        changed
    }

    /// The current state.
    pub fn state(&self) -> SourceState {
        self.lock().state
    }

    /// Records bytes read and the decoder's counters after a read that yielded `frames`
    /// observations at `now`.
    pub fn record_read(&self, bytes: usize, frames: usize, now: SystemTime, decode: &DecodeStats) {
        let mut g = self.lock();
        g.bytes += bytes as u64;
        g.frames += frames as u64;
        if frames > 0 {
            g.last_seen = Some(now);
        }
        g.decode = decode.clone();
    }

    /// Counts observations dropped because the fusion queue was full.
    pub fn record_dropped(&self, n: u64) {
        self.lock().dropped += n;
    }

    /// Records how receive times are taken: `kernel`, `host` or `recording`.
    pub fn set_timestamps(&self, kind: &'static str) {
        self.lock().timestamps = kind;
    }

    /// Counts CAN error frames.
    pub fn record_can_error(&self, f: impl FnOnce(&mut CanErrors)) {
        let mut g = self.lock();
        let c = g.can.get_or_insert_with(CanErrors::default);
        f(c);
    }

    /// Observations delivered so far.
    pub fn frames(&self) -> u64 {
        self.lock().frames
    }

    fn tick(&self, now: Instant) {
        let mut g = self.lock();
        let (t0, n0) = g.mark;
        let dt = now.duration_since(t0).as_secs_f64();
        if dt >= 0.5 {
            g.fps = (g.frames.saturating_sub(n0)) as f64 / dt;
            g.mark = (now, g.frames);
        }
    }

    /// The `SOURCE` object; `clock` is the pipeline's clock state for this source, if any.
    pub fn to_json(&self, clock: Option<Value>) -> Value {
        let g = self.lock();
        let decode = decode_counts(&g.decode);
        let mut o = json!({
            "class": "SOURCE",
            "name": self.info.name,
            "role": self.info.role,
            "protocol": self.info.protocol,
            "transport": self.info.transport,
            "path": self.info.path,
            "state": g.state.as_str(),
            "since": iso(g.since),
            "frames": g.frames,
            "fps": (g.fps * 10.0).round() / 10.0,
            "bytes": g.bytes,
            "errors": g.decode.errors(),
            "ignored": g.decode.ignored,
            "dropped": g.dropped,
            "reconnects": g.reconnects,
            "last_seen": g.last_seen.map(iso),
            "last_error": g.last_error,
            "timestamps": g.timestamps,
            "decode": decode,
        });
        if let Some(c) = g.can {
            o["can_errors"] = json!({
                "bus_off": c.bus_off, "controller": c.controller, "protocol": c.protocol,
                "restarted": c.restarted, "other": c.other,
            });
        }
        o["clock"] = clock.unwrap_or(Value::Null);
        o
    }
}

/// Service-wide counters.
#[derive(Debug, Default)]
pub struct Counters {
    /// Fixes published.
    pub fixes: AtomicU64,
    /// Clients connected now (TCP and Unix).
    pub clients: AtomicUsize,
    /// Clients accepted since start.
    pub clients_total: AtomicU64,
    /// Clients dropped because they did not read (their queue filled).
    pub clients_dropped: AtomicU64,
    /// Requests answered with ERROR.
    pub bad_requests: AtomicU64,
    /// Events a local sink (stdout, file log) could not take and dropped.
    pub sink_dropped: AtomicU64,
    /// Clients closed after `[publish] client_idle_s` without a request or a delivery.
    pub clients_idle: AtomicU64,
    /// Clients refused (answered with ERROR, then closed) at `[publish] max_clients`.
    pub clients_refused: AtomicU64,
}

/// Every source's health plus the service counters.
#[derive(Debug)]
pub struct HealthBoard {
    /// One per `[[source]]`, in configuration order (the source index).
    pub sources: Vec<Arc<SourceHealth>>,
    /// Service counters.
    pub counters: Counters,
    /// The IERS table (STATUS `eop`).
    pub eop: eop::EopBoard,
    started: Instant,
    last_fix: Mutex<Option<(SystemTime, String)>>,
    /// STATUS `session`: a summary of the latest SESSION (`null` before one, or after a reset).
    session: Mutex<Option<Value>>,
    /// The MQTT sink's state (`STATUS.mqtt`), when `[publish.mqtt]` is configured.
    mqtt: Mutex<Option<Value>>,
    /// STATUS `air`: the last FIX's `refraction` (when FIXes carry one) and its time.
    air: Mutex<Option<Value>>,
}

impl HealthBoard {
    /// A board for these sources.
    pub fn new(sources: Vec<SourceInfo>) -> Self {
        HealthBoard {
            sources: sources
                .into_iter()
                .map(|i| Arc::new(SourceHealth::new(i)))
                .collect(),
            counters: Counters::default(),
            eop: eop::EopBoard::default(),
            started: Instant::now(),
            last_fix: Mutex::new(None),
            session: Mutex::new(None),
            mqtt: Mutex::new(None),
            air: Mutex::new(None),
        }
    }

    /// Records the latest SESSION line (its summary goes into STATUS `session`), or clears it.
    pub fn record_session(&self, line: Option<&str>) {
        let summary = line
            .and_then(|l| serde_json::from_str::<Value>(l).ok())
            .map(|s| {
                json!({
                    "station": s["station"],
                    "seq": s["seq"],
                    "windows": s["windows"],
                    "faces": s["faces"].as_array().map_or(0, Vec::len),
                    "lat": s["lat"],
                    "lon": s["lon"],
                    "sigma_n_m": s["sigma_n_m"],
                    "sigma_e_m": s["sigma_e_m"],
                    "calibrated": !s["calibration"].is_null(),
                    "flags": s["flags"],
                })
            });
        *self.session.lock().unwrap_or_else(|p| p.into_inner()) = summary;
    }

    /// Updates frame rates; call about once a second.
    pub fn tick(&self, now: Instant) {
        for s in &self.sources {
            s.tick(now);
        }
    }

    /// Sources open now.
    pub fn active(&self) -> usize {
        self.sources
            .iter()
            .filter(|s| s.state() == SourceState::Open)
            .count()
    }

    /// Records a published fix with a one-line summary (for STATUS and sd-notify).
    pub fn record_fix(&self, summary: String) {
        self.counters.fixes.fetch_add(1, Ordering::Relaxed);
        *self.last_fix.lock().unwrap_or_else(|p| p.into_inner()) =
            Some((SystemTime::now(), summary));
    }

    /// Records the air a published FIX (its NDJSON `line`) was solved with, for STATUS
    /// `air`: only FIXes with a `refraction` object (a meteo source or `model = "erfa"`).
    pub fn record_air(&self, line: &str) {
        if !line.contains("\"refraction\":{") {
            return;
        }
        let Ok(fix) = serde_json::from_str::<Value>(line) else {
            return;
        };
        let mut air = fix["refraction"].clone();
        air["time"] = fix["time"].clone();
        air["flags"] = json!(fix["flags"]
            .as_array()
            .is_some_and(|f| f.iter().any(|x| x == "air-configured"))
            .then_some("air-configured")
            .into_iter()
            .collect::<Vec<_>>());
        *self.air.lock().unwrap_or_else(|p| p.into_inner()) = Some(air);
    }

    /// Records the MQTT sink's state, published as `STATUS.mqtt`.
    pub fn set_mqtt(&self, state: Value) {
        *self.mqtt.lock().unwrap_or_else(|p| p.into_inner()) = Some(state);
    }

    /// The `DEVICES` object.
    pub fn devices(&self) -> Event {
        crate::messages::devices(self.sources.iter().map(|s| s.to_json(None)).collect())
    }

    /// The `SOURCE` object of source `i`.
    pub fn source_event(&self, i: usize) -> Option<Event> {
        self.sources
            .get(i)
            .map(|s| Event::new("SOURCE", &s.to_json(None)))
    }

    /// The `STATUS` object.
    pub fn status(&self) -> Event {
        let c = &self.counters;
        let last = self
            .last_fix
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone();
        let mut o = json!({
            "class": "STATUS",
            "time": iso(SystemTime::now()),
            "uptime_s": self.started.elapsed().as_secs(),
            "sources_open": self.active(),
            "sources": self.sources.len(),
            "fixes": c.fixes.load(Ordering::Relaxed),
            "last_fix": last.as_ref().map(|(t, _)| iso(*t)),
            "last_fix_summary": last.map(|(_, s)| s),
            "clients": c.clients.load(Ordering::Relaxed),
            "clients_total": c.clients_total.load(Ordering::Relaxed),
            "clients_dropped": c.clients_dropped.load(Ordering::Relaxed),
            "bad_requests": c.bad_requests.load(Ordering::Relaxed),
            "sink_dropped": c.sink_dropped.load(Ordering::Relaxed),
            "clients_idle_closed": c.clients_idle.load(Ordering::Relaxed),
            "clients_refused": c.clients_refused.load(Ordering::Relaxed),
            "eop": self.eop.to_json(),
            "session": self.session.lock().unwrap_or_else(|p| p.into_inner()).clone(),
        });
        if let Some(m) = self.mqtt.lock().unwrap_or_else(|p| p.into_inner()).clone() {
            o["mqtt"] = m;
        }
        if let Some(a) = self.air.lock().unwrap_or_else(|p| p.into_inner()).clone() {
            o["air"] = a;
        }
        Event::new("STATUS", &o)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info() -> SourceInfo {
        SourceInfo {
            name: "tracker".into(),
            role: "tracker".into(),
            protocol: "sagitta".into(),
            transport: "serial",
            path: "/dev/ttyUSB0".into(),
        }
    }

    #[test]
    fn status_shows_the_last_fixs_air() {
        let b = HealthBoard::new(vec![info()]);
        b.record_air(r#"{"class":"FIX","time":"t0","flags":[]}"#);
        let status = || serde_json::from_str::<Value>(&b.status().line).unwrap();
        assert!(status()["air"].is_null());
        b.record_air(
            r#"{"class":"FIX","time":"t1","flags":["air-configured"],"refraction":{"model":"erfa","pressure_hpa":836.2,"temperature_c":9.0,"humidity_pct":47.5,"source":"ptu","samples":6,"sigma_arcsec":0.03}}"#,
        );
        let s = status();
        let a = &s["air"];
        assert_eq!(a["pressure_hpa"], 836.2);
        assert_eq!(a["source"], "ptu");
        assert_eq!(a["time"], "t1");
        assert_eq!(a["flags"][0], "air-configured");
    }

    #[test]
    fn reconnect_counted_only_on_down_to_open() {
        let h = SourceHealth::new(info());
        assert!(h.set_state(SourceState::Open, None));
        assert!(!h.set_state(SourceState::Open, None));
        h.set_state(SourceState::Down, Some("EIO".into()));
        h.set_state(SourceState::Open, None);
        let j = h.to_json(None);
        assert_eq!(j["reconnects"], 1);
        assert_eq!(j["state"], "open");
        assert_eq!(j["last_error"], "EIO");
        assert!(j.get("can_errors").is_none());
    }

    #[test]
    fn fps_is_frames_over_elapsed_time() {
        let h = SourceHealth::new(info());
        let t0 = h.lock().mark.0;
        h.record_read(10, 20, SystemTime::now(), &DecodeStats::default());
        h.tick(t0 + std::time::Duration::from_secs(2));
        assert_eq!(h.to_json(None)["fps"], 10.0);
    }

    #[test]
    fn source_counts_valid_but_not_for_us_apart_from_errors() {
        use protocols::Decoder;
        // A real receiver's output (gpsd's Furuno GT-88 log, three epochs): 6 ZDA/RMC and 3
        // GGA among 50 other well-formed sentences; then one sentence with a broken checksum
        // (the protocol-facts.md ZDA whose `*60` should be `*68`).
        let mut d = protocols::nmea::NmeaDecoder::new();
        let n = d
            .feed(include_bytes!(
                "../../../protocols/src/nmea/testdata/furuno-gt88.nmea"
            ))
            .len();
        d.feed(b"$GPZDA,201530.18,04,07,2002,01,00*60\r\n");
        let h = SourceHealth::new(info());
        h.record_read(0, n, SystemTime::now(), d.stats());
        let j = h.to_json(None);
        assert_eq!(j["frames"], 9);
        assert_eq!(j["ignored"], 50);
        assert_eq!(j["errors"], 1);
        assert_eq!(j["decode"]["bad_checksum"], 1);
        assert_eq!(j["decode"]["ignored"], 50);
        assert_eq!(
            j["decode"]["unknown"], 50,
            "the deprecated name stays a release"
        );
    }
}
