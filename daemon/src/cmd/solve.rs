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
use pipeline::{Pipeline, Settings, WindowDone, WindowJob};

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
    let cfg = Config::load(&args.config)?;
    cfg.for_solve()?;
    let file = cfg.file.display().to_string();
    let reducer = pipeline::eop::reducer_from_config(&cfg)?;
    // Every recording opened (a missing file is exit 78 before anything is read), read as
    // one time-ordered stream, a chunk at a time: memory does not grow with the length.
    let mut events = recording::open_sources(&cfg, reducer.earth().leaps())?;
    let total: u64 = events.lanes().map(|l| l.files.disk_size()).sum();
    let bar = if args.quiet || !std::io::stderr().is_terminal() {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(total)
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} reading {bytes}/{total_bytes} [{bar:30}] {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );

    let mut p = Pipeline::new(reducer, Settings::from_config(&cfg));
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
    if args.serial {
        let mut n = 0u32;
        while let Some(e) = events.next_event().map_err(read_error)? {
            p.handle_observation(e.source, e.receive_us, e.obs);
            while let Some(o) = p.poll_output() {
                w.write(&o)?;
            }
            n = progress(&bar, &events, n);
        }
        p.finish();
        while let Some(o) = p.poll_output() {
            w.write(&o)?;
        }
    } else {
        solve_on_worker(&mut p, &mut events, &mut w, &bar, &read_error)?;
    }
    bar.finish_and_clear();
    if let Some(s) = w.session.current() {
        w.writer.write_session(s)?;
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
}

/// The merged recordings of `starfix solve`.
type Events = recording::Merge<recording::FileLane<SourceDecoder>>;

/// Windows in flight to the solver thread at most: it keeps the reader from running far
/// ahead (each is a window's frames and samples, a few tens of kB).
const JOBS_IN_FLIGHT: usize = 4;

/// Reads and decodes on this thread while a second one solves the closed windows
/// ([`pipeline::WindowJob::solve`], a pure function of the job), handed back in order: the
/// output is byte for byte the serial one (`--serial`; tested in `daemon/tests/solve_cli.rs`).
fn solve_on_worker<W: std::io::Write>(
    p: &mut Pipeline,
    events: &mut Events,
    w: &mut Out<W>,
    bar: &indicatif::ProgressBar,
    read_error: &dyn Fn(recording::LaneError) -> ConfigError,
) -> anyhow::Result<()> {
    // Both queues hold JOBS_IN_FLIGHT, the most ever sent and not yet back: neither side
    // waits on a full queue while the other waits on it.
    let (job_tx, job_rx) = mpsc::sync_channel::<WindowJob>(JOBS_IN_FLIGHT);
    let (done_tx, done_rx) = mpsc::sync_channel::<WindowDone>(JOBS_IN_FLIGHT);
    let solver = std::thread::Builder::new()
        .name("solve".into())
        .spawn(move || {
            for job in job_rx {
                if done_tx.send(job.solve()).is_err() {
                    break;
                }
            }
        })?;
    let result = (|| -> anyhow::Result<()> {
        let mut n = 0u32;
        let mut in_flight = 0usize;
        let stopped = || anyhow::anyhow!("the solver thread stopped");
        let send = |p: &mut Pipeline, in_flight: &mut usize| -> anyhow::Result<()> {
            loop {
                // At the limit the reader waits for the solver (it is the slower one).
                while *in_flight >= JOBS_IN_FLIGHT {
                    p.complete(done_rx.recv().map_err(|_| stopped())?);
                    *in_flight -= 1;
                }
                let Some(job) = p.take_job() else {
                    break;
                };
                job_tx.send(job).map_err(|_| stopped())?;
                *in_flight += 1;
            }
            while let Ok(d) = done_rx.try_recv() {
                p.complete(d);
                *in_flight -= 1;
            }
            Ok(())
        };
        while let Some(e) = events.next_event().map_err(read_error)? {
            p.handle_observation(e.source, e.receive_us, e.obs);
            send(p, &mut in_flight)?;
            while let Some(o) = p.poll_output() {
                w.write(&o)?;
            }
            n = progress(bar, events, n);
        }
        p.finish();
        send(p, &mut in_flight)?;
        Ok(())
    })();
    // The solver ends when the last job is taken; its results follow in order.
    drop(job_tx);
    for d in done_rx {
        p.complete(d);
        while let Some(o) = p.poll_output() {
            w.write(&o)?;
        }
    }
    if solver.join().is_err() {
        anyhow::bail!("the solver thread panicked");
    }
    result
}
