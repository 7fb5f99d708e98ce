//! How the threads of `starfix solve` wait for each other: they poll first, yielding the
//! core between polls, for up to [`SPIN`], and only then block.
//!
//! On an otherwise idle machine a blocked wait costs more than its length: the waiting
//! thread's core goes idle (a virtual CPU halts), and the thread that ends the wait pays for
//! waking it, a system call and an interrupt to the other core. The pipeline waits so for
//! most batches of the reader, the run's longest chain. A yield is a system call and keeps the
//! core: polling took 2–6 % off the hour's wall time on the 2-core VM of
//! docs/performance.md, and did not move the output (`daemon/tests/solve/scale.rs`).
//!
//! A yield hands the core to another task on it for that task's time slice (up to ~3 ms
//! here), and the scheduler packs threads onto one virtual CPU at times. So a thread does not
//! poll while another of these threads works on its core (each notes its core while it works,
//! [`runs`]): it blocks, and the wakeup lets the scheduler place it. On a busy machine a yield
//! hands the core to another process's task; a yield that comes back after more than
//! [`LATE_YIELD`] tells so, and from then on (for the rest of the process) every wait blocks
//! at once, as the plain channels and condition variables do. That first late yield is the
//! whole price, about a millisecond a run.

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

/// The threads that wait for each other.
#[derive(Debug, Clone, Copy)]
pub(super) enum Thread {
    Reader,
    Pipeline,
    Solver,
}

/// No core: the thread waits (or has not started).
const NO_CORE: usize = usize::MAX;

/// The core each [`Thread`] works on, as it last noted ([`runs`]); [`NO_CORE`] while it waits.
static ON_CPU: [AtomicUsize; 3] = [const { AtomicUsize::new(NO_CORE) }; 3];

/// Notes the core `thread` (the caller) works on now.
pub(super) fn runs(thread: Thread) {
    ON_CPU[thread as usize].store(current_cpu(), Ordering::Relaxed);
}

/// Whether another of the threads than `me` works on the caller's core.
fn shared_with_another(me: Thread) -> bool {
    another_on(&ON_CPU, me, current_cpu())
}

/// Whether a thread other than `me` is noted in `slots` as working on core `here`.
fn another_on(slots: &[AtomicUsize; 3], me: Thread, here: usize) -> bool {
    slots
        .iter()
        .enumerate()
        .any(|(i, c)| i != me as usize && c.load(Ordering::Relaxed) == here)
}

/// The caller's core (glibc's `sched_getcpu`: the kernel's restartable-sequence area, no
/// system call); `NO_CORE - 1` where the kernel cannot tell, which matches no noted core.
/// `#[allow(unsafe_code)]` here only (the workspace denies it): a foreign call without
/// arguments, memory or preconditions. (rustix's own `sched_getcpu` reads the vDSO itself
/// and crashes under valgrind.)
#[allow(unsafe_code)]
fn current_cpu() -> usize {
    // SAFETY: `sched_getcpu` takes nothing and returns a number or -1.
    let cpu = unsafe { libc::sched_getcpu() };
    usize::try_from(cpu).unwrap_or(NO_CORE - 1)
}

/// `me` waits: the first value `poll` gives within [`SPIN`] (it is tried once, at least),
/// yielding the core between tries while no other of the threads works on this core; else
/// `block()`'s. `me` is noted as working again after.
pub(super) fn wait<T>(me: Thread, poll: impl FnMut() -> Option<T>, block: impl FnOnce() -> T) -> T {
    ON_CPU[me as usize].store(NO_CORE, Ordering::Relaxed);
    let got = poll_marking(poll, &BUSY, || shared_with_another(me)).unwrap_or_else(block);
    runs(me);
    got
}

/// [`wait`]'s polling: a late yield marks `busy`; no yield while `shared()`.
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

/// [`mpsc::Receiver::recv`] by `me`, polled first ([`wait`]).
pub(super) fn recv<T>(me: Thread, rx: &mpsc::Receiver<T>) -> Result<T, mpsc::RecvError> {
    wait(
        me,
        || match rx.try_recv() {
            Ok(v) => Some(Ok(v)),
            Err(mpsc::TryRecvError::Disconnected) => Some(Err(mpsc::RecvError)),
            Err(mpsc::TryRecvError::Empty) => None,
        },
        || rx.recv(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_value_sent_while_polling_or_after_is_received_and_a_hang_up_is_reported() {
        let (tx, rx) = mpsc::channel();
        tx.send(1).unwrap();
        assert_eq!(recv(Thread::Pipeline, &rx), Ok(1));
        // Sent after the polling has given up: the blocking receive gets it.
        let sender = std::thread::spawn(move || {
            std::thread::sleep(SPIN * 5);
            tx.send(2).unwrap();
            tx
        });
        assert_eq!(recv(Thread::Pipeline, &rx), Ok(2));
        drop(sender.join().unwrap());
        assert_eq!(recv(Thread::Pipeline, &rx), Err(mpsc::RecvError));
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
    fn a_thread_working_on_a_core_shares_it_with_the_others_and_a_waiting_one_with_none() {
        let slots = [const { AtomicUsize::new(NO_CORE) }; 3];
        slots[Thread::Solver as usize].store(5, Ordering::Relaxed);
        assert!(another_on(&slots, Thread::Reader, 5));
        assert!(another_on(&slots, Thread::Pipeline, 5));
        // Its own note is not another's; another core is not this one.
        assert!(!another_on(&slots, Thread::Solver, 5));
        assert!(!another_on(&slots, Thread::Reader, 6));
        // A core the kernel cannot tell matches no waiting thread.
        slots[Thread::Solver as usize].store(NO_CORE, Ordering::Relaxed);
        assert!(!another_on(&slots, Thread::Reader, 5));
        assert!(!another_on(&slots, Thread::Reader, NO_CORE - 1));
    }

    #[test]
    fn a_thread_is_noted_on_its_core_after_a_wait() {
        // Only this test uses the solver's slot. The thread may move to another core between
        // noting and reading (nanoseconds apart): three tries make that a vanishing cause of
        // failure.
        let noted = (0..3).any(|_| {
            assert_eq!(wait(Thread::Solver, || Some(7), || 0), 7);
            ON_CPU[Thread::Solver as usize].load(Ordering::Relaxed) == current_cpu()
        });
        assert!(noted);
    }
}
