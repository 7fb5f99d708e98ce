//! [`Pipeline`]: observations in, fixes and discarded windows out (the crate docs draw it). The
//! state machine: the clock model, the open window, the tilt buffer and the windows waiting
//! for tilt; a window that is ready becomes a [`WindowJob`] (`job`), solved here or elsewhere.

use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

use fusion::correct::Reducer;
use fusion::tilt;
use protocols::Observation;

use crate::clock::{Clock, Stamp};
use crate::config::{Role, WindowLength};
use crate::fixout::Output;
use crate::job::{JobContext, WindowDone, WindowJob};
use crate::settings::{Input, InputKind, Settings};
use crate::window::{Closed, Dropped, Frame, Sample, TURN_PERSIST_SAMPLES};

mod open;

use open::{GgaMean, Swing};

/// A pending window is solved once tilt has been seen past its end, or tracker frames this
/// many seconds past it (the inclinometer may have stopped).
const TILT_WAIT_S: f64 = 2.0;

/// Tilt kept before the earliest open window, seconds (more than any frame interval).
const TILT_KEEP_S: f64 = 10.0;

/// Most tilt samples buffered (a day-long window at 1 kHz would need more; none is that long).
const TILT_MAX: usize = 4_000_000;

/// Pruned tilt samples at the front of the buffer before it is compacted.
const TILT_COMPACT: usize = 1024;

/// Most frames reserved for a window ahead (a window configured longer grows past them).
const FRAMES_RESERVED_MAX: usize = 1 << 14;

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
    /// Meteo readings out of physical range (skipped), per source.
    pub air_out_of_range: Vec<u64>,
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
    /// Tilt samples not yet matched to a window, in arrival order: `tilts[tilts_head..]`
    /// (those before are pruned). The vector becomes the next job's samples.
    tilts: Vec<Sample>,
    tilts_head: usize,
    /// Capacity of the next window's tilt buffer (what the last one held, and a margin).
    tilts_reserve: usize,
    latest_tilt: f64,
    latest_frame: f64,
    /// The first frame of the earliest open window (pending or current; see
    /// [`Pipeline::open_changed`]).
    first_open: Option<f64>,
    /// `[session] turn_tilt_deg`, radians.
    turn_tilt_rad: f64,
    /// Frames of the last window closed (the next one's capacity).
    last_frames: usize,
    /// Time of the last valid tracker frame (a long silence or invalid run is a turn).
    last_valid: f64,
    /// The swing test's state for the open window (a swing away from it is a turn).
    swing: Swing,
    out: VecDeque<Output>,
    fix_seq: u64,
    window_seq: u64,
    counters: Counters,
    finished: bool,
    /// GGA positions for the open window's reference.
    gga: GgaMean,
    air: crate::air::AirMean,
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
        let n = settings.sources.len();
        let turn_tilt_rad = settings.session.turn_tilt_deg.to_radians();
        Pipeline {
            current_reducer: Arc::clone(&reducer),
            reducer,
            clock,
            ctx: Arc::new(JobContext::new(settings)),
            current: Closed::default(),
            pending: VecDeque::new(),
            jobs: VecDeque::new(),
            completed: 0,
            early: BTreeMap::new(),
            tilts: Vec::new(),
            tilts_head: 0,
            tilts_reserve: 0,
            latest_tilt: f64::NEG_INFINITY,
            latest_frame: f64::NEG_INFINITY,
            last_frames: 0,
            turn_tilt_rad,
            first_open: None,
            last_valid: f64::NEG_INFINITY,
            swing: Swing::default(),
            out: VecDeque::new(),
            fix_seq: 0,
            window_seq: 0,
            counters: Counters {
                observations: vec![0; n],
                untimed: vec![0; n],
                ignored: vec![0; n],
                air_out_of_range: vec![0; n],
                ..Counters::default()
            },
            finished: false,
            gga: GgaMean::default(),
            air: crate::air::AirMean::default(),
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
    #[inline]
    pub fn handle_input(&mut self, source: usize, receive_us: Option<i64>, input: Input) {
        self.handle_input_ref(source, receive_us, &input);
    }

    /// [`Pipeline::handle_input`] by reference: the input is read where it lies (an input
    /// is some hundred bytes, a copy per event costs more than its bookkeeping).
    pub fn handle_input_ref(&mut self, source: usize, receive_us: Option<i64>, input: &Input) {
        let Some(spec) = self.ctx.settings.sources.get(source) else {
            return;
        };
        let role = spec.role;
        if let Some(c) = self.counters.observations.get_mut(source) {
            *c += 1;
        }
        match (role, &input.0) {
            (
                Role::Inclinometer,
                &InputKind::Tilt {
                    time,
                    sensed,
                    degraded,
                },
            ) => self.tilt_input(source, receive_us, time, sensed, degraded),
            // A tilt not taken to a force (an input made by other settings, in which this
            // source is not an inclinometer) is taken here; a force made for a source that
            // is not an inclinometer here is ignored below, as its tilt would be.
            (Role::Inclinometer, &InputKind::Observation(Observation::Tilt(t))) => {
                match self.ctx.settings.input(source, Observation::Tilt(t)).0 {
                    InputKind::Tilt {
                        time,
                        sensed,
                        degraded,
                    } => self.tilt_input(source, receive_us, time, sensed, degraded),
                    InputKind::Observation(_) => self.ignored(source),
                }
            }
            (Role::Tracker, InputKind::Observation(Observation::Attitude(a))) => {
                let stamp = match self.clock.stamp(source, receive_us, a.time) {
                    Ok(s) => s,
                    Err(_) => return self.count_untimed(source),
                };
                self.frame(source, stamp, a.q, a.valid);
                self.drain(false);
            }
            (Role::Time, InputKind::Observation(Observation::Time(mark))) => {
                if self.clock.handle_mark(source, receive_us, mark).is_err() {
                    self.count_untimed(source);
                }
                self.drain(false);
            }
            (Role::Time, InputKind::Observation(Observation::Position(p)))
                if self
                    .ctx
                    .settings
                    .site
                    .as_ref()
                    .is_none_or(|s| s.gga_reference) =>
            {
                match crate::gravity::gga_reference(p) {
                    Some(r) => self.gga.add(r),
                    None => self.count_ignored(source),
                }
                self.drain(false);
            }
            (Role::Meteo, InputKind::Observation(Observation::Air(a))) => {
                let (bad, took) = self.air.add(source, spec, a);
                if let Some(c) = self.counters.air_out_of_range.get_mut(source) {
                    *c += bad;
                }
                if !took {
                    self.count_ignored(source);
                }
                self.drain(false);
            }
            _ => self.ignored(source),
        }
    }

    /// An input its source's role does not use.
    fn ignored(&mut self, source: usize) {
        self.count_ignored(source);
        self.drain(false);
    }

    /// An inclinometer's input: timed (or counted untimed), then kept (or counted ignored:
    /// angles that are no tilt).
    #[inline]
    fn tilt_input(
        &mut self,
        source: usize,
        receive_us: Option<i64>,
        time: Option<protocols::DeviceTime>,
        sensed: Option<tilt::Sensed>,
        degraded: bool,
    ) {
        let t = match self.clock.seconds_t(source, receive_us, time) {
            Ok(t) => t,
            Err(_) => return self.count_untimed(source),
        };
        match sensed {
            Some(s) => self.tilt(source, t, s, degraded),
            None => self.count_ignored(source),
        }
        self.drain(false);
    }

    /// An inclinometer sample at continuous seconds `t`, its angles taken to a force.
    #[inline]
    fn tilt(&mut self, source: usize, t: f64, sensed: tilt::Sensed, degraded: bool) {
        let tilt::Sensed { tilt, force } = sensed;
        self.check_swing(t, &tilt);
        self.tilts.push(Sample {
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
            w.reference = self.gga.take();
            w.air = self.take_air();
            self.pending
                .push_back((w, Arc::clone(&self.current_reducer)));
        }
        self.drain(true);
    }

    /// The next output, if any: solved windows in order, the next ready window solved here
    /// if none is waiting (unless windows taken by [`Pipeline::take_job`] are still out,
    /// which come first).
    #[inline]
    pub fn poll_output(&mut self) -> Option<Output> {
        // Nothing solved and nothing to solve (the case of almost every event).
        if self.out.is_empty() && self.jobs.is_empty() {
            return None;
        }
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
    #[inline]
    fn prune_tilts(&mut self) {
        let keep_from = match self.first_open {
            Some(t) => t - TILT_KEEP_S,
            None => self.latest_tilt - TILT_KEEP_S,
        };
        while self
            .tilts
            .get(self.tilts_head)
            .is_some_and(|s| s.t < keep_from || self.tilts.len() - self.tilts_head > TILT_MAX)
        {
            self.tilts_head += 1;
        }
        // The pruned front is dropped once it is half the buffer (amortised O(1) a sample).
        if self.tilts_head >= TILT_COMPACT && 2 * self.tilts_head >= self.tilts.len() {
            self.tilts.drain(..self.tilts_head);
            self.tilts_head = 0;
        }
    }

    fn count_untimed(&mut self, source: usize) {
        if let Some(c) = self.counters.untimed.get_mut(source) {
            *c += 1;
        }
    }

    /// The air of the window closing now, when FIXes report theirs.
    fn take_air(&mut self) -> Option<crate::air::WindowAir> {
        let s = &self.ctx.settings;
        s.report_air.then(|| self.air.take(&s.refraction))
    }

    /// The air the last closed window was given (STATUS), when FIXes report theirs.
    pub fn last_air(&self) -> Option<crate::air::WindowAir> {
        self.air.last
    }

    fn count_ignored(&mut self, source: usize) {
        if let Some(c) = self.counters.ignored.get_mut(source) {
            *c += 1;
        }
    }

    /// A turn between faces closes the open window, so no window is solved across it: the
    /// frames before it are published as a `partial` window (or discarded by the usual
    /// rules). A swing: [`TURN_PERSIST_SAMPLES`] consecutive tilt samples `[session]
    /// turn_tilt_deg` from the window's reference (the per-axis median of its first
    /// [`TURN_REF_SAMPLES`]). One corrupt sample (an SSI2 frame has no checksum) is neither
    /// a reference nor a turn; the window's own outlier gate removes it
    /// (`crate::window::screen_tilt`).
    fn check_swing(&mut self, t: f64, tilt: &fusion::tilt::Tilt) {
        let Some(t0) = self.current.frames.first().map(|f| f.t) else {
            return;
        };
        if t < t0 {
            return;
        }
        let Some(r) = self.swing.reference(tilt) else {
            return;
        };
        let lim = self.turn_tilt_rad;
        if (tilt.roll - r.roll).abs() > lim || (tilt.pitch - r.pitch).abs() > lim {
            let since = *self.swing.since.get_or_insert(t);
            self.swing.run += 1;
            if self.swing.run >= TURN_PERSIST_SAMPLES {
                self.close_turn(Some(since));
            }
        } else {
            self.swing.run = 0;
            self.swing.since = None;
        }
    }

    /// Closes the open window at a turn; with `at` (the first sample of a swing), the frames
    /// from then on are the turn's, not the window's: they open the next window (and are
    /// discarded there by the usual rules if the rig was still moving).
    fn close_turn(&mut self, at: Option<f64>) {
        if !self.current.frames.is_empty() {
            let mut w = std::mem::take(&mut self.current);
            let rest = match at {
                Some(at) => {
                    let k = w.frames.partition_point(|f| f.t < at);
                    w.frames.split_off(k)
                }
                None => Vec::new(),
            };
            if w.frames.is_empty() {
                // The swing began with the window: nothing before it to publish.
                self.current = Closed {
                    frames: rest,
                    dropped: w.dropped,
                    partial: false,
                    reference: None,
                    air: None,
                };
            } else {
                w.partial = true;
                w.reference = self.gga.take();
                w.air = self.take_air();
                self.pending
                    .push_back((w, Arc::clone(&self.current_reducer)));
                self.current.frames = rest;
            }
        }
        self.swing = Swing::default();
        self.open_changed();
    }

    /// Takes the first frame of the earliest open window again, after the windows changed
    /// (a frame, a close, a turn, a window made a job): the tilt buffer's pruning reads it
    /// at every sample.
    fn open_changed(&mut self) {
        self.first_open = self
            .pending
            .front()
            .and_then(|(w, _)| w.frames.first())
            .or_else(|| self.current.frames.first())
            .map(|f| f.t);
    }

    fn frame(&mut self, source: usize, stamp: Stamp, q: [f64; 4], valid: bool) {
        self.latest_frame = self.latest_frame.max(stamp.t);
        // A turn: no valid tracker frame for `[session] turn_gap_s` (lost or silent).
        if valid && stamp.t - self.last_valid >= self.ctx.settings.session.turn_gap_s {
            self.close_turn(None);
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
            // Its frames in one allocation: as many as a window takes, or as the last one
            // had (grown one at a time, a window of 300 reallocates eight times).
            let n = match self.ctx.settings.window.length {
                WindowLength::Frames(n) => n as usize,
                WindowLength::Seconds(_) => self.last_frames,
            };
            self.current.frames.reserve(n.min(FRAMES_RESERVED_MAX));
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
        self.open_changed();
    }

    fn close(&mut self) {
        let mut w = std::mem::take(&mut self.current);
        self.last_frames = w.frames.len();
        w.reference = self.gga.take();
        w.air = self.take_air();
        self.pending
            .push_back((w, Arc::clone(&self.current_reducer)));
        self.swing = Swing::default();
    }

    /// Turns pending windows whose tilt has (or cannot any more) come in into jobs.
    #[inline]
    fn drain(&mut self, all: bool) {
        if !self.pending.is_empty() {
            self.drain_pending(all);
        }
    }

    fn drain_pending(&mut self, all: bool) {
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
        self.open_changed();
    }

    /// A ready window as a job: its tilt samples taken from the buffer, and what it reads
    /// of the clock now (so the job's output is the one an inline solve gives here).
    fn job(&mut self, w: Closed, reducer: Arc<Reducer>) -> WindowJob {
        self.window_seq += 1;
        let mut samples = Vec::new();
        if let Some((start, end)) = w.span() {
            // Tilt samples within the window, widened by half the mean frame interval.
            let half = if w.frames.len() > 1 {
                0.5 * (end - start) / (w.frames.len() - 1) as f64
            } else {
                0.5
            };
            let head = self.tilts_head;
            let live = &self.tilts[head..];
            let before = prefix_len(live, |s| s.t < start - half);
            // Samples up to the end are this window's; later windows start after them.
            let done = before + prefix_len(&live[before..], |s| s.t <= end);
            // The samples after them go on to the next window's buffer; this buffer becomes
            // the window's samples, the run before the window and any after `end + half`
            // removed in place (the window's samples are not copied).
            let rest = &self.tilts[head + done..];
            let mut next = Vec::with_capacity(self.tilts_reserve.max(rest.len()));
            next.extend_from_slice(rest);
            self.tilts_reserve = self.tilts.len() - head + self.tilts.len() / 4 + 16;
            samples = std::mem::replace(&mut self.tilts, next);
            self.tilts_head = 0;
            let skip = head + before;
            let mut i = 0;
            samples.retain(|s| {
                i += 1;
                i > skip && s.t <= end + half
            });
        }
        WindowJob::new(
            self.window_seq,
            w,
            samples,
            reducer,
            Arc::clone(&self.ctx),
            &self.clock,
        )
    }

    /// The next window ready to solve, taken out to be solved elsewhere (a worker thread):
    /// hand its [`WindowJob::solve`] result back with [`Pipeline::complete`]. Windows not
    /// taken are solved by [`Pipeline::poll_output`] itself.
    #[inline]
    pub fn take_job(&mut self) -> Option<WindowJob> {
        self.jobs.pop_front()
    }

    /// Whether a window is ready to be taken ([`Pipeline::take_job`]).
    #[inline]
    pub fn has_job(&self) -> bool {
        !self.jobs.is_empty()
    }

    /// Windows taken by [`Pipeline::take_job`] and not yet handed back.
    pub fn jobs_out(&self) -> u64 {
        self.window_seq - self.jobs.len() as u64 - self.completed
    }

    /// A solved window back: numbered and queued for [`Pipeline::poll_output`] in window
    /// order (one handed back early waits for those before it).
    pub fn complete(&mut self, done: WindowDone) {
        let (window, output) = done.into_parts();
        self.early.insert(window, output);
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

/// How many samples from the front of `q` satisfy `f` (the front's run).
fn prefix_len(q: &[Sample], f: impl Fn(&Sample) -> bool) -> usize {
    q.iter().position(|s| !f(s)).unwrap_or(q.len())
}
