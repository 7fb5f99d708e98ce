//! `starfix solve`: every source read from its `replay` recording, merged in time order,
//! through the same decoders and pipeline as the service; fixes on stdout.

mod lanes;
mod threads;

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use pipeline::config::Config;
use pipeline::decoders::SourceDecoder;
use pipeline::fixout::{Format, Writer};
use pipeline::recording;
use pipeline::session::{SessionSettings, SessionState, WindowRecord};
use pipeline::ConfigError;
use pipeline::{Pipeline, Settings};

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
    let eop = cfg.need_eop()?;
    let cfg_error = |e: pipeline::eop::LoadError| e.into_config_error(&cfg);
    // The leap seconds are all the recordings' time keys need; the EOP file (a parse of some
    // milliseconds) is read on the solver's thread while reading starts (`threads`).
    let leaps = pipeline::eop::load_leaps(eop).map_err(cfg_error)?;
    let bar = |total: u64| {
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
    let (p, lanes, bar) = if args.serial {
        let reducer =
            pipeline::eop::load_with(leaps.clone(), eop, &cfg.refraction).map_err(cfg_error)?;
        // Every recording opened (a missing file is exit 78 before anything is read), read
        // as one time-ordered stream, a chunk at a time: memory does not grow with the length.
        let mut events = recording::open_sources(&cfg, &leaps)?;
        let bar = bar(events.lanes().map(|l| l.files.disk_size()).sum());
        let mut p = Pipeline::new(reducer, Settings::from_config(&cfg));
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
        (p, events.into_lanes(), bar)
    } else {
        // Reading and the pipeline here, the EOP rows and the windows' solves on a second
        // thread, the recordings decoded ahead by whichever is free (`threads`).
        match threads::run(&cfg, &leaps, eop, &mut w, &bar) {
            Ok((done, bar)) => (done.pipeline, done.lanes, bar),
            Err(threads::Failure::Eop(e)) => return Err(cfg_error(e).into()),
            Err(threads::Failure::Open(e)) => return Err(e.into()),
            Err(threads::Failure::Read(e)) => return Err(read_error(e).into()),
            Err(threads::Failure::Other(e)) => return Err(e),
        }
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
        for (i, lane) in lanes.iter().enumerate() {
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
