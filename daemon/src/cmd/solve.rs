//! `starfix solve`: every source read from its `replay` recording, merged in time order,
//! through the same decoders and pipeline as the service; fixes on stdout.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use pipeline::config::{Config, Input};
use pipeline::decoders::SourceDecoder;
use pipeline::fixout::{Format, Writer};
use pipeline::recording::{self, ReadStats};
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
    let mut decoders = Vec::with_capacity(cfg.sources.len());
    for (i, s) in cfg.sources.iter().enumerate() {
        let d = SourceDecoder::new(&s.protocol, &s.protocol_keys)
            .map_err(|e| e.into_config_error(&file, &format!("source[{i}]")))?;
        decoders.push(d);
    }
    let reducer = pipeline::eop::reducer_from_config(&cfg)?;

    // Read every recording (the progress bar counts bytes over all of them).
    let mut files = Vec::with_capacity(cfg.sources.len());
    for (i, s) in cfg.sources.iter().enumerate() {
        let Input::Replay { path, format, .. } = &s.input else {
            // for_solve() checked that every source is a recording.
            continue;
        };
        let bytes = std::fs::read(path).map_err(|e| ConfigError {
            file: file.clone(),
            key: format!("source[{i}].replay"),
            reason: format!("cannot read {}: {e}", path.display()),
        })?;
        files.push((i, *format, bytes));
    }
    let total: u64 = files.iter().map(|f| f.2.len() as u64).sum();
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
    let mut per_source = Vec::with_capacity(files.len());
    let mut read_stats: Vec<(usize, ReadStats)> = Vec::new();
    let mut done = 0u64;
    for (i, format, bytes) in &files {
        let s = &cfg.sources[*i];
        let base = done;
        let (events, st) = recording::read_bytes(
            bytes,
            *i,
            *format,
            s.transport(),
            &s.filters,
            reducer.earth().leaps(),
            &mut decoders[*i],
            &mut |n| bar.set_position(base + n),
        );
        done += bytes.len() as u64;
        per_source.push(events);
        read_stats.push((*i, st));
    }
    bar.finish_and_clear();
    let events = recording::merge(per_source);

    let mut p = Pipeline::new(reducer, Settings::from_config(&cfg));
    let stdout = std::io::stdout().lock();
    let mut w = Writer::new(std::io::BufWriter::new(stdout), args.format.into());
    for e in events {
        p.handle_observation(e.source, e.receive_us, e.obs);
        while let Some(o) = p.poll_output() {
            w.write(&o)?;
        }
    }
    p.finish();
    while let Some(o) = p.poll_output() {
        w.write(&o)?;
    }
    w.finish()?;

    if !args.quiet {
        let c = p.counters();
        eprintln!(
            "starfix solve: {} fixes, {} windows discarded",
            c.fixes, c.discarded
        );
        for (i, st) in &read_stats {
            let s = &cfg.sources[*i];
            let d = decoders[*i].stats();
            eprintln!(
                "  {}: {} ({}), {} frames decoded, {} dropped by the decoder as errors, \
                 {} ignored (valid, not for this source), {} untimed",
                s.name,
                s.protocol,
                st.format.unwrap_or("?"),
                d.frames,
                d.errors(),
                d.ignored,
                st.untimed + c.untimed.get(*i).copied().unwrap_or(0)
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
