//! `starfix pipe` (like gpspipe): connects to starfixd, enables the watch and prints the
//! stream's NDJSON lines on stdout as they come, optionally only some classes and only so
//! many.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::os::unix::net::UnixStream;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

/// The request that starts the stream (gpsd's, as the interface's service answers it).
pub const WATCH: &str = "?WATCH={\"enable\":true,\"json\":true};\n";

/// Where starfixd serves: `--connect HOST:PORT` (default 127.0.0.1:2949) or `--unix PATH`.
#[derive(Debug, Clone, clap::Args)]
pub struct Endpoint {
    /// TCP address of starfixd's `[publish] tcp`.
    #[arg(
        long,
        value_name = "HOST:PORT",
        default_value = "127.0.0.1:2949",
        conflicts_with = "unix"
    )]
    pub connect: String,
    /// Unix socket of starfixd's `[publish] unix`.
    #[arg(long, value_name = "PATH")]
    pub unix: Option<PathBuf>,
}

/// A connection to starfixd: both halves of the byte stream.
pub type Halves = (Box<dyn Read + Send>, Box<dyn Write + Send>);

impl Endpoint {
    /// Connects once.
    pub fn open(&self) -> std::io::Result<Halves> {
        Ok(match &self.unix {
            Some(p) => {
                let s = UnixStream::connect(p)?;
                (Box::new(s.try_clone()?), Box::new(s))
            }
            None => {
                let s = TcpStream::connect(&self.connect)?;
                let _ = s.set_nodelay(true);
                (Box::new(s.try_clone()?), Box::new(s))
            }
        })
    }

    /// For messages: what it connects to.
    pub fn describe(&self) -> String {
        match &self.unix {
            Some(p) => p.display().to_string(),
            None => self.connect.clone(),
        }
    }
}

/// Arguments of `starfix pipe`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub endpoint: Endpoint,
    /// Exit after this many objects (of the selected classes).
    #[arg(short = 'n', long = "count", value_name = "COUNT")]
    pub count: Option<u64>,
    /// Only these classes, comma-separated (e.g. `FIX,SESSION`); default every object.
    #[arg(long, value_name = "CLASSES", value_delimiter = ',')]
    pub class: Vec<String>,
}

/// The `class` of one line of the stream, if it is a JSON object with one.
pub fn class_of(line: &str) -> Option<String> {
    #[derive(serde::Deserialize)]
    struct C {
        class: String,
    }
    serde_json::from_str::<C>(line).ok().map(|c| c.class)
}

/// Runs `starfix pipe`: exit 0 after `-n` objects or when starfixd closes the stream.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let (rd, mut wr) = args
        .endpoint
        .open()
        .with_context(|| format!("cannot connect to starfixd at {}", args.endpoint.describe()))?;
    wr.write_all(WATCH.as_bytes()).context("sending ?WATCH")?;
    let want: Vec<String> = args.class.iter().map(|c| c.trim().to_uppercase()).collect();
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    let mut n = 0u64;
    if args.count == Some(0) {
        return Ok(ExitCode::SUCCESS);
    }
    for line in BufReader::new(rd).lines() {
        let line = line.context("reading from starfixd")?;
        if !want.is_empty() && !class_of(&line).is_some_and(|c| want.contains(&c)) {
            continue;
        }
        // A closed stdout (`| head`) ends the pipe quietly, as gpspipe does.
        if writeln!(out, "{line}").and_then(|_| out.flush()).is_err() {
            break;
        }
        n += 1;
        if args.count.is_some_and(|c| n >= c) {
            break;
        }
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classes_are_read_from_the_json() {
        assert_eq!(
            class_of("{\"class\":\"FIX\",\"seq\":1}").as_deref(),
            Some("FIX")
        );
        assert_eq!(class_of("{\"seq\":1}"), None);
        assert_eq!(class_of("garbage"), None);
    }
}
