//! The windows waiting to be solved and who solves them: the reader where it would wait for
//! the pipeline, the solver thread once a backlog builds, the pipeline thread at the end.

use std::collections::VecDeque;
use std::panic::AssertUnwindSafe;
use std::sync::{Arc, Condvar, Mutex, MutexGuard, OnceLock};

use fusion::correct::Reducer;
use pipeline::{WindowDone, WindowJob};

use super::wait::{self, Thread};

/// What a solve needs to read the whole EOP file when a window precedes the rows read
/// (`pipeline::eop::covers`).
pub(super) struct Whole {
    /// The first day read; `None`: the whole file was.
    pub(super) from: Option<i64>,
    pub(super) leaps: fusion::time::LeapTable,
    pub(super) eop: pipeline::config::Eop,
    pub(super) refraction: pipeline::config::Refraction,
}

/// A window's solve as the pipeline gets it back: its result, or why there is none.
pub(super) type Solved = Result<WindowDone, SolveFailed>;

/// Why a window has no result.
#[derive(Debug)]
pub(super) enum SolveFailed {
    /// The whole EOP file, read for a window before the rows read, is malformed.
    Eop(pipeline::eop::LoadError),
    /// The solve panicked (a bug): reported, never waited for.
    Panicked,
}

/// Windows waiting before the solver thread is woken for one: the reader solves a window
/// where it would wait for the pipeline, so on an idle machine the solver waits and the
/// pipeline keeps its core (a wakeup of the solver there is a context switch each way, and
/// they came by the hundred). The solver serves a backlog: a reader that falls behind, a core
/// another process keeps busy.
const BACKLOG: usize = 2;

/// Windows waiting to be solved, oldest first. The reader takes one where it would wait for
/// the pipeline; the solver thread takes them once [`BACKLOG`] are waiting; the pipeline
/// thread solves those still waiting at the end. A window's solve is a pure function of it
/// (its knots are its own, `fusion::correct`), so which thread solves it does not change a
/// bit of the output.
#[derive(Default)]
pub(super) struct Jobs {
    state: Mutex<JobState>,
    /// The solver waits here for a window.
    ready: Condvar,
    /// The reader waits here for a window or room for its batch.
    room: Condvar,
    /// Set before the first window is queued.
    pub(super) whole: OnceLock<Whole>,
    /// The whole EOP file's reducer, read once for whichever thread first needs it.
    full: Mutex<Option<Arc<Reducer>>>,
}

#[derive(Default)]
struct JobState {
    queue: VecDeque<WindowJob>,
    /// Batches the pipeline has taken from the reader.
    taken: u64,
    closed: bool,
    /// Who waits (a notification is a system call: made only for a waiter).
    solver_waits: bool,
    reader_waits: bool,
}

/// Closes the jobs when dropped.
pub(super) struct CloseOnDrop<'a>(pub(super) &'a Jobs);

impl Drop for CloseOnDrop<'_> {
    fn drop(&mut self) {
        self.0.close();
    }
}

/// Why the reader's wait for a window ended without one ([`Jobs::take_or_room`]).
pub(super) enum NoJob {
    /// The pipeline has taken a batch since.
    Room,
    Closed,
}

impl Jobs {
    fn lock(&self) -> MutexGuard<'_, JobState> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub(super) fn push(&self, job: WindowJob) {
        let mut q = self.lock();
        q.queue.push_back(job);
        let backlog = q.queue.len() >= BACKLOG;
        let (solver, reader) = (q.solver_waits, q.reader_waits);
        drop(q);
        if reader {
            self.room.notify_one();
        } else if solver && backlog {
            self.ready.notify_one();
        }
    }

    /// The pipeline has taken a batch from the reader.
    pub(super) fn batch_taken(&self) {
        let mut q = self.lock();
        q.taken += 1;
        let reader = q.reader_waits;
        drop(q);
        if reader {
            self.room.notify_one();
        }
    }

    /// How many batches the pipeline has taken.
    pub(super) fn taken(&self) -> u64 {
        self.lock().taken
    }

    /// The oldest waiting window, if any.
    pub(super) fn take(&self) -> Option<WindowJob> {
        self.lock().queue.pop_front()
    }

    /// For the solver: the oldest waiting window once [`BACKLOG`] are waiting, waiting for
    /// them; `None` once closed.
    pub(super) fn wait(&self) -> Option<WindowJob> {
        self.wait_for(
            Thread::Solver,
            &self.ready,
            |q| &mut q.solver_waits,
            |q| {
                if q.queue.len() >= BACKLOG {
                    return Some(q.queue.pop_front());
                }
                q.closed.then_some(None)
            },
        )
    }

    /// For the reader, whose batch found no room: the oldest waiting window, else a wait
    /// for one or (`seen` given) for the pipeline to take a batch after the `seen`th.
    pub(super) fn take_or_room(&self, seen: Option<u64>) -> Result<WindowJob, NoJob> {
        self.wait_for(
            Thread::Reader,
            &self.room,
            |q| &mut q.reader_waits,
            |q| {
                if let Some(job) = q.queue.pop_front() {
                    return Some(Ok(job));
                }
                if q.closed {
                    return Some(Err(NoJob::Closed));
                }
                seen.is_some_and(|n| n != q.taken)
                    .then_some(Err(NoJob::Room))
            },
        )
    }

    /// `me` waits ([`wait::wait`]) for the first value `ready` gives of the state: polled,
    /// then blocked on `cv` with its `waits` flag set (a notification is made only for a
    /// waiter).
    fn wait_for<T>(
        &self,
        me: Thread,
        cv: &Condvar,
        waits: fn(&mut JobState) -> &mut bool,
        ready: impl Fn(&mut JobState) -> Option<T>,
    ) -> T {
        wait::wait(
            me,
            || ready(&mut self.lock()),
            || {
                let mut q = self.lock();
                loop {
                    if let Some(r) = ready(&mut q) {
                        return r;
                    }
                    *waits(&mut q) = true;
                    q = cv.wait(q).unwrap_or_else(|e| e.into_inner());
                    *waits(&mut q) = false;
                }
            },
        )
    }

    /// No more windows will come; those waiting are dropped (after an error: at the end
    /// none is left).
    pub(super) fn close(&self) {
        let mut q = self.lock();
        q.queue.clear();
        q.closed = true;
        drop(q);
        self.ready.notify_all();
        self.room.notify_all();
    }

    /// Solves `job`, with the whole EOP file (read once, by the first thread that needs it)
    /// if it precedes the rows read. A panic is caught so that every window taken is answered.
    pub(super) fn solve(&self, job: WindowJob) -> Solved {
        std::panic::catch_unwind(AssertUnwindSafe(|| {
            let job = match (self.whole.get(), job.first_day()) {
                (Some(w), Some(d)) if !pipeline::eop::covers(w.from, d) => {
                    job.with_reducer(self.full(w)?)
                }
                _ => job,
            };
            Ok(job.solve())
        }))
        .unwrap_or(Err(SolveFailed::Panicked))
    }

    /// The whole file's reducer, read under the lock (another thread needing it waits).
    fn full(&self, w: &Whole) -> Result<Arc<Reducer>, SolveFailed> {
        let mut full = self.full.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(r) = &*full {
            return Ok(Arc::clone(r));
        }
        let r = Arc::new(
            pipeline::eop::load_with(w.leaps.clone(), &w.eop, &w.refraction)
                .map_err(SolveFailed::Eop)?,
        );
        *full = Some(Arc::clone(&r));
        Ok(r)
    }
}
