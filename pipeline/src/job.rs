//! [`Pipeline`]: observations in, fixes and discarded windows out (the crate docs draw it).

use std::borrow::Cow;
use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

use fusion::correct::Reducer;
use fusion::covariance::{ErrorSpec, Inconsistency, Sigmas, Source};
use fusion::fix::FixConfig;
use fusion::solver::{Deflection, Mount};
use fusion::tilt::{self, Convention};
use protocols::Observation;

use crate::clock::{Clock, SourceClock, Stamp};
use crate::config::{self, Config, RefractionModel, Role, WindowLength};
use crate::fixout::{
    ClockInfo, Corrections, Discarded, EopInfo, Fix, Output, Scatter, SourceCount,
};
use crate::window::{is_motion, Closed, Dropped, Frame, Sample};

/// A pending window is solved once tilt has been seen past its end, or tracker frames this
/// many seconds past it (the inclinometer may have stopped).
const TILT_WAIT_S: f64 = 2.0;

/// Tilt kept before the earliest open window, seconds (more than any frame interval).
const TILT_KEEP_S: f64 = 10.0;

/// Most tilt samples buffered (a day-long window at 1 kHz would need more; none is that long).
const TILT_MAX: usize = 4_000_000;

const ARCSEC: f64 = std::f64::consts::PI / 648_000.0;

/// One source as the pipeline sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct SourceSpec {
    /// Name, for reports.
    pub name: String,
    /// Role.
    pub role: Role,
    /// For inclinometers: the meaning of the two angles.
    pub convention: Convention,
    /// Clock settings.
    pub clock: SourceClock,
}

impl SourceSpec {
    /// From a configured source (`angles = "euler"` among its protocol keys selects Euler).
    pub fn from_config(s: &config::Source) -> Self {
        let convention = match s.protocol_keys.get("angles").and_then(|v| v.as_str()) {
            Some("euler") => Convention::Euler,
            _ => Convention::Slopes,
        };
        SourceSpec {
            name: s.name.clone(),
            role: s.role,
            convention,
            clock: SourceClock {
                timestamps: s.timestamps,
                latency_s: s.latency_s,
                mark_sigma_s: s.time.sigma_s,
                mark_latency_s: s.time.latency_s,
                pps: s.time.pps.as_ref().map(|_| s.time.pps_pairing),
            },
        }
    }
}

/// An observation ready for [`Pipeline::handle_input`] ([`Settings::input`]): an
/// inclinometer's tilt already taken to its specific force. That step is the costliest of
/// a sample's (two sines, a square root, an arctangent) and a pure function of the sample
/// and its source, so a reading thread can take it off the pipeline's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Input(InputKind);

#[derive(Debug, Clone, Copy, PartialEq)]
enum InputKind {
    Observation(Observation),
    /// A tilt of an inclinometer source: what the pipeline keeps of it.
    Tilt {
        time: Option<protocols::DeviceTime>,
        /// `None`: angles that no tilt below 90° has (the sample is counted as ignored).
        sensed: Option<tilt::Sensed>,
        degraded: bool,
    },
}

/// Settings of the pipeline (from `[window]`, `[errors]`, `[mount]`, `[site]`, `[clock]`).
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// The window.
    pub window: config::Window,
    /// The error specs (σT replaced per window by the clock model's).
    pub errors: config::Errors,
    /// `[mount]` angles, degrees.
    pub mount_deg: [f64; 3],
    /// `[site]`, for geodetic output.
    pub site: Option<config::Site>,
    /// `[clock]`.
    pub clock: config::ClockConfig,
    /// The refraction model's name, for reports.
    pub refraction: RefractionModel,
    /// Sources, in configuration order.
    pub sources: Vec<SourceSpec>,
    /// `[eop] warn_days`: fixes with fewer days left in the table are flagged `eop-expiring`.
    pub eop_warn_days: f64,
    /// `[session]`: the turn rules that close a window (faces are the session's).
    pub session: config::Session,
    /// `[calibration]`: removed from every window's tilt.
    pub calibration: Option<config::Calibration>,
}

impl Settings {
    /// `obs` of `source` made ready for [`Pipeline::handle_input`]: a tilt of an
    /// inclinometer source taken to its specific force ([`tilt::to_sensed`] in the source's
    /// convention), anything else as it is.
    pub fn input(&self, source: usize, obs: Observation) -> Input {
        match (self.sources.get(source), obs) {
            (Some(spec), Observation::Tilt(t)) if spec.role == Role::Inclinometer => {
                let [a, b] = t.angles_deg;
                Input(InputKind::Tilt {
                    time: t.time,
                    sensed: tilt::to_sensed(spec.convention, a.to_radians(), b.to_radians()).ok(),
                    degraded: t.degraded,
                })
            }
            (_, obs) => Input(InputKind::Observation(obs)),
        }
    }

    /// From a configuration (which has `[mount]`: see [`Config::for_solve`]).
    pub fn from_config(c: &Config) -> Self {
        let m = c.mount.unwrap_or(config::Mount {
            roll_deg: 0.0,
            pitch_deg: 0.0,
            yaw_deg: 0.0,
        });
        Settings {
            window: c.window,
            errors: c.errors,
            mount_deg: [m.roll_deg, m.pitch_deg, m.yaw_deg],
            site: c.site,
            clock: c.clock,
            refraction: c.refraction.model,
            sources: c.sources.iter().map(SourceSpec::from_config).collect(),
            eop_warn_days: c
                .eop
                .as_ref()
                .map_or(config::WARN_DAYS_DEFAULT, |e| e.warn_days),
            session: c.session.clone(),
            calibration: c.calibration,
        }
    }
}

/// Counters of what the pipeline took in.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Counters {
    /// Observations handled, per source.
    pub observations: Vec<u64>,
    /// Observations that could not be timed, per source.
    pub untimed: Vec<u64>,
    /// Observations of a kind their source's role does not use, per source.
    pub ignored: Vec<u64>,
    /// Fixes published.
    pub fixes: u64,
    /// Windows discarded.
    pub discarded: u64,
}

/// A window that moved without a trend (vibration, an oscillation, a bump): scatter beyond
/// `ratio` × the configured white noise on a tracker axis or tilt angle, or a quarter or
/// more of its frames gated as outliers (a few misidentified star fields are far fewer).
fn unsteady(
    s: &crate::solve::Solved,
    e: &config::Errors,
    ratio: f64,
    frames: usize,
) -> Option<String> {
    let outliers = s.fix.rejected.len();
    if outliers * 4 >= frames.max(1) {
        return Some(format!(
            "{outliers} of {frames} tracker frames are outliers: the attitude was not steady"
        ));
    }
    let tilt_spec = e.accel_ug * 1e-6 / (std::f64::consts::PI / 648_000.0);
    let tr = s.fix.scatter.tracker_rad;
    let checks = [
        ("tracker cross x", tr[0], e.tracker_cross_arcsec),
        ("tracker cross y", tr[1], e.tracker_cross_arcsec),
        ("tracker roll", tr[2], e.tracker_roll_arcsec),
        ("tilt x", s.fix.tilt.scatter[0], tilt_spec),
        ("tilt y", s.fix.tilt.scatter[1], tilt_spec),
    ];
    for (name, scatter_rad, spec) in checks {
        let sc = crate::solve::arcsec(scatter_rad);
        if spec > 0.0 && sc > ratio * spec {
            return Some(format!(
                "{name} scatter {sc:.1}\" is {:.1}× the configured {spec:.1}\"",
                sc / spec
            ));
        }
    }
    None
}

/// The pipeline state. See the module doc for the order of calls.
#[derive(Debug)]
pub struct Pipeline {
    /// The reducer new windows capture when they open.
    reducer: Arc<Reducer>,
    clock: Clock,
    ctx: Arc<JobContext>,
    current: Closed,
    /// The reducer `current` captured.
    current_reducer: Arc<Reducer>,
    pending: VecDeque<(Closed, Arc<Reducer>)>,
    /// Ready windows not yet taken or solved.
    jobs: VecDeque<WindowJob>,
    /// Windows handed back in order so far.
    completed: u64,
    /// Windows handed back before one ahead of them.
    early: BTreeMap<u64, Output>,
    tilts: VecDeque<Sample>,
    latest_tilt: f64,
    latest_frame: f64,
    /// Time of the last valid tracker frame (a long silence or invalid run is a turn).
    last_valid: f64,
    /// The first tilt of the open window (a swing away from it is a turn).
    turn_ref: Option<fusion::tilt::Tilt>,
    out: VecDeque<Output>,
    fix_seq: u64,
    window_seq: u64,
    counters: Counters,
    finished: bool,
}

impl Pipeline {
    /// A pipeline over `reducer` (Earth orientation and refraction) with `settings`.
    pub fn new(reducer: impl Into<Arc<Reducer>>, settings: Settings) -> Self {
        let reducer: Arc<Reducer> = reducer.into();
        let leaps = reducer.earth().leaps().clone();
        let clock = Clock::new(
            leaps,
            settings.clock,
            settings.errors.clock_s,
            settings.sources.iter().map(|s| s.clock).collect(),
        );
        let [r, p, y] = settings.mount_deg;
        let n = settings.sources.len();
        Pipeline {
            current_reducer: Arc::clone(&reducer),
            reducer,
            clock,
            ctx: Arc::new(JobContext {
                mount: Mount::from_degrees(r, p, y),
                deflection: settings.site.map(|s| {
                    Deflection::from_arcsec(s.deflection_xi_arcsec, s.deflection_eta_arcsec)
                }),
                settings,
            }),
            current: Closed::default(),
            pending: VecDeque::new(),
            jobs: VecDeque::new(),
            completed: 0,
            early: BTreeMap::new(),
            tilts: VecDeque::new(),
            latest_tilt: f64::NEG_INFINITY,
            latest_frame: f64::NEG_INFINITY,
            last_valid: f64::NEG_INFINITY,
            turn_ref: None,
            out: VecDeque::new(),
            fix_seq: 0,
            window_seq: 0,
            counters: Counters {
                observations: vec![0; n],
                untimed: vec![0; n],
                ignored: vec![0; n],
                ..Counters::default()
            },
            finished: false,
        }
    }

    /// What was taken in so far.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// The reducer (Earth orientation, refraction, the knot cache and its counter).
    pub fn reducer(&self) -> &Reducer {
        &self.reducer
    }

    /// Installs a reloaded table (Earth orientation, leap seconds, refraction): windows that
    /// open from now on are solved with it; the open window and those waiting for tilt keep
    /// the table they opened with. The clock takes the new leap-second table when it
    /// extends the one in use ([`Clock::extend_leaps`]).
    pub fn replace_reducer(&mut self, reducer: Arc<Reducer>) {
        self.clock.extend_leaps(reducer.earth().leaps());
        self.reducer = reducer;
    }

    /// Days left in the table in use ([`crate::eop::days_left`]) at the latest tracker frame;
    /// `None` before the first timed frame.
    pub fn eop_days_left(&self) -> Option<i64> {
        let u = self.clock.utc_at(self.latest_frame).ok()?;
        let mjd = u.mjd_f64(self.clock.leaps()).ok()?;
        Some(crate::eop::days_left(self.reducer.earth().eop(), mjd))
    }

    /// The clock model.
    pub fn clock(&self) -> &Clock {
        &self.clock
    }

    /// Records a PPS edge of time source `source` at host time `host_us` (POSIX µs).
    pub fn handle_pps(&mut self, source: usize, host_us: i64) {
        // A PPS edge outside the leap table's range cannot be used; nothing else to do.
        let _ = self.clock.handle_pps(source, host_us);
    }

    /// Takes one decoded observation of `source`, received at `receive_us` (host POSIX µs;
    /// in a recording the recording's time stamp; `None` in a raw capture).
    pub fn handle_observation(&mut self, source: usize, receive_us: Option<i64>, obs: Observation) {
        let input = self.ctx.settings.input(source, obs);
        self.handle_input(source, receive_us, input);
    }

    /// [`Pipeline::handle_observation`] of an observation made ready ahead, by
    /// [`Settings::input`] of this pipeline's settings (e.g. on a reading thread): the same
    /// result.
    pub fn handle_input(&mut self, source: usize, receive_us: Option<i64>, input: Input) {
        let Some(spec) = self.ctx.settings.sources.get(source) else {
            return;
        };
        let role = spec.role;
        if let Some(c) = self.counters.observations.get_mut(source) {
            *c += 1;
        }
        // A tilt not taken to a force (an input made by other settings, in which this
        // source is not an inclinometer) is taken here; a force made for a source that is
        // not an inclinometer here is ignored below, as its tilt would be.
        let input = match input.0 {
            InputKind::Observation(obs @ Observation::Tilt(_)) if role == Role::Inclinometer => {
                self.ctx.settings.input(source, obs)
            }
            _ => input,
        };
        match (role, input.0) {
            (Role::Time, InputKind::Observation(Observation::Time(mark))) => {
                if self.clock.handle_mark(source, receive_us, &mark).is_err() {
                    self.count_untimed(source);
                }
            }
            (Role::Tracker, InputKind::Observation(Observation::Attitude(a))) => {
                let stamp = match self.clock.stamp(source, receive_us, a.time) {
                    Ok(s) => s,
                    Err(_) => return self.count_untimed(source),
                };
                self.frame(source, stamp, a.q, a.valid);
            }
            (
                Role::Inclinometer,
                InputKind::Tilt {
                    time,
                    sensed,
                    degraded,
                },
            ) => {
                let stamp = match self.clock.seconds(source, receive_us, time) {
                    Ok(s) => s,
                    Err(_) => return self.count_untimed(source),
                };
                match sensed {
                    Some(s) => self.tilt(source, stamp.t, s, degraded),
                    None => self.count_ignored(source),
                }
            }
            _ => self.count_ignored(source),
        }
        self.drain(false);
    }

    /// An inclinometer sample at continuous seconds `t`, its angles taken to a force.
    fn tilt(&mut self, source: usize, t: f64, sensed: tilt::Sensed, degraded: bool) {
        let tilt::Sensed { tilt, force } = sensed;
        self.check_swing(t, &tilt);
        self.tilts.push_back(Sample {
            source,
            t,
            tilt,
            force,
            degraded,
        });
        self.latest_tilt = self.latest_tilt.max(t);
        self.prune_tilts();
    }

    /// End of input: closes the current window (published only if it meets the minimum,
    /// flagged `partial`) and solves everything pending.
    pub fn finish(&mut self) {
        if self.finished {
            return;
        }
        self.finished = true;
        if !self.current.frames.is_empty() || !self.current.dropped.is_empty() {
            let mut w = std::mem::take(&mut self.current);
            w.partial = true;
            self.pending
                .push_back((w, Arc::clone(&self.current_reducer)));
        }
        self.drain(true);
    }

    /// The next output, if any: solved windows in order, the next ready window solved here
    /// if none is waiting (unless windows taken by [`Pipeline::take_job`] are still out,
    /// which come first).
    pub fn poll_output(&mut self) -> Option<Output> {
        if self.out.is_empty() && self.jobs_out() == 0 {
            if let Some(job) = self.jobs.pop_front() {
                self.complete(job.solve());
            }
        }
        self.out.pop_front()
    }

    /// Bounds the tilt buffer: samples before the earliest open window (less a margin)
    /// can match nothing; without any window (the tracker silent) only the last
    /// [`TILT_KEEP_S`] are kept, and never more than [`TILT_MAX`].
    fn prune_tilts(&mut self) {
        let first_open = self
            .pending
            .front()
            .and_then(|(w, _)| w.frames.first())
            .or_else(|| self.current.frames.first())
            .map(|f| f.t);
        let keep_from = match first_open {
            Some(t) => t - TILT_KEEP_S,
            None => self.latest_tilt - TILT_KEEP_S,
        };
        while self
            .tilts
            .front()
            .is_some_and(|s| s.t < keep_from || self.tilts.len() > TILT_MAX)
        {
            self.tilts.pop_front();
        }
    }

    fn count_untimed(&mut self, source: usize) {
        if let Some(c) = self.counters.untimed.get_mut(source) {
            *c += 1;
        }
    }

    fn count_ignored(&mut self, source: usize) {
        if let Some(c) = self.counters.ignored.get_mut(source) {
            *c += 1;
        }
    }

    /// A turn between faces closes the open window, so no window is solved across it: the
    /// frames before it are published as a `partial` window (or discarded by the usual
    /// rules). A swing: a tilt sample `[session] turn_tilt_deg` from the open window's first.
    fn check_swing(&mut self, t: f64, tilt: &fusion::tilt::Tilt) {
        let open_since = self.current.frames.first().map(|f| f.t);
        match (open_since, self.turn_ref) {
            (Some(t0), None) if t >= t0 => self.turn_ref = Some(*tilt),
            (Some(_), Some(r)) => {
                let lim = self.ctx.settings.session.turn_tilt_deg.to_radians();
                if (tilt.roll - r.roll).abs() > lim || (tilt.pitch - r.pitch).abs() > lim {
                    self.close_turn();
                }
            }
            _ => {}
        }
    }

    fn close_turn(&mut self) {
        if !self.current.frames.is_empty() {
            let mut w = std::mem::take(&mut self.current);
            w.partial = true;
            self.pending
                .push_back((w, Arc::clone(&self.current_reducer)));
        }
        self.turn_ref = None;
    }

    fn frame(&mut self, source: usize, stamp: Stamp, q: [f64; 4], valid: bool) {
        self.latest_frame = self.latest_frame.max(stamp.t);
        // A turn: no valid tracker frame for `[session] turn_gap_s` (lost or silent).
        if valid && stamp.t - self.last_valid >= self.ctx.settings.session.turn_gap_s {
            self.close_turn();
        }
        if valid {
            self.last_valid = stamp.t;
        }
        if let WindowLength::Seconds(len) = self.ctx.settings.window.length {
            if let Some(&first) = self.current.frames.first() {
                if stamp.t - first.t >= len {
                    self.close();
                }
            }
        }
        if self.current.frames.is_empty() && self.current.dropped.is_empty() {
            // The window opens: it is solved with the reducer in effect now.
            self.current_reducer = Arc::clone(&self.reducer);
        }
        let norm = q.iter().map(|c| c * c).sum::<f64>().sqrt();
        if !valid {
            self.current.dropped.push(Dropped {
                source,
                reason: "invalid",
            });
        } else if !norm.is_finite() || (norm - 1.0).abs() > 1e-3 {
            self.current.dropped.push(Dropped {
                source,
                reason: "bad-quaternion",
            });
        } else {
            self.current.frames.push(Frame {
                source,
                t: stamp.t,
                utc: stamp.utc,
                sigma_t: stamp.sigma_s,
                basis: stamp.basis,
                q,
            });
        }
        if let WindowLength::Frames(n) = self.ctx.settings.window.length {
            if self.current.frames.len() + self.current.dropped.len() >= n as usize {
                self.close();
            }
        }
    }

    fn close(&mut self) {
        let w = std::mem::take(&mut self.current);
        self.pending
            .push_back((w, Arc::clone(&self.current_reducer)));
        self.turn_ref = None;
    }

    /// Turns pending windows whose tilt has (or cannot any more) come in into jobs.
    fn drain(&mut self, all: bool) {
        while let Some((w, _)) = self.pending.front() {
            let ready = match w.span() {
                None => true,
                Some((_, end)) => {
                    all || self.latest_tilt >= end || self.latest_frame >= end + TILT_WAIT_S
                }
            };
            if !ready {
                break;
            }
            if let Some((w, reducer)) = self.pending.pop_front() {
                let job = self.job(w, reducer);
                self.jobs.push_back(job);
            }
        }
    }

    /// A ready window as a job: its tilt samples taken from the buffer, and what it reads
    /// of the clock now (so the job's output is the one an inline solve gives here).
    fn job(&mut self, w: Closed, reducer: Arc<Reducer>) -> WindowJob {
        self.window_seq += 1;
        let mut samples = Vec::new();
        let mut utc = [None; 3];
        if let Some((start, end)) = w.span() {
            // Tilt samples within the window, widened by half the mean frame interval.
            let half = if w.frames.len() > 1 {
                0.5 * (end - start) / (w.frames.len() - 1) as f64
            } else {
                0.5
            };
            while self.tilts.front().is_some_and(|s| s.t < start - half) {
                self.tilts.pop_front();
            }
            // Sized for the whole buffer, the most it can take (grown, a thousand samples
            // took a dozen reallocations).
            samples = Vec::with_capacity(self.tilts.len());
            samples.extend(self.tilts.iter().filter(|s| s.t <= end + half).copied());
            // Samples up to the end are this window's; later windows start after it.
            while self.tilts.front().is_some_and(|s| s.t <= end) {
                self.tilts.pop_front();
            }
            utc = [start, end, 0.5 * (start + end)].map(|t| self.clock.utc_at(t).ok());
        }
        let leaps = self.clock.leaps();
        let mjd = utc.map(|u| u.and_then(|u| u.mjd_f64(leaps).ok()));
        let table = reducer.earth().eop();
        // Past the table's last day the window cannot be solved (no extrapolation:
        // `fusion::eop::EopTable::at_mjd`).
        let expired = mjd[1].filter(|&m| m > table.range().1 as f64).map(|_| {
            format!(
                "the IERS table ends {}: install a newer finals2000A.all at [eop] file and \
                 reload (systemctl reload starfixd)",
                crate::eop::mjd_date(crate::eop::ends_mjd(table))
            )
        });
        let days_left = mjd[2].map(|m| crate::eop::days_left(table, m));
        WindowJob {
            window: self.window_seq,
            w,
            samples,
            reducer,
            ctx: Arc::clone(&self.ctx),
            utc,
            clock_steps: self.clock.steps(),
            expired,
            days_left,
        }
    }

    /// The next window ready to solve, taken out to be solved elsewhere (a worker thread):
    /// hand its [`WindowJob::solve`] result back with [`Pipeline::complete`]. Windows not
    /// taken are solved by [`Pipeline::poll_output`] itself.
    pub fn take_job(&mut self) -> Option<WindowJob> {
        self.jobs.pop_front()
    }

    /// Windows taken by [`Pipeline::take_job`] and not yet handed back.
    pub fn jobs_out(&self) -> u64 {
        self.window_seq - self.jobs.len() as u64 - self.completed
    }

    /// A solved window back: numbered and queued for [`Pipeline::poll_output`] in window
    /// order (one handed back early waits for those before it).
    pub fn complete(&mut self, done: WindowDone) {
        self.early.insert(done.window, done.output);
        while let Some(o) = self.early.remove(&(self.completed + 1)) {
            self.completed += 1;
            let o = match o {
                Output::Fix(mut f) => {
                    self.fix_seq += 1;
                    self.counters.fixes += 1;
                    f.seq = self.fix_seq;
                    Output::Fix(f)
                }
                d @ Output::Discarded(_) => {
                    self.counters.discarded += 1;
                    d
                }
            };
            self.out.push_back(o);
        }
    }
}

/// What a window's solve reads besides the window: the settings, fixed for the pipeline's
/// life, shared by its jobs.
#[derive(Debug)]
struct JobContext {
    settings: Settings,
    mount: Mount,
    deflection: Option<Deflection>,
}

/// A closed window with everything its solve needs, owned (`Send`): its frames and tilt
/// samples, the settings, the reducer captured when the window opened, and the clock's
/// reading of its times when it became ready. [`WindowJob::solve`] is a pure function of it.
#[derive(Debug)]
pub struct WindowJob {
    window: u64,
    w: Closed,
    samples: Vec<Sample>,
    reducer: Arc<Reducer>,
    ctx: Arc<JobContext>,
    /// UTC of the first frame, the last and the middle.
    utc: [Option<fusion::Utc>; 3],
    clock_steps: u64,
    /// Why the window's table cannot solve it (it ends before the window does).
    expired: Option<String>,
    /// Days left in the window's table at its middle.
    days_left: Option<i64>,
}

/// A solved window, to be handed back with [`Pipeline::complete`].
#[derive(Debug)]
pub struct WindowDone {
    window: u64,
    output: Output,
}

impl WindowJob {
    /// The window's number (1, 2, … in the order windows became ready).
    pub fn window(&self) -> u64 {
        self.window
    }

    /// The UTC day (MJD) of the window's earliest frame, if it has frames: with
    /// [`crate::eop::covers`], whether a table read from a later day can solve it.
    pub fn first_day(&self) -> Option<i64> {
        self.w.frames.iter().map(|f| f.utc.mjd).min()
    }

    /// The job solved with `reducer` instead of the one captured when its window opened: a
    /// table covering more days (see [`crate::eop::load_from`]).
    pub fn with_reducer(mut self, reducer: Arc<Reducer>) -> Self {
        self.reducer = reducer;
        self
    }

    /// Solves the window: a FIX (numbered when handed back) or a discarded WINDOW.
    pub fn solve(self) -> WindowDone {
        let output = self.evaluate();
        WindowDone {
            window: self.window,
            output,
        }
    }

    fn evaluate(&self) -> Output {
        let (w, samples) = (&self.w, &self.samples);
        let settings = &self.ctx.settings;
        let cfg = settings.window;
        if w.span().is_none() {
            return self.discard("too-few-frames", "no usable tracker frame".into());
        }
        if w.frames.len() < cfg.min_frames as usize {
            let detail = format!(
                "{} usable tracker frames, minimum {}",
                w.frames.len(),
                cfg.min_frames
            );
            return self.discard("too-few-frames", detail);
        }
        if samples.len() < cfg.min_tilt_samples as usize {
            let detail = format!(
                "{} tilt samples, minimum {}",
                samples.len(),
                cfg.min_tilt_samples
            );
            return self.discard("too-few-tilt-samples", detail);
        }
        let sigma_t = w.frames.iter().map(|f| f.sigma_t).sum::<f64>() / w.frames.len() as f64;
        let e = settings.errors;
        let spec = ErrorSpec {
            tracker_cross_arcsec: e.tracker_cross_arcsec,
            tracker_roll_arcsec: e.tracker_roll_arcsec,
            accel_ug: e.accel_ug,
            alignment_deg: e.alignment_deg,
            gravity_ug: e.gravity_ug,
            clock_s: sigma_t,
        };
        let fcfg = FixConfig {
            deflection: self.ctx.deflection,
            // One pass at the solved position, as before `fusion::fix` existed: the default
            // two move the golden fixes by a few mas (kept until they are regenerated).
            position_passes: 1,
            ..FixConfig::new(self.ctx.mount, spec)
        };
        if let Some(detail) = &self.expired {
            return self.discard("eop-expired", detail.clone());
        }
        // The calibration is removed from every tilt sample before the solve (docs/interface.md
        // `[calibration]`); the session's design (`fusion::session`) uses the same definition.
        // Without one the samples are solved as they are (not copied: a window holds a
        // thousand); a calibrated sample's force is that of its calibrated tilt.
        let calibrated: Cow<'_, [Sample]> = match settings.calibration {
            None => Cow::Borrowed(samples),
            Some(c) => samples
                .iter()
                .map(|s| {
                    let mut s = *s;
                    s.tilt.roll -= c.tilt_offset_arcsec[0] * ARCSEC;
                    s.tilt.pitch -= c.tilt_offset_arcsec[1] * ARCSEC;
                    s.force = s.tilt.specific_force();
                    s
                })
                .collect(),
        };
        let mut solved = match crate::solve::solve(&self.reducer, &fcfg, &w.frames, &calibrated) {
            Ok(s) => s,
            Err(err) => return self.discard("solve-failed", err.to_string()),
        };
        if let Some(c) = settings.calibration {
            // Its σ replaces the misalignment about the body's horizontal axes it removes.
            let rig = fusion::covariance::Rig::at(
                &solved.fix.solution,
                solved.fix.tilt.tilt,
                self.ctx.mount,
            );
            let sigma = nalgebra::Vector2::new(c.sigma_arcsec[0], c.sigma_arcsec[1]) * ARCSEC;
            match fusion::session::calibrated_covariance(
                &solved.fix.cov,
                &rig,
                e.alignment_deg.to_radians(),
                &sigma,
            ) {
                Ok(cov) => {
                    solved.fix.cov = cov;
                    solved.fix.sigmas = Sigmas::of(&cov);
                }
                Err(err) => return self.discard("solve-failed", err.to_string()),
            }
        }
        if solved.fix.frames < cfg.min_frames as usize {
            let detail = format!(
                "{} frames left after rejecting {} outliers, minimum {}",
                solved.fix.frames,
                solved.fix.rejected.len(),
                cfg.min_frames
            );
            return self.discard("too-few-frames", detail);
        }
        // Motion: any axis trending beyond the noise.
        let floor = cfg.motion_floor_arcsec * std::f64::consts::PI / 648_000.0;
        let names = ["tracker cross x", "tracker cross y", "tracker roll"];
        for (t, name) in solved.tracker_trend.iter().zip(names) {
            if let Some(t) = t {
                if is_motion(t, cfg.motion_sigma, floor) {
                    let detail = format!(
                        "{name} changed {:.2}\" across the window (σ {:.2}\")",
                        crate::solve::arcsec(t.change),
                        crate::solve::arcsec(t.sigma)
                    );
                    return self.discard("motion", detail);
                }
            }
        }
        for (t, name) in solved.tilt_trend.iter().zip(["tilt roll", "tilt pitch"]) {
            if let Some(t) = t {
                if is_motion(t, cfg.motion_sigma, floor) {
                    let detail = format!(
                        "{name} changed {:.2}\" across the window (σ {:.2}\")",
                        crate::solve::arcsec(t.change),
                        crate::solve::arcsec(t.sigma)
                    );
                    return self.discard("motion", detail);
                }
            }
        }
        if let Some(detail) = unsteady(&solved, &e, cfg.max_scatter_ratio, w.frames.len()) {
            return self.discard("motion", detail);
        }
        self.publish(solved.fix, sigma_t)
    }

    fn discard(&self, reason: &'static str, detail: String) -> Output {
        let w = &self.w;
        let [start, end, mid] = self.utc.map(iso);
        Output::Discarded(Box::new(Discarded {
            class: "WINDOW",
            window: self.window,
            time: mid,
            start,
            end,
            frames: w.frames.len() + w.dropped.len(),
            samples: self.samples.len(),
            reason,
            detail,
            flags: if w.partial { vec!["partial"] } else { vec![] },
        }))
    }

    fn publish(&self, s: fusion::fix::Fix, sigma_t: f64) -> Output {
        let (w, samples) = (&self.w, &self.samples);
        let settings = &self.ctx.settings;
        let [start, end, mid] = self.utc;
        let sig = Sigmas::of(&s.cov);
        let mut cov = [0.0; 9];
        for (i, c) in cov.iter_mut().enumerate() {
            *c = s.cov[(i / 3, i % 3)];
        }
        // Per-source counts and rejections.
        let mut rejected_by: BTreeMap<String, usize> = BTreeMap::new();
        let mut rej_per_source = vec![0usize; settings.sources.len()];
        for d in &w.dropped {
            *rejected_by.entry(d.reason.to_string()).or_default() += 1;
            if let Some(c) = rej_per_source.get_mut(d.source) {
                *c += 1;
            }
        }
        for r in &s.rejected {
            *rejected_by.entry("outlier".to_string()).or_default() += 1;
            if let Some(f) = w.frames.get(r.index) {
                if let Some(c) = rej_per_source.get_mut(f.source) {
                    *c += 1;
                }
            }
        }
        let mut sources = Vec::new();
        for (i, spec) in settings.sources.iter().enumerate() {
            let (role, count) = match spec.role {
                Role::Tracker => (
                    "tracker",
                    w.frames.iter().filter(|f| f.source == i).count()
                        + w.dropped.iter().filter(|d| d.source == i).count(),
                ),
                Role::Inclinometer => (
                    "inclinometer",
                    samples.iter().filter(|x| x.source == i).count(),
                ),
                Role::Time => ("time", 0),
            };
            if role != "time" {
                sources.push(SourceCount {
                    name: spec.name.clone(),
                    role,
                    count,
                    rejected: rej_per_source.get(i).copied().unwrap_or(0),
                });
            }
        }
        let mw = Sigmas::of(&s.scatter.model_white);
        let ew = Sigmas::of(&s.scatter.empirical_white);
        let eop = mid.and_then(|u| self.reducer.earth().eop().at(u).ok());
        let mut flags = Vec::new();
        if w.partial {
            flags.push("partial");
        }
        if eop.is_some_and(|e| e.predicted) {
            flags.push("eop-predicted");
        }
        if self
            .days_left
            .is_some_and(|d| (d as f64) < settings.eop_warn_days)
        {
            flags.push("eop-expiring");
        }
        match s.consistency.and_then(|c| c.flag) {
            Some(Inconsistency::ScatterTooLarge) => flags.push("scatter-too-large"),
            Some(Inconsistency::ScatterTooSmall) => flags.push("scatter-too-small"),
            None => {}
        }
        if samples.iter().any(|x| x.degraded) {
            flags.push("tilt-degraded");
        }
        if settings.calibration.is_some() {
            flags.push("calibrated");
        }
        let flat = |m: nalgebra::Matrix3<f64>| {
            let mut c = [0.0; 9];
            for (i, v) in c.iter_mut().enumerate() {
                *v = m[(i / 3, i % 3)];
            }
            c
        };
        let level = s
            .per_source
            .iter()
            .filter(|(src, _)| matches!(src, Source::Gravity | Source::Clock))
            .map(|(_, m)| *m)
            .sum::<nalgebra::Matrix3<f64>>();
        let basis = w
            .frames
            .get(w.frames.len() / 2)
            .map_or("device", |f| f.basis.name());
        let deg = f64::to_degrees;
        let fix = Fix {
            class: "FIX",
            // Numbered when handed back, in order (`Pipeline::complete`).
            seq: 0,
            time: iso(mid).unwrap_or_default(),
            lat: deg(s.solution.lat),
            lon: deg(s.solution.lon),
            azimuth: {
                let a = deg(s.solution.azimuth).rem_euclid(360.0);
                // rem_euclid can round up to exactly 360.0 for tiny negative inputs.
                if a >= 360.0 {
                    0.0
                } else {
                    a
                }
            },
            sigma_n_m: sig.north_m,
            sigma_e_m: sig.east_m,
            sigma_azimuth_arcsec: crate::solve::arcsec(sig.azimuth_rad),
            cov,
            frames: s.frames,
            rejected: s.rejected.len() + w.dropped.len(),
            lat_geodetic: s.geodetic.map(|g| deg(g.lat)),
            lon_geodetic: s.geodetic.map(|g| deg(g.lon)),
            samples: samples.len(),
            start: iso(start).unwrap_or_default(),
            end: iso(end).unwrap_or_default(),
            sources,
            rejected_by,
            tilt_deg: [deg(s.tilt.tilt.roll), deg(s.tilt.tilt.pitch)],
            scatter: Scatter {
                tracker_arcsec: [
                    crate::solve::arcsec(s.scatter.tracker_rad[0]),
                    crate::solve::arcsec(s.scatter.tracker_rad[1]),
                    crate::solve::arcsec(s.scatter.tracker_rad[2]),
                ],
                tilt_arcsec: [
                    crate::solve::arcsec(s.tilt.scatter[0]),
                    crate::solve::arcsec(s.tilt.scatter[1]),
                ],
                model_sigma_n_m: mw.north_m,
                model_sigma_e_m: mw.east_m,
                empirical_sigma_n_m: ew.north_m,
                empirical_sigma_e_m: ew.east_m,
                chi2: s.consistency.map(|c| c.chi2),
                dof: s.consistency.map(|c| c.dof),
                p_upper: s.consistency.map(|c| c.p_upper),
            },
            corrections: Corrections {
                annual_aberration_arcsec: s.applied.annual_arcsec,
                diurnal_aberration_arcsec: s.applied.diurnal_arcsec,
                refraction_arcsec: s.applied.refraction_arcsec,
                total_arcsec: s.applied.total_arcsec,
                refraction_model: match settings.refraction {
                    RefractionModel::Bennett => "bennett",
                    RefractionModel::None => "none",
                },
            },
            eop: EopInfo {
                age_days: eop.map_or(f64::NAN, |e| e.age_days),
                predicted: eop.is_some_and(|e| e.predicted),
            },
            clock: ClockInfo {
                sigma_s: sigma_t,
                basis,
                steps: self.clock_steps,
            },
            flags,
            cov_white: flat(s.scatter.model_white),
            cov_level: flat(level),
            calibration: settings.calibration.map(|c| crate::fixout::Calibration {
                tilt_offset_arcsec: c.tilt_offset_arcsec,
                sigma_arcsec: c.sigma_arcsec,
            }),
        };
        Output::Fix(Box::new(fix))
    }
}

/// ISO-8601 text of a UTC instant.
fn iso(u: Option<fusion::Utc>) -> Option<String> {
    u.map(|u| u.to_calendar().to_string())
}
