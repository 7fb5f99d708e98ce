//! Recordings played as live sources: `replay = "FILE"` (or several files, a glob, `.gz`:
//! [`pipeline::recording::Files`]) with `pace = "realtime" | "fast"`.
//!
//! The files are read on a thread of their own, a chunk at a time, into a short queue (the
//! service's runtime has one thread; a gzip stream or a slow disk must not hold it): memory
//! stays flat however long the recording.
//!
//! - candump logs (CAN protocols) are paced by their own receive time stamps, which are also
//!   the receive times handed to the pipeline;
//! - raw serial captures carry no receive times: they are paced by the time stamps of the
//!   decoded frames themselves (Sagitta exposure time, NMEA time), and a frame without one
//!   takes the last time seen.
//!
//! `realtime` keeps the recorded spacing from the first record on, `"x100"` (or `100`) that
//! spacing divided by 100 (a soak of a day in 14.4 minutes); `fast` plays as fast as
//! the fusion task consumes (the source waits for room in the channel, so nothing is dropped).
//! Several recordings share a [`Watermark`]: none runs more than [`LOOKAHEAD_US`] of
//! recorded time ahead of the slowest, so a window finds its tilt however the files' read
//! and decode speeds differ (`fast`), and however long the runtime was held (at `x480` a
//! 6 ms stall is 3 s of recording, and the sources catching up would interleave at random).
//! At the end of the file the source reports `finished`; it is not replayed again.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, SystemTime};

use pipeline::recording::{Files, CHUNK};
use protocols::candump::CandumpDecoder;
use protocols::{Decoder, Observation, TimeScale};
use tokio::sync::{mpsc, watch, Notify};

use super::SourceCtx;
use crate::health::SourceState;
use pipeline::config::{Pace, ReplayFormat};

/// How far, in recorded time, a recording may run ahead of the slowest one: well
/// inside the pipeline's 2 s (`TILT_WAIT_S`: a window is solved that long after its end,
/// tilt or not) and its 10 s of tilt kept before the open window; 50 tilt samples at 100 Hz.
pub const LOOKAHEAD_US: i64 = 500_000;

/// Where each recording of the process is, in recorded time (POSIX µs): a source
/// plays a record only while it is at most [`LOOKAHEAD_US`] ahead of every other. A source
/// announces a record's time before it waits, so the slowest always may go on (no
/// deadlock); one that ends (finished, down, stopped) no longer holds the others.
#[derive(Debug)]
pub struct Watermark {
    /// Per slot: the time of the record the source plays or waits to play; `i64::MIN` before
    /// its first, [`UNTIMED`] while what it played carried no time, `i64::MAX` once ended.
    at: Mutex<Vec<i64>>,
    moved: Notify,
}

/// A slot whose records so far carried no time (a raw capture of a protocol without device
/// time, NMEA before its first dated sentence): it plays at once and holds no one.
const UNTIMED: i64 = i64::MAX - 1;

impl Watermark {
    /// A watermark for `n` recordings.
    pub fn new(n: usize) -> Arc<Self> {
        Arc::new(Watermark {
            at: Mutex::new(vec![i64::MIN; n]),
            moved: Notify::new(),
        })
    }

    fn set(&self, slot: usize, t_us: i64) {
        if let Ok(mut at) = self.at.lock() {
            if let Some(a) = at.get_mut(slot) {
                // Time stamps that go backwards play at once and do not move the mark back.
                if t_us <= *a && *a != UNTIMED {
                    return;
                }
                *a = t_us;
            }
        }
        self.moved.notify_waiters();
    }

    fn may_play(&self, slot: usize, t_us: i64) -> bool {
        let Ok(at) = self.at.lock() else {
            return true;
        };
        let slowest = at
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != slot)
            .map(|(_, a)| *a)
            .min()
            .unwrap_or(i64::MAX);
        t_us <= slowest.saturating_add(LOOKAHEAD_US)
    }

    /// Slot `slot` played a record without a time: until it has one, it holds no one.
    fn untimed(&self, slot: usize) {
        let changed = self.at.lock().is_ok_and(|mut at| {
            at.get_mut(slot)
                .filter(|a| **a == i64::MIN)
                .map(|a| *a = UNTIMED)
                .is_some()
        });
        if changed {
            self.moved.notify_waiters();
        }
    }

    /// Waits until slot `slot` may play a record at `t_us`; `false` on shutdown.
    async fn wait(&self, slot: usize, t_us: i64, shutdown: &mut watch::Receiver<bool>) -> bool {
        self.set(slot, t_us);
        loop {
            // Registered before the check, so a move between the check and the await wakes it.
            let moved = self.moved.notified();
            tokio::pin!(moved);
            moved.as_mut().enable();
            if *shutdown.borrow() {
                return false;
            }
            if self.may_play(slot, t_us) {
                return true;
            }
            tokio::select! {
                _ = &mut moved => {}
                _ = shutdown.changed() => return false,
            }
        }
    }
}

/// A recording's place in a [`Watermark`]; released when the source ends, however it ends.
#[derive(Debug)]
pub struct Slot {
    mark: Arc<Watermark>,
    slot: usize,
}

impl Slot {
    /// Slot `slot` of `mark`.
    pub fn new(mark: Arc<Watermark>, slot: usize) -> Self {
        Slot { mark, slot }
    }
}

impl Drop for Slot {
    fn drop(&mut self) {
        self.mark.set(self.slot, i64::MAX);
    }
}

/// The pacing clock: recording time → wall time, anchored at the first record (`realtime`,
/// `xN`), then the shared watermark (several recordings).
#[derive(Debug)]
struct Pacer {
    pace: Pace,
    origin: Option<(i64, tokio::time::Instant)>,
    slot: Option<Slot>,
}

/// The anchor every paced recording of the process shares: the first record any of them
/// plays, and when. Sources anchored each at its own first record would drift apart by the
/// difference of their start times (and at `x500` a millisecond of wall time is half a
/// second of data, enough to solve a window before its tilt arrives).
fn shared_origin(t_us: i64) -> (i64, tokio::time::Instant) {
    static ORIGIN: std::sync::OnceLock<(i64, tokio::time::Instant)> = std::sync::OnceLock::new();
    *ORIGIN.get_or_init(|| (t_us, tokio::time::Instant::now()))
}

impl Pacer {
    fn new(pace: Pace, slot: Option<Slot>) -> Self {
        Pacer {
            pace,
            origin: None,
            slot,
        }
    }

    /// Waits until recording time `t_us` is due, and the other recordings are near it;
    /// `false` on shutdown.
    async fn wait(&mut self, t_us: i64, ctx: &mut SourceCtx) -> bool {
        // Announced before sleeping: a source waiting out a gap in its file holds no one.
        if let Some(s) = &self.slot {
            s.mark.set(s.slot, t_us);
        }
        if !self.due(t_us, ctx).await {
            return false;
        }
        match &self.slot {
            Some(s) => s.mark.wait(s.slot, t_us, &mut ctx.shutdown).await,
            None => !ctx.stopping(),
        }
    }

    /// Waits until recording time `t_us` is due by the pace alone.
    async fn due(&mut self, t_us: i64, ctx: &mut SourceCtx) -> bool {
        if self.pace == Pace::Fast {
            return !ctx.stopping();
        }
        let (t0, w0) = *self.origin.get_or_insert_with(|| shared_origin(t_us));
        // A time stamp that goes backwards plays at once.
        let ahead = u64::try_from(t_us.saturating_sub(t0)).unwrap_or(0);
        let ahead = match self.pace {
            Pace::Times(n) => (ahead as f64 / n) as u64,
            _ => ahead,
        };
        let due = w0 + Duration::from_micros(ahead);
        let now = tokio::time::Instant::now();
        if due <= now {
            return !ctx.stopping();
        }
        ctx.sleep(due - now).await
    }
}

/// The POSIX microseconds an observation carries, if any (for pacing).
fn obs_time_us(obs: &Observation) -> Option<i64> {
    let dt = match obs {
        Observation::Attitude(a) => a.time,
        Observation::Tilt(t) => t.time,
        Observation::Time(m) => return pipeline::timefmt::mark_posix_micros(m),
        Observation::Position(_) | Observation::Air(_) => None,
    }?;
    // Only the spacing matters for pacing; TAI and GPS are brought near UTC by their
    // offsets at the time of writing (37 s, 18 s) so mixed sources stay close.
    Some(match dt.scale {
        TimeScale::Utc => dt.micros,
        TimeScale::Tai => dt.micros - 37_000_000,
        TimeScale::Gps => dt.micros - 18_000_000,
        _ => dt.micros,
    })
}

/// Chunks read ahead of the source task.
const CHUNKS_AHEAD: usize = 4;

/// Reads `files` on a thread of its own into a queue of [`CHUNKS_AHEAD`] chunks; a read
/// error ends the queue with its message. The thread stops when the queue is dropped.
fn read_ahead(mut files: Files) -> std::io::Result<mpsc::Receiver<Result<Vec<u8>, String>>> {
    let (tx, rx) = mpsc::channel(CHUNKS_AHEAD);
    std::thread::Builder::new()
        .name("replay-read".into())
        .spawn(move || loop {
            let mut buf = vec![0u8; CHUNK];
            let msg = match files.read_chunk(&mut buf) {
                Ok(0) => return,
                Ok(n) => {
                    buf.truncate(n);
                    Ok(buf)
                }
                Err(e) => Err(e.to_string()),
            };
            let last = msg.is_err();
            if tx.blocking_send(msg).is_err() || last {
                return;
            }
        })?;
    Ok(rx)
}

/// Plays a recording once, then reports `finished`. `slot`: its place among the
/// recordings of the process (`None`: plays alone).
pub async fn run(
    paths: Vec<PathBuf>,
    format: ReplayFormat,
    pace: Pace,
    can: bool,
    slot: Option<Slot>,
    mut ctx: SourceCtx,
) {
    ctx.health.set_timestamps("recording");
    let mut chunks = match Files::open(&paths).and_then(|f| {
        read_ahead(f).map_err(|error| pipeline::recording::FileError {
            path: paths.first().cloned().unwrap_or_default(),
            error,
        })
    }) {
        Ok(rx) => rx,
        Err(e) => {
            ctx.set_state(SourceState::Down, Some(e.to_string()));
            return;
        }
    };
    ctx.set_state(SourceState::Open, None);
    let candump = match format {
        ReplayFormat::Candump => true,
        ReplayFormat::Raw => false,
        ReplayFormat::Auto => can,
        ReplayFormat::Stamped => {
            ctx.set_state(
                SourceState::Down,
                Some("stamped serial recordings are played by `starfix solve`, not yet by the service".into()),
            );
            return;
        }
    };
    let mut pacer = Pacer::new(pace, slot);
    let mut lines = CandumpDecoder::new();
    let mut last_t: Option<i64> = None;
    loop {
        let buf = tokio::select! {
            r = chunks.recv() => match r {
                Some(Ok(b)) => b,
                Some(Err(e)) => {
                    ctx.set_state(SourceState::Down, Some(format!("read failed: {e}")));
                    return;
                }
                None => break,
            },
            _ = ctx.shutdown.changed() => return,
        };
        let n = buf.len();
        let chunk = buf.as_slice();
        if candump {
            let records = lines.feed(chunk);
            for rec in records {
                let t = rec.time.device_time().micros;
                if !pacer.wait(t, &mut ctx).await {
                    return;
                }
                if let protocols::candump::CanFrame::Error(e) = rec.frame {
                    ctx.health.record_can_error(|c| {
                        if e.bus_off() {
                            c.bus_off += 1;
                        }
                        if e.controller() {
                            c.controller += 1;
                        }
                        if e.class & protocols::candump::ErrorFrame::PROTOCOL != 0 {
                            c.protocol += 1;
                        }
                    });
                    continue;
                }
                let Some((id, data)) = rec.frame.data() else {
                    continue;
                };
                let obs = ctx.decoder.handle_can(id, data);
                ctx.health.record_read(
                    data.len(),
                    usize::from(obs.is_some()),
                    SystemTime::now(),
                    &ctx.decoder.stats(),
                );
                if let Some(o) = obs {
                    if !ctx.deliver_wait(o, Some(t)).await {
                        return;
                    }
                }
            }
        } else {
            let obs = ctx.decoder.feed(chunk);
            ctx.health
                .record_read(n, obs.len(), SystemTime::now(), &ctx.decoder.stats());
            for o in obs {
                let t = obs_time_us(&o).or(last_t);
                last_t = t;
                // Before the first time stamp: at once (the host clock says nothing of the
                // recording's time, and as a watermark it would hold back the others).
                if let Some(t) = t {
                    if !pacer.wait(t, &mut ctx).await {
                        return;
                    }
                } else if ctx.stopping() {
                    return;
                } else if let Some(s) = &pacer.slot {
                    s.mark.untimed(s.slot);
                }
                if !ctx.deliver_wait(o, None).await {
                    return;
                }
            }
        }
    }
    if candump {
        if let Some(rec) = lines.finish() {
            if let Some((id, data)) = rec.frame.data() {
                if let Some(o) = ctx.decoder.handle_can(id, data) {
                    let t = rec.time.device_time().micros;
                    if pacer.wait(t, &mut ctx).await {
                        let _ = ctx.deliver_wait(o, Some(t)).await;
                    }
                }
            }
        }
    }
    ctx.set_state(SourceState::Finished, None);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_recording_waits_for_the_slowest_and_one_that_ended_holds_no_one() {
        let m = Watermark::new(2);
        let (stop, rx) = watch::channel(false);
        // Slot 1 has announced nothing yet: slot 0 may not start.
        assert!(!m.may_play(0, 0));
        m.set(1, 0);
        assert!(m.may_play(0, LOOKAHEAD_US));
        assert!(!m.may_play(0, LOOKAHEAD_US + 1));
        // Slot 0 at 2 s waits until slot 1 is within the look-ahead of it.
        let waiter = {
            let (m, mut rx) = (m.clone(), rx.clone());
            tokio::spawn(async move { m.wait(0, 2_000_000, &mut rx).await })
        };
        tokio::task::yield_now().await;
        m.set(1, 2_000_000 - LOOKAHEAD_US - 1);
        tokio::task::yield_now().await;
        assert!(!waiter.is_finished());
        // A time stamp going backwards does not move the mark back.
        m.set(1, 0);
        m.set(1, 2_000_000 - LOOKAHEAD_US);
        assert!(waiter.await.expect("join"));
        // Slot 1 is now held by slot 0 (at 2 s) …
        assert!(!m.may_play(1, 2_000_000 + LOOKAHEAD_US + 1));
        // … until slot 0 ends: then it plays anything.
        drop(Slot::new(m.clone(), 0));
        assert!(m.may_play(1, i64::MAX));
        // A slot that has played only untimed records holds no one, until it has a time.
        let m = Watermark::new(2);
        m.untimed(1);
        assert!(m.may_play(0, 1_000_000_000));
        m.set(1, 0);
        assert!(!m.may_play(0, 1_000_000_000));
        // A waiter is released by shutdown, answering false.
        let m = Watermark::new(2);
        m.set(0, 0);
        let waiter = {
            let (m, mut rx) = (m.clone(), rx.clone());
            tokio::spawn(async move { m.wait(1, 10_000_000, &mut rx).await })
        };
        tokio::task::yield_now().await;
        assert!(!waiter.is_finished());
        stop.send_replace(true);
        assert!(!waiter.await.expect("join"));
    }
}
