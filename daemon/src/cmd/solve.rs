//! `starfix solve`: every source read from its `replay` recording, merged in time order,
//! through the same decoders and pipeline as the service; fixes on stdout.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::mpsc;

use pipeline::config::Config;
use pipeline::decoders::SourceDecoder;
use pipeline::fixout::{Format, Writer};
use pipeline::recording;
use pipeline::session::{SessionSettings, SessionState, WindowRecord};
use pipeline::ConfigError;
use pipeline::{Pipeline, Settings};

mod jobs;
mod wait;
use jobs::{CloseOnDrop, Jobs, NoJob, SolveFailed, Solved, Whole};
use wait::Thread;

/// Arguments of `starfix solve`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Rig configuration (TOML): `[eop]`, `[mount]`, and every `[[source]]` with `replay`.
    #[arg(long)]
    pub config: PathBuf,
    /// Output format: NDJSON (FIX and WINDOW objects), CSV or GeoJSON (fixes only).
    #[arg(long, value_enum, default_value_t = OutputFormat::Ndjson)]
    pub format: OutputFormat,
    /// No progress bar and no summary on stderr.
    #[arg(long, short)]
    pub quiet: bool,
    /// Solve the windows on the reading thread (by default a second thread solves them
    /// while reading goes on; the output is the same).
    #[arg(long)]
    pub serial: bool,
}

/// `--format`: the command line's names of [`Format`] (the pipeline crate knows no clap).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum OutputFormat {
    /// One JSON object per line (FIX and WINDOW).
    Ndjson,
    /// One row per fix, with a header.
    Csv,
    /// A GeoJSON FeatureCollection of the fixes (points at lon, lat).
    Geojson,
}

impl From<OutputFormat> for Format {
    fn from(f: OutputFormat) -> Format {
        match f {
            OutputFormat::Ndjson => Format::Ndjson,
            OutputFormat::Csv => Format::Csv,
            OutputFormat::Geojson => Format::Geojson,
        }
    }
}

/// Runs `starfix solve`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    keep_freed_memory();
    let cfg = Config::load(&args.config)?;
    cfg.for_solve()?;
    let file = cfg.file.display().to_string();
    let eop = cfg.need_eop()?;
    let cfg_error = |e: pipeline::eop::LoadError| e.into_config_error(&cfg);
    // The leap seconds are all the recordings' time keys need; the EOP file (a parse of some
    // milliseconds) is read on a thread of its own while reading starts.
    let leaps = pipeline::eop::load_leaps(eop).map_err(cfg_error)?;
    // The total is the recordings' size on disk: a `stat` per file, taken only for a bar
    // that is drawn.
    let bar = |total: &dyn Fn() -> u64| {
        let bar = if args.quiet || !std::io::stderr().is_terminal() {
            indicatif::ProgressBar::hidden()
        } else {
            indicatif::ProgressBar::new(total())
        };
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} reading {bytes}/{total_bytes} [{bar:30}] {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar
    };
    let stdout = std::io::stdout().lock();
    // Every FIX feeds the session; its SESSION is printed once, after the last FIX.
    let mut w = Out {
        writer: Writer::new(std::io::BufWriter::new(stdout), args.format.into()),
        session: SessionState::new(SessionSettings::from_config(&cfg)),
    };
    let read_error = |e: recording::LaneError| ConfigError {
        file: file.clone(),
        key: format!("source[{}].replay", e.source),
        reason: e.error.to_string(),
    };
    let (p, events, bar) = if args.serial {
        let reducer =
            pipeline::eop::load_with(leaps.clone(), eop, &cfg.refraction).map_err(cfg_error)?;
        // Every recording opened (a missing file is exit 78 before anything is read), read
        // as one time-ordered stream, a chunk at a time: memory does not grow with the length.
        let mut events = recording::open_sources(&cfg, &leaps)?;
        let bar = bar(&|| events.lanes().map(|l| l.files.disk_size()).sum());
        let mut p = Pipeline::new(reducer, Settings::from_config(&cfg));
        let mut n = 0u32;
        while let Some(e) = events.next_event().map_err(read_error)? {
            p.handle_observation(e.source, e.receive_us, e.obs);
            w.drain(&mut p)?;
            n = progress(&bar, &events, n);
        }
        p.finish();
        w.drain(&mut p)?;
        (p, events, bar)
    } else {
        // The windows waiting to be solved: outlives the threads that take them.
        let jobs = Jobs::default();
        std::thread::scope(|s| -> anyhow::Result<_> {
            // The EOP rows from a year before the first event on (`pipeline::eop::load_from`):
            // the reader sends that event's day; without one (no event, a read error, a
            // recording that cannot be opened) the whole file is read.
            let (first_tx, first_rx) = mpsc::sync_channel::<i64>(1);
            let (l, refraction) = (&leaps, &cfg.refraction);
            let loading = std::thread::Builder::new()
                .name("eop".into())
                .spawn_scoped(s, move || {
                    let first_mjd = first_rx.recv().ok();
                    pipeline::eop::load_from(l.clone(), eop, refraction, first_mjd)
                })?;
            type Loaded = (fusion::correct::Reducer, Option<i64>);
            type Loading<'a> =
                std::thread::ScopedJoinHandle<'a, Result<Loaded, pipeline::eop::LoadError>>;
            let reducer = |loading: Loading<'_>| -> anyhow::Result<Loaded> {
                loading
                    .join()
                    .map_err(|_| anyhow::anyhow!("the EOP loading thread panicked"))?
                    .map_err(|e| cfg_error(e).into())
            };
            // A bad EOP file is reported before a bad recording, as on the serial path.
            let events = match recording::open_sources(&cfg, &leaps) {
                Ok(events) => events,
                Err(e) => {
                    drop(first_tx);
                    reducer(loading)?;
                    return Err(e.into());
                }
            };
            let bar = bar(&|| events.lanes().map(|l| l.files.disk_size()).sum());
            let settings = Settings::from_config(&cfg);
            // The windows' results (the reader solves waiting ones too where it would wait
            // for the pipeline).
            let (done_tx, done_rx) = mpsc::sync_channel::<Solved>(JOBS_IN_FLIGHT);
            let (batches, reader) = read_on_worker(
                s,
                events,
                settings.clone(),
                bar.clone(),
                first_tx,
                (&jobs, done_tx.clone()),
            )?;
            // However this scope is left (a panic too), the reader stops waiting for windows.
            let closed = CloseOnDrop(&jobs);
            let (mut p, from) = match reducer(loading) {
                Ok((r, from)) => (Pipeline::new(r, settings), from),
                Err(e) => {
                    // The reader may wait for room or a window: it stops once both are gone.
                    drop(batches);
                    drop(closed);
                    let _ = reader.join();
                    return Err(e);
                }
            };
            // A window before the rows read is solved with the whole file, read then. Set
            // before the first window is queued: whoever takes one finds it.
            let _ = jobs.whole.set(Whole {
                from,
                leaps: leaps.clone(),
                eop: eop.clone(),
                refraction: cfg.refraction,
            });
            let solved = solve_on_worker(
                &mut p,
                &batches,
                &mut w,
                &read_error,
                &jobs,
                done_tx,
                done_rx,
            )
            .map_err(|e| match e.downcast::<pipeline::eop::LoadError>() {
                Ok(e) => cfg_error(e).into(),
                Err(e) => e,
            });
            // The reader stops at its next batch once `batches` is gone.
            drop(batches);
            let events = reader
                .join()
                .map_err(|_| anyhow::anyhow!("the reading thread panicked"))?;
            solved?;
            Ok((p, events, bar))
        })?
    };
    bar.finish_and_clear();
    if let Some(s) = w.session.current() {
        w.writer.write_session(s)?;
    } else if let Some(why) = w.session.why_no_session() {
        // Never silence: a user who expected a SESSION learns why there is none.
        eprintln!("starfix solve: no SESSION: {why}");
    }
    w.writer.finish()?;

    if !args.quiet {
        let c = p.counters();
        eprintln!(
            "starfix solve: {} fixes, {} windows discarded",
            c.fixes, c.discarded
        );
        for (i, lane) in events.lanes().enumerate() {
            let s = &cfg.sources[i];
            let st = lane.stream.stats();
            let d = lane.stream.decoder().stats();
            eprintln!(
                "  {}: {} ({}), {} frames decoded, {} dropped by the decoder as errors, \
                 {} ignored (valid, not for this source), {} untimed{}",
                s.name,
                s.protocol,
                st.format.unwrap_or("?"),
                d.frames,
                d.errors(),
                d.ignored,
                st.untimed + c.untimed.get(i).copied().unwrap_or(0),
                if st.late > 0 {
                    format!(", {} out of order beyond the look-ahead", st.late)
                } else {
                    String::new()
                }
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// glibc hands the top of a heap back to the kernel once 128 kB of it are free (its trim
/// threshold), and the next allocation there faults the pages in again, each a fresh page
/// (~1.6 µs on the VM of docs/performance.md): a window's tilt buffer, freed on the thread that
/// solved it, a batch. What `starfix solve` holds does not grow with the recording, so it keeps
/// what it frees until it exits: ~150 page faults fewer an hour, up to 3 % of its wall time
/// (more in the VM's slow minutes, where a fault costs more).
/// `#[allow(unsafe_code)]` here only (the workspace denies it): a foreign call that sets one
/// parameter of the allocator.
#[allow(unsafe_code)]
fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: `mallopt` takes two integers and changes nothing but when free memory is
    // returned; no allocation is in progress on another thread (none is running yet).
    unsafe {
        libc::mallopt(libc::M_TRIM_THRESHOLD, 1 << 30);
    }
}

/// Moves the progress bar every 4096 events (reading the position costs little, drawing
/// does; the bar rate-limits its own drawing).
fn progress(bar: &indicatif::ProgressBar, events: &Events, n: u32) -> u32 {
    if n.is_multiple_of(4096) && !bar.is_hidden() {
        bar.set_position(events.lanes().map(|l| l.files.disk_read()).sum());
    }
    n.wrapping_add(1)
}

/// The output: every object written, every FIX joining the session.
struct Out<W: std::io::Write> {
    writer: Writer<W>,
    session: SessionState,
}

impl<W: std::io::Write> Out<W> {
    fn write(&mut self, o: &pipeline::fixout::Output) -> std::io::Result<()> {
        if let pipeline::fixout::Output::Fix(f) = o {
            self.session.handle_fix(WindowRecord::from_fix(f));
        }
        self.writer.write(o)
    }

    /// Writes every output `p` has ready.
    fn drain(&mut self, p: &mut Pipeline) -> std::io::Result<()> {
        while let Some(o) = p.poll_output() {
            self.write(&o)?;
        }
        Ok(())
    }
}

/// The merged recordings of `starfix solve`.
type Events = recording::Merge<recording::FileLane<SourceDecoder>>;

/// Events handed from the reading thread to the pipeline at a time: a channel operation per
/// event would cost more than the event.
const BATCH: usize = 1024;

/// An event as the reading thread hands it on: made ready for the pipeline
/// ([`Settings::input`]: an inclinometer sample's trigonometry done there, 21 M of the
/// pipeline thread's 76 M instructions an hour; 6 % off the hour's wall time and 10 % off
/// twelve hours', docs/performance.md).
struct Item {
    source: usize,
    receive_us: Option<i64>,
    input: pipeline::Input,
}

/// Batches in flight from the reader at most: enough for the reader to go on through the
/// millisecond or two the EOP parse takes before the pipeline can start, few enough that they
/// stay in the L2 cache (a batch is 120 kB; sixteen of them cost 800 page faults more than
/// the serial path and spilled the cache). Emptied batches go back to the reader to be
/// filled again: a fresh one per batch was a page fault per 4 kB (above glibc's mmap
/// threshold), freed on the other thread's arena.
const BATCHES_IN_FLIGHT: usize = 4;

/// What the reading thread hands on: a batch of events in time order, or the read error
/// that ended it.
type Batch = Result<Vec<Item>, recording::LaneError>;

/// Reads, decodes and merges the recordings on a thread of their own, handing on batches
/// of [`BATCH`] events made ready for the pipeline ([`Item`]) and solving waiting windows
/// where it would wait ([`hand_on`]) and after the recordings end; the thread gives the merge
/// back (its counters) once no window will come or the pipeline is gone.
fn read_on_worker<'scope>(
    s: &'scope std::thread::Scope<'scope, '_>,
    mut events: Events,
    settings: Settings,
    bar: indicatif::ProgressBar,
    first: mpsc::SyncSender<i64>,
    (jobs, done): (&'scope Jobs, mpsc::SyncSender<Solved>),
) -> std::io::Result<(Batches, std::thread::ScopedJoinHandle<'scope, Events>)> {
    let (tx, rx) = mpsc::sync_channel::<Batch>(BATCHES_IN_FLIGHT);
    let (empty_tx, empty_rx) = mpsc::channel::<Vec<Item>>();
    let reader = std::thread::Builder::new()
        .name("read".into())
        .spawn_scoped(s, move || {
            wait::runs(Thread::Reader);
            let mut inputs = settings.inputs();
            let mut item = |e: recording::Event| Item {
                source: e.source,
                receive_us: e.receive_us,
                input: inputs.input(e.source, e.obs),
            };
            // The first event is read here: its day tells the EOP loader which rows to read
            // (the key's day: 37 s do not matter to a margin of a year). Without one the
            // loader reads the whole file. Outside the loop: a test per event cost 5 M
            // instructions an hour (callgrind).
            let (mut lead, mut end) = match events.next_event() {
                Ok(Some(e)) => {
                    let _ = first.send(e.key_day());
                    (Some(e), None)
                }
                Ok(None) => (None, Some(Ok(()))),
                Err(e) => (None, Some(Err(e))),
            };
            drop(first);
            loop {
                let mut batch = empty_rx
                    .try_recv()
                    .unwrap_or_else(|_| Vec::with_capacity(BATCH));
                if let Some(e) = lead.take() {
                    batch.push(item(e));
                }
                // The merge hands a batch's events on in one call (`Merge::next_events`):
                // fewer than asked for only at the end.
                let end = end.take().or_else(|| {
                    let room = BATCH - batch.len();
                    let read = events.next_events(room, |e| batch.push(item(e)));
                    if !bar.is_hidden() {
                        bar.set_position(events.lanes().map(|l| l.files.disk_read()).sum());
                    }
                    match read {
                        Ok(()) if batch.len() == BATCH => None,
                        Ok(()) => Some(Ok(())),
                        Err(e) => Some(Err(e)),
                    }
                });
                let gone = (!batch.is_empty() && !hand_on(&tx, batch, jobs, &done))
                    || match end {
                        None => false,
                        Some(Ok(())) => true,
                        Some(Err(e)) => {
                            let _ = tx.send(Err(e));
                            true
                        }
                    };
                if gone {
                    break;
                }
            }
            // Read to the end: the pipeline's last batches and the windows still waiting
            // remain, on the other core; this one solves waiting windows until none will come.
            drop(tx);
            while let Ok(job) = jobs.take_or_room(None) {
                if done.send(jobs.solve(job)).is_err() {
                    break;
                }
            }
            events
        })?;
    Ok((
        Batches {
            full: rx,
            empty: empty_tx,
        },
        reader,
    ))
}

/// Hands `batch` to the pipeline. While the pipeline is [`BATCHES_IN_FLIGHT`] batches behind,
/// this thread solves waiting windows meanwhile instead of waiting: the pipeline and the
/// solver then share the other core (the scheduler keeps a thread that woke another on its
/// core), and this one would sit idle. `false`: the pipeline is gone.
fn hand_on(
    tx: &mpsc::SyncSender<Batch>,
    batch: Vec<Item>,
    jobs: &Jobs,
    done: &mpsc::SyncSender<Solved>,
) -> bool {
    wait::runs(Thread::Reader);
    let mut batch = Ok(batch);
    loop {
        let seen = jobs.taken();
        match tx.try_send(batch) {
            Ok(()) => return true,
            Err(mpsc::TrySendError::Disconnected(_)) => return false,
            Err(mpsc::TrySendError::Full(b)) => {
                batch = b;
                match jobs.take_or_room(Some(seen)) {
                    Ok(job) => {
                        if done.send(jobs.solve(job)).is_err() {
                            return false;
                        }
                    }
                    Err(NoJob::Room) => {}
                    Err(NoJob::Closed) => return tx.send(batch).is_ok(),
                }
            }
        }
    }
}

/// The pipeline's end of the reader's channels.
struct Batches {
    full: mpsc::Receiver<Batch>,
    /// Emptied batches, back to the reader.
    empty: mpsc::Sender<Vec<Item>>,
}

/// Windows taken from the pipeline and not yet answered, at most: it keeps the reader from
/// running far ahead (each is a window's frames and samples, a few tens of kB).
const JOBS_IN_FLIGHT: usize = 4;

/// Runs the pipeline on this thread over the reader's batches while the solver thread solves
/// the closed windows ([`Jobs`]; the reader solves some too), handed back and put in order by
/// the pipeline: the output is byte for byte the serial one (`--serial`; tested in
/// `daemon/tests/solve/scale.rs`).
fn solve_on_worker<W: std::io::Write>(
    p: &mut Pipeline,
    batches: &Batches,
    w: &mut Out<W>,
    read_error: &dyn Fn(recording::LaneError) -> ConfigError,
    jobs: &Jobs,
    done_tx: mpsc::SyncSender<Solved>,
    done_rx: mpsc::Receiver<Solved>,
) -> anyhow::Result<()> {
    std::thread::scope(|s| {
        // However this ends (the solver not started, an error), the solver and the reader
        // stop waiting for windows.
        let closed = CloseOnDrop(jobs);
        let solver = std::thread::Builder::new()
            .name("solve".into())
            .spawn_scoped(s, move || {
                while let Some(job) = jobs.wait() {
                    if done_tx.send(jobs.solve(job)).is_err() {
                        break;
                    }
                }
            })?;
        let result = pipeline_loop(p, batches, w, read_error, jobs, &done_rx);
        // The solver ends once no window is left (and at once on an error).
        drop(closed);
        let _ = solver.join();
        result
    })
}

/// The pipeline over the reader's batches, each closed window queued for the solver
/// ([`solve_on_worker`]); every window taken is answered before this returns.
fn pipeline_loop<W: std::io::Write>(
    p: &mut Pipeline,
    batches: &Batches,
    w: &mut Out<W>,
    read_error: &dyn Fn(recording::LaneError) -> ConfigError,
    jobs: &Jobs,
    done_rx: &mpsc::Receiver<Solved>,
) -> anyhow::Result<()> {
    let mut in_flight = 0usize;
    let stopped = || anyhow::anyhow!("the solver thread stopped");
    let complete = |p: &mut Pipeline, d: Solved| -> anyhow::Result<()> {
        match d {
            Ok(d) => p.complete(d),
            Err(SolveFailed::Eop(e)) => return Err(e.into()),
            Err(SolveFailed::Panicked) => anyhow::bail!("the solve of a window panicked"),
        }
        Ok(())
    };
    // Every closed window is queued at once (else `poll_output` would solve it here); solved
    // ones are collected once a batch (a channel poll per event cost more than the
    // pipeline's bookkeeping of it).
    let send = |p: &mut Pipeline, in_flight: &mut usize| -> anyhow::Result<()> {
        while let Some(job) = p.take_job() {
            // At the limit the reader waits for the solver (it is the slower one).
            while *in_flight >= JOBS_IN_FLIGHT {
                complete(
                    p,
                    wait::recv(Thread::Pipeline, done_rx).map_err(|_| stopped())?,
                )?;
                *in_flight -= 1;
            }
            jobs.push(job);
            *in_flight += 1;
        }
        Ok(())
    };
    let collect = |p: &mut Pipeline, in_flight: &mut usize| -> anyhow::Result<()> {
        while let Ok(d) = done_rx.try_recv() {
            complete(p, d)?;
            *in_flight -= 1;
        }
        Ok(())
    };
    wait::runs(Thread::Pipeline);
    while let Ok(batch) = wait::recv(Thread::Pipeline, &batches.full) {
        jobs.batch_taken();
        let mut batch = batch.map_err(read_error)?;
        // Outputs come only from windows handed back (`complete`, in `send` and
        // `collect`): polled after those, not after every event.
        for e in &batch {
            p.handle_input_ref(e.source, e.receive_us, &e.input);
            if p.has_job() {
                send(p, &mut in_flight)?;
                w.drain(p)?;
            }
        }
        batch.clear();
        collect(p, &mut in_flight)?;
        w.drain(p)?;
        // The reader may have ended: then the batch is dropped here.
        let _ = batches.empty.send(batch);
    }
    p.finish();
    send(p, &mut in_flight)?;
    // The last windows: those still waiting are solved here meanwhile, the rest awaited.
    while in_flight > 0 {
        let d = match jobs.take() {
            Some(job) => jobs.solve(job),
            None => wait::recv(Thread::Pipeline, done_rx).map_err(|_| stopped())?,
        };
        complete(p, d)?;
        in_flight -= 1;
        w.drain(p)?;
    }
    Ok(())
}
