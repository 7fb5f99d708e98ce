//! How the threads of `starfix solve` wait for each other: they poll first, yielding the
//! core between polls, for up to [`SPIN`], and only then block.
//!
//! On an otherwise idle machine a blocked wait costs more than its length: the waiting
//! thread's core goes idle (a virtual CPU halts), and the thread that ends the wait pays for
//! waking it, a system call and an interrupt to the other core. The pipeline waits so for
//! most batches of the reader, the run's longest chain. A yield is a system call and keeps the
//! core: polling took 5–6 % off the hour's wall time on the 2-core VM of
//! docs/performance.md, and did not move the output (`daemon/tests/solve/scale.rs`).
//!
//! A yield hands the core to another task on it for that task's time slice (up to ~3 ms
//! here). So a thread never polls while the thread it waits for runs on its own core (each
//! thread notes its core, [`runs`]; the scheduler packs threads onto one virtual CPU at
//! times): it blocks, and the wakeup lets the scheduler place it elsewhere. On a busy machine
//! a yield hands the core to the other process's task. A yield that comes back late, after more than [`LATE_YIELD`], tells so: from then
//! on (for the rest of the process) every wait blocks at once, as the plain channels and
//! condition variables do. That first late yield is the whole price, about a millisecond a
//! run.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// The longest a thread polls before it blocks: about two of the reader's batches (1024
/// events take it ~90 µs).
pub(super) const SPIN: Duration = Duration::from_micros(200);

/// A yield that takes longer came back after another process's task ran: a window's solve,
/// the longest our own threads run, is 0.1–0.6 ms; another task holds the core for its
/// time slice (≥ 1 ms on 2 cores).
const LATE_YIELD: Duration = Duration::from_millis(1);

/// Set once a yield came back late: waits block at once from then on.
static BUSY: AtomicBool = AtomicBool::new(false);

/// The threads that end each other's waits.
#[derive(Debug, Clone, Copy)]
pub(super) enum Thread {
    Reader,
    Pipeline,
    Solver,
}

/// The core each [`Thread`] last noted ([`runs`]); `usize::MAX`: none yet.
static ON_CPU: [AtomicUsize; 3] = [const { AtomicUsize::new(usize::MAX) }; 3];

/// Notes the core `thread` (the caller) runs on now.
pub(super) fn runs(thread: Thread) {
    ON_CPU[thread as usize].store(current_cpu(), Ordering::Relaxed);
}

/// Whether `thread` last ran on the caller's core.
fn shares_core(thread: Thread) -> bool {
    ON_CPU[thread as usize].load(Ordering::Relaxed) == current_cpu()
}

/// The caller's core (glibc's `sched_getcpu`: the kernel's restartable-sequence area, no
/// system call); `usize::MAX - 1` where the kernel cannot tell, which matches no noted core.
/// `#[allow(unsafe_code)]` here only (the workspace denies it): a foreign call without
/// arguments, memory or preconditions. (rustix's own `sched_getcpu` reads the vDSO itself
/// and crashes under valgrind.)
#[allow(unsafe_code)]
fn current_cpu() -> usize {
    // SAFETY: `sched_getcpu` takes nothing and returns a number or -1.
    let cpu = unsafe { libc::sched_getcpu() };
    usize::try_from(cpu).unwrap_or(usize::MAX - 1)
}

/// The first value `poll` gives within [`SPIN`], yielding the core between tries (it is
/// tried once, at least) while `waits_for` runs on another core; `None`: the caller blocks.
pub(super) fn poll<T>(waits_for: Thread, poll: impl FnMut() -> Option<T>) -> Option<T> {
    poll_marking(poll, &BUSY, || shares_core(waits_for))
}

/// [`poll`], a late yield marking `busy`; no yield while `shared()`.
fn poll_marking<T>(
    mut poll: impl FnMut() -> Option<T>,
    busy: &AtomicBool,
    shared: impl Fn() -> bool,
) -> Option<T> {
    if let Some(v) = poll() {
        return Some(v);
    }
    let start = Instant::now();
    let mut before = start;
    while !busy.load(Ordering::Relaxed) && !shared() {
        std::thread::yield_now();
        let now = Instant::now();
        if now - before > LATE_YIELD {
            busy.store(true, Ordering::Relaxed);
        }
        if let Some(v) = poll() {
            return Some(v);
        }
        if now - start >= SPIN {
            break;
        }
        before = now;
    }
    None
}

/// [`mpsc::Receiver::recv`] of what `sender` sends, polled first ([`poll`]).
pub(super) fn recv<T>(sender: Thread, rx: &mpsc::Receiver<T>) -> Result<T, mpsc::RecvError> {
    let polled = poll(sender, || match rx.try_recv() {
        Ok(v) => Some(Ok(v)),
        Err(mpsc::TryRecvError::Disconnected) => Some(Err(mpsc::RecvError)),
        Err(mpsc::TryRecvError::Empty) => None,
    });
    polled.unwrap_or_else(|| rx.recv())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_value_sent_while_polling_or_after_is_received_and_a_hang_up_is_reported() {
        let (tx, rx) = mpsc::channel();
        tx.send(1).unwrap();
        assert_eq!(recv(Thread::Reader, &rx), Ok(1));
        // Sent after the polling has given up: the blocking receive gets it.
        let sender = std::thread::spawn(move || {
            std::thread::sleep(SPIN * 5);
            tx.send(2).unwrap();
            tx
        });
        assert_eq!(recv(Thread::Reader, &rx), Ok(2));
        drop(sender.join().unwrap());
        assert_eq!(recv(Thread::Reader, &rx), Err(mpsc::RecvError));
    }

    #[test]
    fn polling_gives_the_first_value_gives_up_after_the_budget_and_stops_once_busy() {
        let idle = AtomicBool::new(false);
        let mut tries = 0;
        let third = poll_marking(
            || {
                tries += 1;
                (tries == 3).then_some(tries)
            },
            &idle,
            || false,
        );
        // Unless this machine made a yield late (then the second try never came).
        if !idle.load(Ordering::Relaxed) {
            assert_eq!(third, Some(3));
        }
        let start = Instant::now();
        assert_eq!(poll_marking(|| None::<()>, &idle, || false), None);
        assert!(start.elapsed() >= SPIN || idle.load(Ordering::Relaxed));
        // Busy, or the awaited thread on this core: one try, no polling, nothing marked.
        let never = |busy: &AtomicBool, shared: bool| {
            let mut tries = 0;
            let got = poll_marking(
                || {
                    tries += 1;
                    None::<()>
                },
                busy,
                || shared,
            );
            (got, tries)
        };
        assert_eq!(never(&AtomicBool::new(true), false), (None, 1));
        let fresh = AtomicBool::new(false);
        assert_eq!(never(&fresh, true), (None, 1));
        assert!(!fresh.load(Ordering::Relaxed));
    }

    #[test]
    fn a_thread_noted_on_this_core_shares_it() {
        runs(Thread::Solver);
        // The thread may move to another core between noting and asking (nanoseconds apart):
        // three tries make that a vanishing cause of failure.
        let shared = (0..3).any(|_| {
            runs(Thread::Solver);
            shares_core(Thread::Solver)
        });
        assert!(shared);
    }
}
