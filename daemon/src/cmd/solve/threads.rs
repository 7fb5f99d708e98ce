//! `starfix solve` on two threads: this one reads, merges and runs the pipeline; a second
//! one reads the EOP rows the run needs, then solves each closed window
//! ([`WindowJob::solve`], a pure function of the job), handed back in order. Whichever of
//! the two has nothing else to do decodes the recordings ahead of the merge
//! ([`SharedLane`]), so both cores stay busy whichever side is the slower: the output is
//! byte for byte the serial one (`--serial`; `daemon/tests/solve/scale.rs`).

use std::io::Write;
use std::sync::mpsc::{self, Receiver, SyncSender, TryRecvError};

use pipeline::config::{Config, Eop, Refraction};
use pipeline::decoders::SourceDecoder;
use pipeline::eop::LoadError;
use pipeline::recording::{self, FileLane, Merge};
use pipeline::{Pipeline, Settings, WindowDone, WindowJob};

use super::lanes::SharedLane;
use super::Out;

/// A lane of `starfix solve` on either thread.
type Shared = SharedLane<FileLane<SourceDecoder>>;

/// Events taken from the merge at a time, between polls of the solved windows and the
/// progress bar (a poll per event would cost more than the pipeline's bookkeeping of it).
const BATCH: usize = 1024;

/// Windows in flight to the solver at most (each is a window's frames and samples, a few
/// tens of kB); both queues hold this many, the most ever sent and not yet back, so neither
/// side waits on a full queue while the other waits on it.
const JOBS_IN_FLIGHT: usize = 4;

/// What the solver thread is told: the lanes once the recordings are open (to decode ahead
/// when it has no window to solve), then the first event's day (the EOP rows from a year
/// before it are read; `None`: the whole file).
enum Start {
    Lanes(Vec<Shared>),
    FirstDay(Option<i64>),
}

/// The reducer of the rows read, and the first day read (`None`: the whole file).
type Loaded = (fusion::correct::Reducer, Option<i64>);

/// What the caller gets back: the pipeline (its counters), the lanes (theirs), and what
/// failed, as [`super::run`] reports it (an EOP error before a recording's).
pub(super) struct Done {
    pub(super) pipeline: Pipeline,
    pub(super) lanes: Vec<FileLane<SourceDecoder>>,
}

/// Errors of the threaded run, in the order they are reported.
pub(super) enum Failure {
    /// The EOP file (or the leap seconds) could not be read.
    Eop(LoadError),
    /// The recordings could not be opened.
    Open(pipeline::ConfigError),
    /// A recording could not be read.
    Read(recording::LaneError),
    /// Anything else (output, a thread that stopped).
    Other(anyhow::Error),
}

impl From<std::io::Error> for Failure {
    fn from(e: std::io::Error) -> Self {
        Failure::Other(e.into())
    }
}

/// Runs the whole of `starfix solve` but its report: `cfg`'s recordings through the
/// pipeline, every output to `w`.
pub(super) fn run<W: Write>(
    cfg: &Config,
    leaps: &fusion::time::LeapTable,
    eop: &Eop,
    w: &mut Out<W>,
    bar: &dyn Fn(u64) -> indicatif::ProgressBar,
) -> Result<(Done, indicatif::ProgressBar), Failure> {
    std::thread::scope(|s| {
        let (start_tx, start_rx) = mpsc::sync_channel::<Start>(2);
        let (loaded_tx, loaded_rx) = mpsc::sync_channel::<Result<Loaded, LoadError>>(1);
        let (job_tx, job_rx) = mpsc::sync_channel::<WindowJob>(JOBS_IN_FLIGHT);
        let (done_tx, done_rx) = mpsc::sync_channel::<WindowDone>(JOBS_IN_FLIGHT);
        let worker = {
            let (leaps, refraction) = (leaps.clone(), cfg.refraction);
            std::thread::Builder::new()
                .name("solve".into())
                .spawn_scoped(s, move || {
                    solver(leaps, eop, refraction, start_rx, loaded_tx, job_rx, done_tx)
                })?
        };
        let joined = |worker: std::thread::ScopedJoinHandle<'_, Result<(), LoadError>>| {
            match worker.join() {
                Err(_) => Err(Failure::Other(anyhow::anyhow!(
                    "the solver thread panicked"
                ))),
                // The whole EOP file, read for a window before the rows read, is malformed.
                Ok(Err(e)) => Err(Failure::Eop(e)),
                Ok(Ok(())) => Ok(()),
            }
        };
        // A bad EOP file is reported before a bad recording, as on the serial path.
        let merge = match recording::open_sources(cfg, leaps) {
            Ok(m) => m,
            Err(e) => {
                drop(start_tx);
                if let Ok(Err(eop)) = loaded_rx.recv() {
                    return Err(Failure::Eop(eop));
                }
                drop(job_tx);
                joined(worker)?;
                return Err(Failure::Open(e));
            }
        };
        let bar = bar(merge.lanes().map(|l| l.files.disk_size()).sum());
        let lanes: Vec<Shared> = merge
            .into_lanes()
            .into_iter()
            .map(SharedLane::new)
            .collect();
        let mut merge = Merge::new(lanes.clone());
        // The first event is read here, every lane's first chunk decoded (the solver thread
        // decodes some of them meanwhile); its day tells the solver thread which EOP rows to
        // read (the key's day: 37 s do not matter to a margin of a year).
        let _ = start_tx.send(Start::Lanes(lanes.clone()));
        let lead = merge.next_event();
        let first_mjd = lead
            .as_ref()
            .ok()
            .and_then(|e| e.as_ref())
            .map(|e| e.key_day());
        let _ = start_tx.send(Start::FirstDay(first_mjd));
        // While the rows are parsed, the recordings are decoded ahead here.
        let loaded = loop {
            match loaded_rx.try_recv() {
                Ok(l) => break Some(l),
                Err(TryRecvError::Disconnected) => break None,
                Err(TryRecvError::Empty) if lanes.iter().any(Shared::decode_ahead) => {}
                Err(TryRecvError::Empty) => break loaded_rx.recv().ok(),
            }
        };
        let settings = Settings::from_config(cfg);
        let mut p = match loaded {
            Some(Ok((reducer, _))) => Pipeline::new(reducer, settings.clone()),
            Some(Err(e)) => return Err(Failure::Eop(e)),
            None => {
                joined(worker)?;
                return Err(Failure::Other(anyhow::anyhow!("the solver thread stopped")));
            }
        };
        let mut q = Queue {
            job_tx: Some(job_tx),
            done_rx,
            in_flight: 0,
            lanes: &lanes,
        };
        let result = match lead {
            Err(e) => Err(Failure::Read(e)),
            Ok(lead) => feed(&mut p, &mut merge, lead, &settings, &mut q, w, &bar),
        };
        // The solver ends when the last job is taken; its results follow in order.
        q.job_tx = None;
        let drained = (|| -> std::io::Result<()> {
            while let Ok(d) = q.done_rx.recv() {
                p.complete(d);
                while let Some(o) = p.poll_output() {
                    w.write(&o)?;
                }
            }
            Ok(())
        })();
        joined(worker)?;
        result?;
        drained?;
        drop(q);
        drop(lanes);
        let lanes = merge
            .into_lanes()
            .into_iter()
            .map(|l| l.into_inner())
            .collect::<Option<Vec<_>>>()
            .ok_or_else(|| Failure::Other(anyhow::anyhow!("a lane is still shared")))?;
        Ok((Done { pipeline: p, lanes }, bar))
    })
}

/// The pipeline's end of the solver's queues.
struct Queue<'a> {
    job_tx: Option<SyncSender<WindowJob>>,
    done_rx: Receiver<WindowDone>,
    in_flight: usize,
    lanes: &'a [Shared],
}

impl Queue<'_> {
    /// Every closed window to the solver; at the limit, the recordings are decoded ahead
    /// here until a window comes back.
    fn send(&mut self, p: &mut Pipeline) -> Result<(), Failure> {
        let stopped = || Failure::Other(anyhow::anyhow!("the solver thread stopped"));
        while let Some(job) = p.take_job() {
            while self.in_flight >= JOBS_IN_FLIGHT {
                let d = loop {
                    match self.done_rx.try_recv() {
                        Ok(d) => break d,
                        Err(TryRecvError::Disconnected) => return Err(stopped()),
                        Err(TryRecvError::Empty) if self.lanes.iter().any(Shared::decode_ahead) => {
                        }
                        Err(TryRecvError::Empty) => {
                            break self.done_rx.recv().map_err(|_| stopped())?
                        }
                    }
                };
                p.complete(d);
                self.in_flight -= 1;
            }
            let tx = self.job_tx.as_ref().ok_or_else(stopped)?;
            tx.send(job).map_err(|_| stopped())?;
            self.in_flight += 1;
        }
        Ok(())
    }

    /// The windows solved so far, without waiting.
    fn collect(&mut self, p: &mut Pipeline) {
        while let Ok(d) = self.done_rx.try_recv() {
            p.complete(d);
            self.in_flight -= 1;
        }
    }
}

/// The merged events (`lead` first) through the pipeline, closed windows to the solver,
/// outputs to `w` as they come back.
fn feed<W: Write>(
    p: &mut Pipeline,
    merge: &mut Merge<Shared>,
    lead: Option<recording::Event>,
    settings: &Settings,
    q: &mut Queue<'_>,
    w: &mut Out<W>,
    bar: &indicatif::ProgressBar,
) -> Result<(), Failure> {
    let mut inputs = settings.inputs();
    let mut failed = None;
    let mut handle = |p: &mut Pipeline, q: &mut Queue<'_>, w: &mut Out<W>, e: recording::Event| {
        let input = inputs.input(e.source, e.obs);
        p.handle_input_ref(e.source, e.receive_us, &input);
        if p.has_job() {
            q.send(p)?;
            while let Some(o) = p.poll_output() {
                w.write(&o)?;
            }
        }
        Ok::<(), Failure>(())
    };
    if let Some(e) = lead {
        handle(p, q, w, e)?;
    }
    loop {
        let mut n = 0usize;
        let read = merge.next_events(BATCH, |e| {
            n += 1;
            if failed.is_none() {
                failed = handle(p, q, w, e).err();
            }
        });
        if let Some(f) = failed.take() {
            return Err(f);
        }
        read.map_err(Failure::Read)?;
        // Outputs come only from windows handed back (`complete`, in `send` and `collect`):
        // polled after those, not after every event.
        q.collect(p);
        while let Some(o) = p.poll_output() {
            w.write(&o)?;
        }
        if !bar.is_hidden() {
            bar.set_position(q.lanes.iter().map(Shared::disk_read).sum());
        }
        if n < BATCH {
            break;
        }
    }
    p.finish();
    q.send(p)
}

/// The solver thread: the EOP rows from a year before the first event (the whole file
/// without one), then every window sent, solved in order; with no window waiting, the
/// recordings decoded ahead of the merge.
fn solver(
    leaps: fusion::time::LeapTable,
    eop: &Eop,
    refraction: Refraction,
    start: Receiver<Start>,
    loaded: SyncSender<Result<Loaded, LoadError>>,
    jobs: Receiver<WindowJob>,
    done: SyncSender<WindowDone>,
) -> Result<(), LoadError> {
    // No lanes (the recordings could not be opened): the whole file is read, to report a
    // bad one first.
    let mut lanes = Vec::new();
    let first_mjd = loop {
        let next = match start.try_recv() {
            Err(TryRecvError::Empty) if lanes.iter().any(Shared::decode_ahead) => continue,
            Err(TryRecvError::Empty) => start.recv().ok(),
            r => r.ok(),
        };
        match next {
            Some(Start::Lanes(l)) => lanes = l,
            Some(Start::FirstDay(d)) => break d,
            None => break None,
        }
    };
    let rows = pipeline::eop::load_from(leaps.clone(), eop, &refraction, first_mjd);
    let from = match &rows {
        Ok((_, from)) => *from,
        Err(_) => {
            let _ = loaded.send(rows);
            return Ok(());
        }
    };
    if loaded.send(rows).is_err() {
        return Ok(());
    }
    // A window before the rows read is solved with the whole file, read then.
    let mut full: Option<std::sync::Arc<fusion::correct::Reducer>> = None;
    loop {
        let job = match jobs.try_recv() {
            Ok(job) => job,
            Err(TryRecvError::Disconnected) => return Ok(()),
            Err(TryRecvError::Empty) if lanes.iter().any(Shared::decode_ahead) => continue,
            Err(TryRecvError::Empty) => match jobs.recv() {
                Ok(job) => job,
                Err(_) => return Ok(()),
            },
        };
        let job = match job.first_day() {
            Some(d) if !pipeline::eop::covers(from, d) => {
                let r = match &full {
                    Some(r) => std::sync::Arc::clone(r),
                    None => {
                        let r = std::sync::Arc::new(pipeline::eop::load_with(
                            leaps.clone(),
                            eop,
                            &refraction,
                        )?);
                        full = Some(std::sync::Arc::clone(&r));
                        r
                    }
                };
                job.with_reducer(r)
            }
            _ => job,
        };
        if done.send(job.solve()).is_err() {
            return Ok(());
        }
    }
}
