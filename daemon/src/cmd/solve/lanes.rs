//! A recording's lane that either thread of `starfix solve` may decode: the pipeline thread
//! when the merge needs its next chunk, the solver thread ahead of it while it has no window
//! to solve. Two cores then share the whole of the work; with the reading on a thread of its
//! own (three busy threads on two cores) one core stood idle for a third of the run, the
//! reader waiting on a pipeline that shared its core with the solver.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard};

use pipeline::decoders::Decode;
use pipeline::recording::{Event, FileError, FileLane, Lane};

/// Chunks decoded ahead of the merge per lane at most: one to hand on and one in hand. A
/// 64 kB chunk is ~1 300 inclinometer events (160 kB), so the lanes hold < 1 MB ahead.
const AHEAD: usize = 2;

/// One chunk's events as [`Lane::fill`] gave them, with what it returned.
#[derive(Debug)]
struct Chunk {
    events: Vec<Event>,
    read: Result<bool, FileError>,
}

#[derive(Debug)]
struct State<L> {
    lane: L,
    /// Decoded ahead, in file order.
    ready: VecDeque<Chunk>,
    /// Emptied event buffers, to be filled again.
    spare: Vec<Vec<Event>>,
    /// The lane has ended (or failed): nothing more to decode ahead.
    done: bool,
}

/// A lane (a [`FileLane`] in `starfix solve`) behind a lock, with the chunks decoded ahead of the merge. The merge
/// sees the same events in the same order whoever decoded them: a chunk is decoded under
/// the lock, and the merge takes the chunks decoded ahead before it decodes one itself.
#[derive(Debug)]
pub(super) struct SharedLane<L>(Arc<Mutex<State<L>>>);

impl<L> Clone for SharedLane<L> {
    fn clone(&self) -> Self {
        SharedLane(Arc::clone(&self.0))
    }
}

impl<L: Lane> SharedLane<L> {
    pub(super) fn new(lane: L) -> Self {
        SharedLane(Arc::new(Mutex::new(State {
            lane,
            ready: VecDeque::with_capacity(AHEAD),
            spare: Vec::with_capacity(AHEAD + 1),
            done: false,
        })))
    }

    fn lock(&self) -> MutexGuard<'_, State<L>> {
        // A panic while decoding ends the run through its thread's join; the state is
        // still the lane's.
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Decodes the lane's next chunk ahead of the merge, unless the lane is busy (the other
    /// thread has it), ended, or [`AHEAD`] chunks are waiting. Whether it did.
    pub(super) fn decode_ahead(&self) -> bool {
        let Ok(mut s) = self.0.try_lock() else {
            return false;
        };
        if s.done || s.ready.len() >= AHEAD {
            return false;
        }
        let mut events = s.spare.pop().unwrap_or_default();
        let read = s.lane.fill(&mut |e| events.push(e));
        s.done = !matches!(read, Ok(true));
        s.ready.push_back(Chunk { events, read });
        true
    }

    /// The lane itself, once no other handle is left (after the solver thread has ended).
    pub(super) fn into_inner(self) -> Option<L> {
        let state = Arc::into_inner(self.0)?;
        Some(state.into_inner().unwrap_or_else(|e| e.into_inner()).lane)
    }
}

impl<D: Decode> SharedLane<FileLane<D>> {
    /// Bytes read of the lane's files so far (the progress bar).
    pub(super) fn disk_read(&self) -> u64 {
        self.lock().lane.files.disk_read()
    }
}

impl<L: Lane> Lane for SharedLane<L> {
    fn fill(&mut self, out: &mut impl FnMut(Event)) -> Result<bool, FileError> {
        let mut s = self.lock();
        let Some(mut chunk) = s.ready.pop_front() else {
            let read = s.lane.fill(out);
            s.done = !matches!(read, Ok(true));
            return read;
        };
        chunk.events.drain(..).for_each(&mut *out);
        s.spare.push(chunk.events);
        chunk.read
    }

    fn count_late(&mut self) {
        self.lock().lane.count_late();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pipeline::recording::Merge;

    /// A lane of `n` events keyed 0, 1, 2, … µs in chunks of `per`, a read error after
    /// `fail_after` chunks if given.
    #[derive(Debug)]
    struct Counting {
        next: i64,
        n: i64,
        per: i64,
        chunks: usize,
        fail_after: Option<usize>,
    }

    impl Lane for Counting {
        fn fill(&mut self, out: &mut impl FnMut(Event)) -> Result<bool, FileError> {
            if self.fail_after == Some(self.chunks) {
                return Err(FileError {
                    path: "lane".into(),
                    error: std::io::Error::other("broken"),
                });
            }
            self.chunks += 1;
            let end = (self.next + self.per).min(self.n);
            for k in self.next..end {
                out(event(k));
            }
            self.next = end;
            Ok(self.next < self.n)
        }
    }

    fn event(k: i64) -> Event {
        Event {
            source: 0,
            receive_us: Some(k),
            obs: protocols::Observation::Time(protocols::TimeMark {
                year: 2026,
                month: 12,
                day: 24,
                second_of_day: k as f64,
                valid: true,
            }),
            key_us: k,
        }
    }

    /// Every event the merge hands on, and whether it ended in an error; `ahead` is called
    /// before each event.
    fn drain<L: Lane>(mut merge: Merge<L>, mut ahead: impl FnMut(usize)) -> (Vec<i64>, bool) {
        let mut got = Vec::new();
        for i in 0.. {
            ahead(i);
            match merge.next_event() {
                Ok(Some(e)) => got.push(e.key_us),
                Ok(None) => return (got, false),
                Err(_) => return (got, true),
            }
        }
        unreachable!()
    }

    #[test]
    fn decoding_ahead_changes_nothing_the_merge_sees() {
        let lane = |fail_after| Counting {
            next: 0,
            n: 1000,
            per: 37,
            chunks: 0,
            fail_after,
        };
        for fail_after in [None, Some(0), Some(5)] {
            // The lane read by the merge alone: the reference.
            let want = drain(Merge::with_lookahead(vec![lane(fail_after)], 10), |_| {});
            assert_eq!(want.1, fail_after.is_some());
            // Decoded ahead before every event, every 7th, or never.
            for every in [1usize, 7, usize::MAX] {
                let shared = SharedLane::new(lane(fail_after));
                let handle = shared.clone();
                let got = drain(Merge::with_lookahead(vec![shared], 10), |i| {
                    if i % every == 0 {
                        while handle.decode_ahead() {}
                    }
                });
                assert_eq!(got, want, "ahead every {every}, failing {fail_after:?}");
            }
        }
    }
}
