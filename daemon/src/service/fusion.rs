//! The fusion task: the only owner of the pipeline state.

use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use ::fusion::correct::Reducer;
use protocols::Observation;
use serde_json::Value;
use tokio::sync::{broadcast, mpsc, watch};

use super::health::HealthBoard;
use crate::publish::Event;
use crate::sources::Input;
use crate::systemd::Notifier;

/// The sans-I/O pipeline as the service drives it: observations in, outputs polled.
pub trait Core: Send + 'static {
    /// One observation from source `source` received at `received_us` (POSIX µs; `None`
    /// when the input records no receive time, a raw serial capture).
    fn handle_observation(&mut self, source: usize, received_us: Option<i64>, obs: Observation);
    /// The next output, if any; call until `None` after every input.
    fn poll_output(&mut self) -> Option<Output>;
    /// No more input: close the open window (outputs follow from `poll_output`).
    fn finish(&mut self);
    /// The clock state of source `source`, for its `SOURCE` object.
    fn clock_state(&self, _source: usize) -> Option<Value> {
        None
    }
    /// Installs a reloaded IERS table for the windows that open from now on.
    fn replace_reducer(&mut self, _reducer: Arc<Reducer>) {}
    /// The last day the table in use covers (MJD), if there is one.
    fn eop_ends_mjd(&self) -> Option<i64> {
        None
    }
    /// Days left in the table at the latest frame, and that frame's UTC day (MJD).
    fn eop_days_left(&self) -> Option<(i64, i64)> {
        None
    }
    /// A request from a client (`?SESSION={"reset":true};`); outputs follow from
    /// `poll_output`.
    fn handle_control(&mut self, _c: Control) {}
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

/// What the pipeline yields.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// A FIX object and a one-line summary for `systemctl status`.
    Fix {
        /// The FIX object as one JSON line (CONTRACT fields first, in the pipeline's order).
        line: String,
        /// e.g. `fix 12: 52.1234567 N 13.1234567 E az 123.4567°`.
        summary: String,
    },
    /// Any other object as one JSON line (`WINDOW` for a discarded window, …).
    Other(String),
}

/// Everything the fusion task is wired to.
pub struct Wiring {
    /// The pipeline.
    pub core: Box<dyn Core>,
    /// From the sources.
    pub inputs: mpsc::Receiver<Input>,
    /// To network clients.
    pub events: broadcast::Sender<Event>,
    /// The latest FIX.
    pub latest: watch::Sender<Option<Event>>,
    /// The latest SESSION.
    pub latest_session: watch::Sender<Option<Event>>,
    /// Requests from clients.
    pub control: mpsc::Receiver<Control>,
    /// stdout, file log.
    pub sinks: Vec<mpsc::Sender<Event>>,
    /// Health board.
    pub health: Arc<HealthBoard>,
    /// Shutdown.
    pub shutdown: watch::Receiver<bool>,
    /// systemd.
    pub notifier: Notifier,
    /// How often watchers get `STATUS`.
    pub status_interval: Duration,
    /// Tables reloaded on SIGHUP (parsed elsewhere, installed here between windows).
    pub reloads: mpsc::Receiver<Arc<Reducer>>,
}

impl std::fmt::Debug for Wiring {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Wiring").finish_non_exhaustive()
    }
}

struct Fusion {
    core: Box<dyn Core>,
    events: broadcast::Sender<Event>,
    latest: watch::Sender<Option<Event>>,
    latest_session: watch::Sender<Option<Event>>,
    sinks: Vec<mpsc::Sender<Event>>,
    health: Arc<HealthBoard>,
    notifier: Notifier,
}

impl Fusion {
    fn publish(&self, e: Event, to_sinks: bool) {
        if to_sinks {
            for s in &self.sinks {
                if s.try_send(e.clone()).is_err() {
                    self.health
                        .counters
                        .sink_dropped
                        .fetch_add(1, Ordering::Relaxed);
                }
            }
        }
        // No receivers is not an error: nobody is watching.
        let _ = self.events.send(e);
    }

    fn drain(&mut self) {
        while let Some(out) = self.core.poll_output() {
            match out {
                Output::Fix { line, summary } => {
                    // Checked to be one JSON object on one line: never publish invalid JSON.
                    let Some(e) = Event::from_line("FIX", line) else {
                        tracing::error!(
                            "pipeline yielded a FIX that is not one JSON object; dropped"
                        );
                        continue;
                    };
                    self.latest.send_replace(Some(e.clone()));
                    self.publish(e, true);
                    match self.health.eop.notify_line() {
                        Some(eop) => self.notifier.status(&format!("{summary}; {eop}")),
                        None => self.notifier.status(&summary),
                    }
                    self.health.record_fix(summary);
                }
                Output::Other(line) => {
                    let class = if line.starts_with("{\"class\":\"WINDOW\"") {
                        "WINDOW"
                    } else if line.starts_with("{\"class\":\"SESSION\"") {
                        "SESSION"
                    } else {
                        "OTHER"
                    };
                    match Event::from_line(class, line) {
                        Some(e) => {
                            if class == "SESSION" {
                                self.latest_session.send_replace(Some(e.clone()));
                                self.health.record_session(Some(&e.line));
                            }
                            self.publish(e, true)
                        }
                        None => tracing::error!("pipeline yielded invalid JSON; dropped"),
                    }
                }
            }
        }
    }

    /// Days left in the table: into STATUS, and a journal warning (and `systemctl status`
    /// line) once a day while short.
    fn eop_tick(&mut self) {
        let Some(ends) = self.health.eop.ends_mjd() else {
            return;
        };
        let (days, today) = self.core.eop_days_left().unwrap_or_else(|| {
            // No frame yet: the host's day.
            let micros = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| i64::try_from(d.as_micros()).unwrap_or(i64::MAX));
            let today = pipeline::eop::posix_mjd(micros).floor() as i64;
            (ends - today, today)
        });
        if let Some(msg) = self.health.eop.update(days, today) {
            tracing::warn!("{msg}");
            self.notifier.status(&msg);
        }
    }

    fn handle(&mut self, input: Input) {
        match input {
            Input::Observation {
                source,
                received_us,
                obs,
            } => {
                self.core.handle_observation(source, received_us, obs);
                self.drain();
            }
            Input::State { source } => {
                let clock = self.core.clock_state(source);
                if let Some(h) = self.health.sources.get(source) {
                    self.publish(Event::new("SOURCE", &h.to_json(clock)), true);
                }
            }
        }
    }
}

/// Runs the fusion loop until shutdown; then drains, finishes and publishes the rest.
pub async fn run(w: Wiring) {
    let Wiring {
        core,
        mut inputs,
        events,
        latest,
        latest_session,
        mut control,
        sinks,
        health,
        mut shutdown,
        notifier,
        status_interval,
        mut reloads,
    } = w;
    let mut f = Fusion {
        core,
        events,
        latest,
        latest_session,
        sinks,
        health,
        notifier,
    };
    // Tick at 1 Hz, or faster if the watchdog needs it (ping at least twice per timeout).
    let period = f
        .notifier
        .watchdog()
        .map_or(Duration::from_secs(1), |w| {
            (w / 3).min(Duration::from_secs(1))
        })
        .max(Duration::from_millis(10));
    let mut tick = tokio::time::interval(period);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut last_status = Instant::now();
    let mut inputs_open = true;
    loop {
        tokio::select! {
            biased;
            _ = shutdown.changed() => break,
            msg = inputs.recv(), if inputs_open => match msg {
                Some(input) => f.handle(input),
                None => {
                    // Every source has ended (recordings played out): close the window.
                    inputs_open = false;
                    f.core.finish();
                    f.drain();
                }
            },
            Some(r) = reloads.recv() => {
                let ends = pipeline::eop::ends_mjd(r.earth().eop());
                f.core.replace_reducer(r);
                f.health.eop.reloaded(ends);
                tracing::info!(
                    "IERS table reloaded: it ends {}; windows opening from now on use it",
                    pipeline::eop::mjd_date(ends)
                );
                f.eop_tick();
            }
            Some(c) = control.recv() => {
                if c == Control::ResetSession {
                    f.latest_session.send_replace(None);
                    f.health.record_session(None);
                }
                f.core.handle_control(c);
                f.drain();
            }
            _ = tick.tick() => {
                f.notifier.ping();
                let now = Instant::now();
                f.health.tick(now);
                f.eop_tick();
                if now.duration_since(last_status) >= status_interval {
                    last_status = now;
                    f.publish(f.health.status(), false);
                }
            }
        }
    }
    // Shutdown: what the sources already queued is still published.
    while let Ok(input) = inputs.try_recv() {
        f.handle(input);
    }
    if inputs_open {
        f.core.finish();
        f.drain();
    }
}
