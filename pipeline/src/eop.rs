//! The IERS tables a configuration names, loaded into the reducer fusion reduces frames with,
//! and what they cover (the end date, days left, expiry).
//!
//! `[eop] file` (finals2000A.all) and `leap_seconds` (Leap_Second.dat, optional) are read here
//! and nowhere else; an unreadable or malformed file is a configuration error naming its key
//! at start ([`reducer_from_config`]), and a [`LoadError`] naming file and line on a reload
//! ([`load`]), where the service keeps the table in use.

use std::path::PathBuf;

use fusion::correct::Reducer;
use fusion::eop::EopTable;

use crate::config::{Config, Eop, Refraction};
use crate::ConfigError;

/// Why the IERS files could not be loaded: which file, which line (when a line is at fault)
/// and what is wrong. Displays as `FILE line N: REASON` (or `FILE: REASON`).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}{}: {reason}", file.display(), line.map_or(String::new(), |l| format!(" line {l}")))]
pub struct LoadError {
    /// The file at fault.
    pub file: PathBuf,
    /// Its configuration key (`eop.file`, `eop.leap_seconds`, `refraction`).
    pub key: &'static str,
    /// Line from 1, when a line is at fault.
    pub line: Option<usize>,
    /// What is wrong.
    pub reason: String,
}

impl LoadError {
    fn of(file: &std::path::Path, key: &'static str, e: fusion::Error) -> Self {
        match e {
            // The parse error's own `file` is the kind ("finals2000A"): the path replaces it.
            fusion::Error::Parse { line, reason, .. } => LoadError {
                file: file.to_path_buf(),
                key,
                line: (line > 0).then_some(line),
                reason,
            },
            e => LoadError {
                file: file.to_path_buf(),
                key,
                line: None,
                reason: e.to_string(),
            },
        }
    }
}

/// Reads `[eop]`'s files and builds the reducer with `refraction` (what a SIGHUP reload calls;
/// blocking file I/O and a parse of ~11 M instructions, so off the service's async threads).
pub fn load(eop: &Eop, refraction: &Refraction) -> Result<Reducer, LoadError> {
    load_with(load_leaps(eop)?, eop, refraction)
}

fn cannot(p: &std::path::Path, key: &'static str, e: std::io::Error) -> LoadError {
    LoadError {
        file: p.to_path_buf(),
        key,
        line: None,
        reason: format!("cannot read: {e}"),
    }
}

/// The leap-second table `[eop] leap_seconds` names (the built-in one without it): all a
/// recording's time keys need, small and quick to read, so `starfix solve` starts reading
/// while [`load_with`] parses the larger EOP file on another thread.
pub fn load_leaps(eop: &Eop) -> Result<fusion::time::LeapTable, LoadError> {
    match &eop.leap_seconds {
        Some(p) => {
            let t = std::fs::read_to_string(p).map_err(|e| cannot(p, "eop.leap_seconds", e))?;
            fusion::time::LeapTable::parse(&t).map_err(|e| LoadError::of(p, "eop.leap_seconds", e))
        }
        None => Ok(fusion::time::LeapTable::builtin()),
    }
}

/// [`load`] with the leap-second table already read ([`load_leaps`]).
pub fn load_with(
    leaps: fusion::time::LeapTable,
    eop: &Eop,
    refraction: &Refraction,
) -> Result<Reducer, LoadError> {
    let finals = std::fs::File::open(&eop.file).map_err(|e| cannot(&eop.file, "eop.file", e))?;
    let mut parser = fusion::eop::columns::EopParser::new(leaps);
    // The row count, if the file is IERS's.
    if let Ok(m) = finals.metadata() {
        parser.reserve(usize::try_from(m.len() / IERS_ROW_BYTES).unwrap_or(0));
    }
    let table = read_rows(finals, parser).map_err(|e| e.into_load_error(&eop.file))?;
    reducer_of(table, eop, refraction)
}

/// The length of a `finals2000A.all` row as IERS writes it, with its newline.
const IERS_ROW_BYTES: u64 = 188;

/// Rows of `finals2000A.all` before the first event that [`load_from`] reads as well: a
/// year, so that the out-of-order files of a long campaign stay inside them (each day costs
/// one 188-byte row).
pub const MARGIN_DAYS: i64 = 366;

/// [`load_with`] for a run whose events start on UTC day `first_mjd` (`starfix solve`):
/// reads the file's rows from [`MARGIN_DAYS`] before that day to its end, seeking to their
/// line, instead of every row since 1973 (the whole file was a tenth of an hour's solve:
/// docs/performance.md). Returns the reducer and the first day read, `None` when the whole
/// file was read.
///
/// The rows read are the whole file's, bit for bit, so every sample from the second day read
/// on is the whole table's (`fusion::eop`'s `a_tail_of_the_file_interpolates_as_the_whole_file`);
/// a window earlier than that takes the whole file ([`covers`]). The lines before are not
/// read: a damaged line there is not reported (the service, `--serial` and every reload read
/// the whole file). The whole file is read instead when `first_mjd` is `None` or within the
/// margin of the file's start, when its lines are not all the first line's length (the row
/// at the seek is not the day expected), when a row read is malformed (the error is then
/// the whole file's, naming its line) and when no row read is observed (the age of the
/// predictions counts from the last observed row).
pub fn load_from(
    leaps: fusion::time::LeapTable,
    eop: &Eop,
    refraction: &Refraction,
    first_mjd: Option<i64>,
) -> Result<(Reducer, Option<i64>), LoadError> {
    let tail = first_mjd.and_then(|m| read_tail(&leaps, &eop.file, m - MARGIN_DAYS));
    match tail {
        Some(table) => {
            let from = table.range().0;
            Ok((reducer_of(table, eop, refraction)?, Some(from)))
        }
        None => Ok((load_with(leaps, eop, refraction)?, None)),
    }
}

/// Whether a table read from day `from` ([`load_from`]; `None`: the whole file) samples
/// every instant of a window whose frames start on UTC day `first_day` as the whole file
/// does: the window's knots and Earth-orientation nodes reach a minute before its first
/// frame, and a sample's stencil one row before its day.
pub fn covers(from: Option<i64>, first_day: i64) -> bool {
    from.is_none_or(|f| first_day >= f + 2)
}

/// The rows of `path` from UTC day `from` to the end, or `None` (see [`load_from`]).
fn read_tail(
    leaps: &fusion::time::LeapTable,
    path: &std::path::Path,
    from: i64,
) -> Option<EopTable> {
    use std::io::{Read, Seek, SeekFrom};
    let mut f = std::fs::File::open(path).ok()?;
    let size = f.metadata().ok()?.len();
    // The first line: its length (IERS writes 187 bytes and a newline) and its day.
    let mut head = Vec::with_capacity(512);
    (&mut f).take(512).read_to_end(&mut head).ok()?;
    let line = head.iter().position(|&b| b == b'\n')? + 1;
    let first = fusion::eop::columns::row_mjd(&head[..line - 1])?;
    let skip = u64::try_from(from.checked_sub(first)?).ok()?;
    let at = skip.checked_mul(line as u64)?;
    if skip == 0 || size % line as u64 != 0 || at >= size {
        return None;
    }
    f.seek(SeekFrom::Start(at)).ok()?;
    let mut parser = fusion::eop::columns::EopParser::new(leaps.clone());
    parser.reserve(usize::try_from((size - at) / line as u64).ok()?);
    let table = read_rows(f, parser).ok()?;
    (table.range().0 == from && table.last_observed_mjd().is_some()).then_some(table)
}

/// Why [`read_rows`] stopped.
enum ReadError {
    Io(std::io::Error),
    Parse(fusion::Error),
}

impl ReadError {
    fn into_load_error(self, file: &std::path::Path) -> LoadError {
        match self {
            ReadError::Io(e) => cannot(file, "eop.file", e),
            ReadError::Parse(e) => LoadError::of(file, "eop.file", e),
        }
    }
}

/// Reads `r` to its end into `parser`, through a small buffer (a fresh 3.8 MB one cost more
/// in page faults than the parse).
fn read_rows(
    mut r: impl std::io::Read,
    mut parser: fusion::eop::columns::EopParser,
) -> Result<EopTable, ReadError> {
    let mut buf = vec![0u8; 64 * 1024];
    loop {
        match r.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => parser.push(&buf[..n]).map_err(ReadError::Parse)?,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(ReadError::Io(e)),
        }
    }
    parser.finish().map_err(ReadError::Parse)
}

/// The reducer of `table` with `[refraction]` and the pipeline's knots.
fn reducer_of(table: EopTable, eop: &Eop, refraction: &Refraction) -> Result<Reducer, LoadError> {
    let earth = fusion::earth::Earth::new(table);
    refraction
        .model_for(None)
        .and_then(|m| Reducer::new(earth, m))
        .and_then(|r| r.with_knots(KNOT_S, KNOT_REUSE_ARCSEC))
        .map_err(|e| LoadError {
            file: eop.file.clone(),
            key: "refraction",
            line: None,
            reason: e.to_string(),
        })
}

/// Builds the reducer `[eop]` and `[refraction]` describe (reads the EOP files). An
/// unreadable or malformed EOP file is a configuration error naming `eop.file` (or
/// `eop.leap_seconds`), the path and the line.
pub fn reducer_from_config(c: &Config) -> Result<Reducer, ConfigError> {
    let eop = c.need_eop()?;
    load(eop, &c.refraction).map_err(|e| e.into_config_error(c))
}

impl LoadError {
    /// As a configuration error of `c` naming this error's key (exit 78).
    pub fn into_config_error(self, c: &Config) -> ConfigError {
        ConfigError {
            file: c.file.display().to_string(),
            key: self.key.to_string(),
            reason: self.to_string(),
        }
    }
}

/// Knot spacing of the reducer, seconds. For a static rig diurnal aberration and refraction
/// are constant in the Earth frame; only annual aberration turns with the Earth (amplitude
/// A ≤ 20.5″ at ωe), so linear interpolation between knots h apart errs by at most
/// A (ωe h)² / 8 = 5e-5″ at h = 60 s. Fusion's default 4 s made the knot fits (a refraction
/// fixed point per virtual star) 80 % of a one-hour solve.
const KNOT_S: f64 = 60.0;

/// Knot reuse tolerance, arcseconds (fusion's default: second order below 0.001″).
const KNOT_REUSE_ARCSEC: f64 = 600.0;

/// MJD of 1970-01-01.
const MJD_UNIX_EPOCH: i64 = 40_587;

/// The last UTC day (MJD) a table covers in full. Its last row is at 0h of the day after, and
/// interpolation stops there ([`EopTable::at_mjd`]). Predictions count: a fix solved on
/// predicted rows is published, flagged `eop-predicted`.
pub fn ends_mjd(t: &EopTable) -> i64 {
    t.range().1 - 1
}

/// An MJD as `YYYY-MM-DD`.
pub fn mjd_date(mjd: i64) -> String {
    let (y, m, d) = protocols::canopen_time::civil_from_days(mjd - MJD_UNIX_EPOCH);
    format!("{y:04}-{m:02}-{d:02}")
}

/// Whole days from the UTC day of `mjd` (fractional MJD) to the table's last day: 0 on the
/// last day, negative once past it.
pub fn days_left(t: &EopTable, mjd: f64) -> i64 {
    ends_mjd(t) - mjd.floor() as i64
}

/// Fractional MJD of a POSIX time in microseconds (UTC days of 86 400 s, as POSIX counts).
pub fn posix_mjd(micros: i64) -> f64 {
    MJD_UNIX_EPOCH as f64 + micros as f64 / 86_400e6
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_and_days_left() {
        // MJD 51544 is 2000-01-01 (the J2000 day, IERS ReadMe); 61742 is 2027-12-03, the
        // last row of the bundled file (fusion's eop tests), so its last full day is 12-02.
        assert_eq!(mjd_date(51_544), "2000-01-01");
        assert_eq!(mjd_date(61_741), "2027-12-02");
        // 946684800 s is 2000-01-01T00:00:00Z.
        assert_eq!(posix_mjd(946_684_800_000_000), 51_544.0);
    }

    #[test]
    fn a_malformed_line_names_the_file_and_the_line() {
        let dir = std::env::temp_dir().join(format!("starfix-eop-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let finals = dir.join("finals2000A.all");
        let good = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../data/eop/finals2000A.all"
        ))
        .unwrap();
        // Line 3 with its MJD overwritten by letters.
        let mut lines: Vec<String> = good.lines().take(5).map(str::to_string).collect();
        lines[2].replace_range(7..15, "abcdefgh");
        std::fs::write(&finals, lines.join("\n")).unwrap();
        let eop = Eop {
            file: finals.clone(),
            leap_seconds: None,
            warn_days: crate::config::WARN_DAYS_DEFAULT,
        };
        let e = load(&eop, &Refraction::default()).unwrap_err();
        assert_eq!((e.line, e.key), (Some(3), "eop.file"), "{e}");
        assert!(e
            .to_string()
            .starts_with(&format!("{} line 3: ", finals.display())));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
