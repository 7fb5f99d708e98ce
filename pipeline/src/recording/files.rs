//! A source's recording files read in order as one byte stream, `.gz` ones decompressed.

use std::fs::File;
use std::io::{self, Read};
use std::path::PathBuf;

/// A read error of a recording file, naming it. The I/O error is part of the message, not
/// a `source()`, so a report that prints the chain does not print it twice.
#[derive(Debug, thiserror::Error)]
#[error("cannot read {}: {error}", path.display())]
pub struct FileError {
    /// The file.
    pub path: PathBuf,
    /// What went wrong.
    pub error: io::Error,
}

/// The file being read, counting the bytes taken from disk (for progress).
#[derive(Debug)]
struct Counted {
    file: File,
    bytes: u64,
}

impl Read for Counted {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let n = self.file.read(buf)?;
        self.bytes += n as u64;
        Ok(n)
    }
}

/// The open file: plain, or through a gzip decoder (`flate2`'s multi-member decoder, so a
/// `cat a.gz b.gz` concatenation reads as gzip does).
#[derive(Debug)]
enum Open {
    Plain(Counted),
    Gz(Box<flate2::read::MultiGzDecoder<Counted>>),
}

impl Open {
    fn disk_bytes(&self) -> u64 {
        match self {
            Open::Plain(c) => c.bytes,
            Open::Gz(g) => g.get_ref().bytes,
        }
    }
}

/// Several files read in order as one byte stream; a name ending in `.gz` is decompressed
/// as it is read. One file is open at a time (a month of hourly logs is hundreds of files).
#[derive(Debug)]
pub struct Files {
    paths: Vec<PathBuf>,
    next: usize,
    open: Option<Open>,
    /// The first file, opened by the check in [`Files::open`] and read from that handle
    /// (the others are opened in turn: one at a time).
    first: Option<File>,
    done_bytes: u64,
}

impl Files {
    /// The files `paths`, each checked to open now, so a missing or unreadable one is
    /// reported before anything is read (all but the first are opened again in turn).
    pub fn open(paths: &[PathBuf]) -> Result<Files, FileError> {
        let mut first = None;
        for p in paths {
            let f = File::open(p).map_err(|error| FileError {
                path: p.clone(),
                error,
            })?;
            first.get_or_insert(f);
        }
        Ok(Files {
            paths: paths.to_vec(),
            next: 0,
            open: None,
            first,
            done_bytes: 0,
        })
    }

    /// Total size on disk (compressed files count as stored), for progress.
    pub fn disk_size(&self) -> u64 {
        self.paths
            .iter()
            .filter_map(|p| std::fs::metadata(p).ok())
            .map(|m| m.len())
            .sum()
    }

    /// Bytes read from disk so far.
    pub fn disk_read(&self) -> u64 {
        self.done_bytes + self.open.as_ref().map_or(0, Open::disk_bytes)
    }

    /// Fills `buf` as far as the files go (across file boundaries): the bytes read, 0 at
    /// the end of the last file.
    pub fn read_chunk(&mut self, buf: &mut [u8]) -> Result<usize, FileError> {
        let mut n = 0;
        while n < buf.len() {
            if self.open.is_none() {
                let Some(path) = self.paths.get(self.next) else {
                    break;
                };
                // Files are opened in order, so the first open is the first file's.
                let file = match self.first.take() {
                    Some(f) => f,
                    None => File::open(path).map_err(|error| FileError {
                        path: path.clone(),
                        error,
                    })?,
                };
                let c = Counted { file, bytes: 0 };
                let gz = path.extension().is_some_and(|e| e == "gz");
                self.open = Some(if gz {
                    Open::Gz(Box::new(flate2::read::MultiGzDecoder::new(c)))
                } else {
                    Open::Plain(c)
                });
            }
            let Some(open) = self.open.as_mut() else {
                break;
            };
            let rest = buf.get_mut(n..).unwrap_or_default();
            let got = match open {
                Open::Plain(c) => c.read(rest),
                Open::Gz(g) => g.read(rest),
            };
            match got {
                Ok(0) => {
                    self.done_bytes += open.disk_bytes();
                    self.open = None;
                    self.next += 1;
                }
                Ok(k) => n += k,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(error) => {
                    return Err(FileError {
                        path: self.paths.get(self.next).cloned().unwrap_or_default(),
                        error,
                    })
                }
            }
        }
        Ok(n)
    }
}
