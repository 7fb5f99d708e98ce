//! The fusion task: the only owner of the pipeline state.
//!
//! Window solves do not run here: a closed window is taken from the core as a job
//! ([`Core::take_job`]) and solved on a dedicated thread, and its result handed back in
//! order ([`Core::complete`]). The task, on the runtime's one thread with the sources, keeps
//! taking observations while a window solves, so a slow solve never stalls a device read.

use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use ::fusion::correct::Reducer;
use pipeline::{WindowDone, WindowJob};
use tokio::sync::{broadcast, mpsc, watch};

use super::core::{Core, Output};
use crate::health::HealthBoard;
use crate::messages::{Control, Event};
use crate::sources::Input;
use crate::systemd::Notifier;

/// How a window job is solved on the solver thread: [`WindowJob::solve`], or a stand-in in
/// tests (a slow solve).
pub type Solver = Arc<dyn Fn(WindowJob) -> WindowDone + Send + Sync>;

/// Window jobs sent to the solver thread and not yet back, at most: a window closes every
/// few seconds or more, so the limit is reached only by a solver that cannot keep up.
const JOBS_IN_FLIGHT: usize = 8;

/// The default [`Solver`].
pub fn solver() -> Solver {
    Arc::new(WindowJob::solve)
}

/// Everything the fusion task is wired to.
pub struct Wiring {
    /// The pipeline.
    pub core: Core,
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
    /// How the solver thread solves a window ([`solver`]).
    pub solver: Solver,
    /// Every source plays a recording: while `JOBS_IN_FLIGHT` (8) windows are out solving, the
    /// inputs wait (a recording can wait; a live device would drop). At `pace = "fast"`
    /// closed windows would otherwise pile up in the core, each with its frames and tilt.
    pub recordings_only: bool,
}

impl std::fmt::Debug for Wiring {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Wiring").finish_non_exhaustive()
    }
}

struct Fusion {
    core: Core,
    /// To the solver thread.
    jobs: Option<std::sync::mpsc::SyncSender<WindowJob>>,
    /// Jobs sent and not yet back (at most [`JOBS_IN_FLIGHT`]).
    in_flight: usize,
    /// How a window is solved (here, if the thread is gone).
    solver: Solver,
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

    /// Hands the windows the core has closed to the solver thread (solved here if it is
    /// gone, which only a panic in a solve does).
    fn send_jobs(&mut self) {
        // Beyond the limit, closed windows wait in the core (the channels stay bounded and
        // this task never blocks on the solver).
        while self.in_flight < JOBS_IN_FLIGHT || self.jobs.is_none() {
            let Some(job) = self.core.take_job() else {
                break;
            };
            let back = match &self.jobs {
                Some(tx) => match tx.try_send(job) {
                    Ok(()) => {
                        self.in_flight += 1;
                        None
                    }
                    Err(
                        std::sync::mpsc::TrySendError::Full(j)
                        | std::sync::mpsc::TrySendError::Disconnected(j),
                    ) => Some(j),
                },
                None => Some(job),
            };
            if let Some(job) = back {
                if self.jobs.take().is_some() {
                    tracing::error!("the solver thread is gone; solving on the I/O thread");
                }
                self.core.complete((self.solver)(job));
            }
        }
    }

    fn drain(&mut self) {
        self.send_jobs();
        while let Some(out) = self.core.poll_output() {
            match out {
                Output::Fix { line, summary } => {
                    self.health.record_air(&line);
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
            let micros = crate::clock::posix_us(std::time::SystemTime::now()).max(0);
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
            Input::Pps { source, host_us } => self.core.handle_pps(source, host_us),
            Input::State { source } => {
                if let Some(h) = self.health.sources.get(source) {
                    let clock = self.core.clock_state();
                    self.publish(Event::new("SOURCE", &h.to_json(Some(clock))), true);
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
        solver,
        recordings_only,
    } = w;
    // The solver thread: jobs in, results out to this task in the order taken. Both queues
    // hold JOBS_IN_FLIGHT, the most ever sent and not yet back, so neither side waits.
    let (job_tx, job_rx) = std::sync::mpsc::sync_channel::<WindowJob>(JOBS_IN_FLIGHT);
    let (done_tx, mut done_rx) = mpsc::channel::<WindowDone>(JOBS_IN_FLIGHT);
    let on_worker = Arc::clone(&solver);
    let worker = std::thread::Builder::new()
        .name("solve".into())
        .spawn(move || {
            for job in job_rx {
                if done_tx.blocking_send(on_worker(job)).is_err() {
                    return;
                }
            }
        });
    let jobs = match worker {
        Ok(_) => Some(job_tx),
        Err(e) => {
            tracing::error!("cannot start the solver thread ({e}); solving on the I/O thread");
            None
        }
    };
    let mut f = Fusion {
        core,
        jobs,
        in_flight: 0,
        solver,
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
            // Before the inputs: a fast replay keeps them always ready.
            Some(done) = done_rx.recv() => {
                f.in_flight = f.in_flight.saturating_sub(1);
                f.core.complete(done);
                f.drain();
            }
            msg = inputs.recv(), if inputs_open
                && !(recordings_only && f.in_flight >= JOBS_IN_FLIGHT) => match msg {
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
    // The windows still solving, and those just closed, are published before the end.
    while f.in_flight > 0 {
        let Some(done) = done_rx.recv().await else {
            break;
        };
        f.in_flight -= 1;
        f.core.complete(done);
        f.drain();
    }
    // Any left (the solver thread gone) are solved here.
    f.jobs = None;
    f.drain();
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::service::demo;
    use ::sim::writers::Wire;
    use ::sim::{Generator, StarSky};
    use pipeline::decoders::SourceDecoder;
    use serde_json::Value;

    /// The demo rig's first `secs` seconds as decoded observations (source, receive time).
    fn observations(secs: i64) -> (pipeline::config::Config, Vec<Input>) {
        // 2026-01-01T00:00:00Z: inside the bundled EOP file.
        let start = 1_767_225_600_000_000;
        let sc = demo::scenario(start).expect("scenario");
        let sky = StarSky::from_text(&sc, demo::FINALS, Some(demo::LEAP)).expect("sky");
        let generator = Generator::new(&sc, &sky).expect("generator");
        let cfg = demo::config(&sc, &generator.source_keys(), demo::ADDR).expect("config");
        let mut decoders: Vec<SourceDecoder> = cfg
            .sources
            .iter()
            .map(|s| SourceDecoder::new(&s.protocol, &s.protocol_keys).expect("decoder"))
            .collect();
        let mut out = Vec::new();
        for e in generator {
            let e = e.expect("event");
            if e.time_us >= start + secs * 1_000_000 {
                break;
            }
            let d = &mut decoders[e.sensor];
            let obs = match e.wire {
                Wire::Bytes(b) => d.feed(&b),
                Wire::Can { id, data } => d.handle_can(id, &data).into_iter().collect(),
                _ => Vec::new(),
            };
            out.extend(obs.into_iter().map(|obs| Input::Observation {
                source: e.sensor,
                received_us: Some(e.time_us),
                obs,
            }));
        }
        (cfg, out)
    }

    #[tokio::test]
    async fn a_slow_solve_drops_no_observation_of_a_live_source() {
        // 30 s of the demo rig: 10 Hz tracker in 100-frame windows, so 3 windows.
        let (cfg, inputs) = observations(30);
        let n = inputs.len();
        // A live source's queue: a device read that finds it full drops what it read
        // (`SourceCtx::deliver_live`). 64 places, filled every 0.5 ms: a fusion task
        // that stalled for a 1 s solve would find ~2000 reads waiting and drop all but 64.
        let (tx, rx) = mpsc::channel(64);
        let (sink_tx, mut sink_rx) = mpsc::channel(64);
        let (shutdown_tx, shutdown_rx) = watch::channel(false);
        let (events, _) = broadcast::channel(16);
        let (latest, _) = watch::channel(None);
        let slow: Solver = Arc::new(|job: WindowJob| {
            std::thread::sleep(Duration::from_secs(1));
            job.solve()
        });
        let core = Core::new(
            demo::pipeline(&cfg).expect("pipeline"),
            pipeline::session::SessionState::new(pipeline::session::SessionSettings::from_config(
                &cfg,
            )),
        );
        let (latest_session, _) = watch::channel(None);
        let (_control_tx, control) = mpsc::channel(1);
        let (_reload_tx, reloads) = mpsc::channel(1);
        let fusion = tokio::spawn(run(Wiring {
            core,
            inputs: rx,
            events,
            latest,
            sinks: vec![sink_tx],
            health: Arc::new(HealthBoard::new(crate::service::source_infos(&cfg))),
            shutdown: shutdown_rx,
            notifier: Notifier::disabled(),
            status_interval: Duration::from_secs(3600),
            solver: slow,
            latest_session,
            control,
            reloads,
            // A live device: it must not wait for the slow solver.
            recordings_only: false,
        }));
        // The device: its own thread, as a kernel buffer fills whatever the runtime does.
        let device = std::thread::spawn(move || {
            let mut dropped = 0;
            for input in inputs {
                if tx.try_send(input).is_err() {
                    dropped += 1;
                }
                std::thread::sleep(Duration::from_micros(500));
            }
            dropped
        });
        let dropped = tokio::task::spawn_blocking(move || device.join().expect("device"))
            .await
            .expect("join");
        assert_eq!(dropped, 0, "of {n} observations");
        let mut fixes = Vec::new();
        while fixes.len() < 3 {
            let e = tokio::time::timeout(Duration::from_secs(60), sink_rx.recv())
                .await
                .expect("the three fixes within a minute")
                .expect("sink open");
            if e.class == "FIX" {
                fixes.push(e);
            }
        }
        let seqs: Vec<u64> = fixes
            .iter()
            .map(|e| {
                let v: Value = serde_json::from_str(e.line.trim()).expect("json");
                v["seq"].as_u64().expect("seq")
            })
            .collect();
        assert_eq!(seqs, [1, 2, 3]);
        let _ = shutdown_tx.send(true);
        fusion.await.expect("fusion task");
    }
}
