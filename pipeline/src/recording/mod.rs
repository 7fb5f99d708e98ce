//! Reading `replay` recordings into time-ordered observations.
//!
//! Three kinds of file (docs/interface.md; `protocols::stamped`, `protocols::candump`):
//! - a **raw serial capture** (the bytes as `cat /dev/ttyUSB0` keeps them): no receive
//!   times, frames are placed by their own time stamps;
//! - a **stamped serial recording** (`# starfix-stamped v1 …`, one `(secs.micros) HEX` read
//!   per line): each frame gets the time of the read that completed it as receive time;
//! - a **candump -l log** for CAN: the log time is the receive time.
//!
//! A source's recording may be several files read in order as one byte stream ([`Files`]:
//! rotated logs, `.gz` ones decompressed as they are read), so a file boundary falls like any
//! chunk boundary. Every source is read in [`CHUNK`]-sized pieces through its own decoder
//! ([`SourceStream`]); [`Merge`] orders the observations of all sources by time (receive time
//! where the recording has one, else the frame's own time), on one TAI count so that stamps
//! of every time scale, and 23:59:60, compare. Memory is one chunk's events per source plus
//! the look-ahead, whatever the recording's length.
//!
//! **Out-of-order stamps.** A source's events are held back until every source has been
//! read [`LOOKAHEAD_US`] past them, and put in order. An event more than that older than
//! the newest already read of its source may arrive after later events were handed on: it
//! is **late**, counted in [`ReadStats::late`], and placed at once (handed on next, where it
//! arrived, as the service would see it live); the pipeline's clock model and windows take
//! it from there. Nothing is dropped for being out of order.
//!
//! One file per seam: the merge keys (`keys`), a source's bytes to keyed events (`stream`),
//! its files read as one byte stream (`files`), the k-way merge (`merge`).

mod files;
mod keys;
mod merge;
mod stream;
#[cfg(test)]
mod tests;

use fusion::time::LeapTable;
use protocols::Observation;

use crate::config::{Config, Input};
use crate::decoders::SourceDecoder;
use crate::ConfigError;

pub use files::{FileError, Files};
pub use keys::Keys;
pub use merge::{FileLane, Lane, LaneError, Merge, LOOKAHEAD_US};
pub use stream::{read_bytes, ReadStats, SourceStream, CHUNK};

/// One decoded observation of one source.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// Index of the source in the configuration.
    pub source: usize,
    /// Receive time (POSIX µs) where the recording has one.
    pub receive_us: Option<i64>,
    /// The observation.
    pub obs: Observation,
    /// The merge key, µs since 1970-01-01T00:00:00 TAI ([`Keys::receive`],
    /// [`Keys::own`]): the receive time, else the frame's own time.
    pub key_us: i64,
}

impl Event {
    /// The day (MJD) of the merge key: the UTC day of the instant, but for the last TAI − UTC
    /// seconds of a day (at most 37 s), which key into the next.
    pub fn key_day(&self) -> i64 {
        keys::day_of(self.key_us)
    }
}

/// Every source of `cfg` (all `replay` recordings: [`Config::for_solve`]) as one merged
/// stream, each through its [`SourceDecoder`]; `leaps` places the keys. A file that cannot
/// be opened is a configuration error naming it and `source[i].replay`.
pub fn open_sources(
    cfg: &Config,
    leaps: &LeapTable,
) -> Result<Merge<FileLane<SourceDecoder>>, ConfigError> {
    let file = cfg.file.display().to_string();
    let mut lanes = Vec::with_capacity(cfg.sources.len());
    for (i, s) in cfg.sources.iter().enumerate() {
        let key = format!("source[{i}]");
        let decoder = SourceDecoder::new(&s.protocol, &s.protocol_keys)
            .map_err(|e| e.into_config_error(&file, &key))?;
        let Input::Replay { paths, format, .. } = &s.input else {
            return Err(ConfigError {
                file: file.clone(),
                key: format!("{key}.replay"),
                reason: "missing: every source needs a recording here".into(),
            });
        };
        let files = Files::open(paths).map_err(|e| ConfigError {
            file: file.clone(),
            key: format!("{key}.replay"),
            reason: e.to_string(),
        })?;
        let stream = SourceStream::new(i, *format, s.transport(), &s.filters, leaps, decoder);
        lanes.push(FileLane::new(files, stream));
    }
    Ok(Merge::new(lanes))
}
