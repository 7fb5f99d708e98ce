//! The MQTT spool: every message for the broker waits here, on disk, until the broker has
//! acknowledged it, so fixes made while the broker is away, or across a restart of starfixd,
//! are delivered in order once it is back.
//!
//! Two layers:
//! - [`Queue`] is the order and the bookkeeping, with no I/O: records numbered from 1 in the
//!   order they were made, a head (the first not yet acknowledged), a send cursor (rewound to
//!   the head on every new connection, so what was in flight is sent again: duplicates are
//!   possible, gaps are not), a bound in bytes past which the oldest are dropped and counted.
//! - [`Spool`] keeps the queue on disk in `spool_dir`: append-only segment files
//!   `<first seq, 20 digits>.seg` of lines `seq<TAB>topic<TAB>payload`, at most
//!   [`SEGMENT_BYTES`] each, and a file `head` holding the first sequence number not yet
//!   acknowledged. A segment is deleted once every record in it is behind the head.
//!
//! Crash safety and fsync policy: an appended line goes to the kernel at once (a crash or
//! `kill -9` of starfixd loses nothing appended) and the caller syncs the segment
//! ([`Spool::sync_handle`]) off the async thread after every append, so a power cut loses
//! at most the message being written. `head` is replaced by write-then-rename without an
//! fsync: after a power cut it may be older than the truth, which means messages delivered
//! twice, never messages lost. A torn last line (a crash mid-write) is cut off on open.

use std::collections::{BTreeSet, VecDeque};
use std::fs::{self, File, OpenOptions};
use std::io::{self, BufRead, BufReader, Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A segment is closed and a new one started past this size, bytes.
pub const SEGMENT_BYTES: u64 = 1 << 20;

/// One message for the broker.
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    /// Sequence number, from 1, in the order the messages were made (never reused).
    pub seq: u64,
    /// Topic suffix under `topic_prefix` (`fix`, `session`, `window`).
    pub topic: Arc<str>,
    /// The object as one JSON line.
    pub payload: Arc<str>,
}

impl Record {
    /// Bytes the record takes on disk (and counts against the bound).
    pub fn size(&self) -> u64 {
        // seq (at most 20 digits) + 2 tabs + newline, rounded up to the digits written.
        (self.seq.to_string().len() + self.topic.len() + self.payload.len() + 3) as u64
    }
}

/// The spool's order and bookkeeping, without I/O.
#[derive(Debug)]
pub struct Queue {
    /// Unacknowledged records, oldest first.
    records: VecDeque<Record>,
    /// Sequence numbers acknowledged out of order, ahead of the head.
    acked: BTreeSet<u64>,
    /// Index in `records` of the next record to send.
    cursor: usize,
    /// Sequence number the next pushed record gets.
    next_seq: u64,
    bytes: u64,
    max_bytes: u64,
    dropped: u64,
    delivered: u64,
}

impl Queue {
    /// An empty queue whose first record will be `next_seq`, bounded to `max_bytes`.
    pub fn new(next_seq: u64, max_bytes: u64) -> Self {
        Queue {
            records: VecDeque::new(),
            acked: BTreeSet::new(),
            cursor: 0,
            next_seq: next_seq.max(1),
            bytes: 0,
            max_bytes,
            dropped: 0,
            delivered: 0,
        }
    }

    /// Adds a record (recovered from disk: it keeps its number); returns how many of the
    /// oldest were dropped to stay within the bound.
    pub fn restore(&mut self, r: Record) -> u64 {
        self.next_seq = self.next_seq.max(r.seq + 1);
        self.bytes += r.size();
        self.records.push_back(r);
        self.enforce_bound()
    }

    /// Numbers and adds a new message; returns the record and how many old ones were dropped.
    pub fn push(&mut self, topic: Arc<str>, payload: Arc<str>) -> (Record, u64) {
        let r = Record {
            seq: self.next_seq,
            topic,
            payload,
        };
        self.next_seq += 1;
        let dropped = self.restore(r.clone());
        (r, dropped)
    }

    fn enforce_bound(&mut self) -> u64 {
        let mut n = 0;
        // The newest record always stays, even if it alone exceeds the bound.
        while self.bytes > self.max_bytes && self.records.len() > 1 {
            if let Some(old) = self.records.pop_front() {
                self.bytes -= old.size();
                self.acked.remove(&old.seq);
                self.cursor = self.cursor.saturating_sub(1);
                n += 1;
            }
        }
        self.dropped += n;
        n
    }

    /// The next record to send, advancing the cursor.
    pub fn next_unsent(&mut self) -> Option<Record> {
        while let Some(r) = self.records.get(self.cursor) {
            self.cursor += 1;
            if !self.acked.contains(&r.seq) {
                return Some(r.clone());
            }
        }
        None
    }

    /// Un-takes the record `next_unsent` just returned (it could not be sent).
    pub fn unsend(&mut self) {
        self.cursor = self.cursor.saturating_sub(1);
    }

    /// A new connection: everything not acknowledged is sent again from the head.
    pub fn rewind(&mut self) {
        self.cursor = 0;
    }

    /// The broker acknowledged `seq`; returns whether the head moved.
    pub fn ack(&mut self, seq: u64) -> bool {
        let Some(front) = self.records.front().map(|r| r.seq) else {
            return false;
        };
        if seq < front || seq >= self.next_seq || !self.acked.insert(seq) {
            return false; // already acknowledged, or dropped
        }
        self.delivered += 1;
        let mut moved = false;
        while let Some(f) = self.records.front() {
            if !self.acked.remove(&f.seq) {
                break;
            }
            let f = self.records.pop_front().map_or(0, |r| r.size());
            self.bytes -= f;
            self.cursor = self.cursor.saturating_sub(1);
            moved = true;
        }
        moved
    }

    /// First sequence number not yet acknowledged (the next one to be made if none waits).
    pub fn head(&self) -> u64 {
        self.records.front().map_or(self.next_seq, |r| r.seq)
    }

    /// Records waiting (not acknowledged).
    pub fn len(&self) -> usize {
        self.records.len() - self.acked.len()
    }

    /// Whether nothing waits.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Bytes waiting.
    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    /// Records dropped because the spool was full, since start.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Records acknowledged, since start.
    pub fn delivered(&self) -> u64 {
        self.delivered
    }
}

struct Segment {
    first: u64,
    last: u64,
    path: PathBuf,
    bytes: u64,
}

/// The queue kept on disk in a directory.
pub struct Spool {
    dir: PathBuf,
    queue: Queue,
    segments: VecDeque<Segment>,
    current: Option<File>,
    /// Lines found unreadable on open (a torn last line, foreign content), skipped.
    pub corrupt: u64,
}

impl std::fmt::Debug for Spool {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Spool")
            .field("dir", &self.dir)
            .field("queue", &self.queue)
            .finish_non_exhaustive()
    }
}

fn segment_name(first: u64) -> String {
    format!("{first:020}.seg")
}

fn parse_line(line: &str) -> Option<Record> {
    let mut it = line.splitn(3, '\t');
    let seq = it.next()?.parse().ok()?;
    let topic = it.next()?;
    let payload = it.next()?;
    if topic.is_empty() || payload.is_empty() {
        return None;
    }
    Some(Record {
        seq,
        topic: Arc::from(topic),
        payload: Arc::from(payload),
    })
}

impl Spool {
    /// Opens (creating) the spool in `dir`, recovering what was not acknowledged.
    pub fn open(dir: &Path, max_bytes: u64) -> io::Result<Self> {
        fs::create_dir_all(dir)?;
        let head: u64 = fs::read_to_string(dir.join("head"))
            .ok()
            .and_then(|s| s.trim().parse().ok())
            .unwrap_or(1);
        let mut names: Vec<(u64, PathBuf)> = Vec::new();
        for e in fs::read_dir(dir)? {
            let p = e?.path();
            let first = p
                .file_name()
                .and_then(|n| n.to_str())
                .and_then(|n| n.strip_suffix(".seg"))
                .and_then(|n| n.parse::<u64>().ok());
            if let Some(first) = first {
                names.push((first, p));
            }
        }
        names.sort();
        let mut queue = Queue::new(head, max_bytes);
        let mut segments = VecDeque::new();
        let mut corrupt = 0;
        for (first, path) in names {
            let (records, good_len, bad) = read_segment(&path)?;
            corrupt += bad;
            let len = fs::metadata(&path)?.len();
            if good_len < len {
                // A torn last line: cut it off so the next append starts on a fresh line.
                OpenOptions::new()
                    .write(true)
                    .open(&path)?
                    .set_len(good_len)?;
            }
            let mut last = first;
            for r in records {
                last = last.max(r.seq);
                if r.seq >= head {
                    queue.restore(r);
                } else {
                    // Behind the head (acknowledged): only advances the numbering.
                    queue.next_seq = queue.next_seq.max(r.seq + 1);
                }
            }
            segments.push_back(Segment {
                first,
                last,
                path,
                bytes: good_len,
            });
        }
        let mut s = Spool {
            dir: dir.to_path_buf(),
            queue,
            segments,
            current: None,
            corrupt,
        };
        s.collect()?;
        Ok(s)
    }

    /// Records waiting for the broker.
    pub fn queue_len(&self) -> usize {
        self.queue.len()
    }

    /// The queue (to send from, to read the counters).
    pub fn queue(&mut self) -> &mut Queue {
        &mut self.queue
    }

    /// Appends a message; returns how many old ones were dropped to make room.
    pub fn append(&mut self, topic: Arc<str>, payload: Arc<str>) -> io::Result<u64> {
        let (r, dropped) = self.queue.push(topic, payload);
        let line = format!("{}\t{}\t{}\n", r.seq, r.topic, r.payload);
        let roll = self
            .segments
            .back()
            .is_none_or(|s| s.bytes + line.len() as u64 > SEGMENT_BYTES && s.bytes > 0);
        if roll || self.current.is_none() {
            let (path, first) = match (roll, self.segments.back()) {
                (false, Some(s)) => (s.path.clone(), s.first),
                _ => (self.dir.join(segment_name(r.seq)), r.seq),
            };
            let f = OpenOptions::new().create(true).append(true).open(&path)?;
            if roll {
                self.segments.push_back(Segment {
                    first,
                    last: r.seq,
                    path,
                    bytes: 0,
                });
                // The new file's directory entry must survive a power cut too.
                if let Ok(d) = File::open(&self.dir) {
                    let _ = d.sync_all();
                }
            }
            self.current = Some(f);
        }
        if let Some(f) = self.current.as_mut() {
            f.write_all(line.as_bytes())?;
        }
        if let Some(s) = self.segments.back_mut() {
            s.bytes += line.len() as u64;
            s.last = r.seq;
        }
        if dropped > 0 {
            self.collect()?;
        }
        Ok(dropped)
    }

    /// A handle on the segment being appended to, to `sync_data` off the async thread.
    pub fn sync_handle(&self) -> Option<File> {
        self.current.as_ref().and_then(|f| f.try_clone().ok())
    }

    /// The broker acknowledged `seq`.
    pub fn ack(&mut self, seq: u64) -> io::Result<()> {
        if self.queue.ack(seq) {
            self.collect()?;
        }
        Ok(())
    }

    /// Writes the head and deletes segments wholly behind it.
    fn collect(&mut self) -> io::Result<()> {
        let head = self.queue.head();
        let tmp = self.dir.join("head.tmp");
        fs::write(&tmp, format!("{head}\n"))?;
        fs::rename(&tmp, self.dir.join("head"))?;
        while self.segments.len() > 1 && self.segments.front().is_some_and(|s| s.last < head) {
            if let Some(s) = self.segments.pop_front() {
                fs::remove_file(&s.path)?;
            }
        }
        // The last segment too, once empty of pending records: the next append starts anew.
        if self.queue.is_empty() && self.segments.back().is_some_and(|s| s.last < head) {
            if let Some(s) = self.segments.pop_back() {
                fs::remove_file(&s.path)?;
            }
            self.current = None;
        }
        Ok(())
    }
}

/// Reads a segment's records; returns them, the length of its good prefix and the count of
/// lines skipped.
fn read_segment(path: &Path) -> io::Result<(Vec<Record>, u64, u64)> {
    let mut rd = BufReader::new(File::open(path)?);
    let mut out = Vec::new();
    let mut good = 0u64;
    let mut bad = 0u64;
    let mut buf = Vec::new();
    loop {
        buf.clear();
        let n = rd.read_until(b'\n', &mut buf)?;
        if n == 0 {
            break;
        }
        if buf.last() != Some(&b'\n') {
            bad += 1; // torn: cut off by the caller
            break;
        }
        match std::str::from_utf8(&buf[..n - 1]).ok().and_then(parse_line) {
            Some(r) => out.push(r),
            None => bad += 1,
        }
        good = rd.stream_position()?;
    }
    Ok((out, good, bad))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(s: &str) -> Arc<str> {
        Arc::from(s)
    }

    /// Takes everything left to send; its sequence numbers.
    fn unsent(q: &mut Queue) -> Vec<u64> {
        std::iter::from_fn(|| q.next_unsent())
            .map(|r| r.seq)
            .collect()
    }

    fn tmpdir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("starfix-spool-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn queue_resends_from_the_head_and_advances_only_over_contiguous_acks() {
        let mut q = Queue::new(1, u64::MAX);
        for i in 0..4 {
            q.push(t("fix"), t(&format!("{{\"seq\":{i}}}")));
        }
        assert_eq!(unsent(&mut q), [1, 2, 3, 4]);
        // 2 acknowledged before 1: the head waits for 1.
        assert!(!q.ack(2));
        assert_eq!(q.head(), 1);
        assert!(q.ack(1));
        assert_eq!(q.head(), 3);
        assert!(!q.ack(1), "a duplicate acknowledgement changes nothing");
        // Connection lost: 3 and 4 are sent again, 1 and 2 never.
        q.rewind();
        assert_eq!(q.next_unsent().map(|r| r.seq), Some(3));
        q.ack(4);
        q.rewind();
        assert_eq!(unsent(&mut q), [3], "4 is acknowledged, not sent again");
        assert_eq!((q.len(), q.delivered()), (1, 3));
    }

    #[test]
    fn queue_drops_the_oldest_past_its_bound_and_counts_them() {
        let one = Record {
            seq: 1,
            topic: t("fix"),
            payload: t("{}"),
        }
        .size();
        // Room for three records of this size (sequence numbers 1..9 have one digit).
        let mut q = Queue::new(1, 3 * one);
        let mut dropped = 0;
        for _ in 0..5 {
            dropped += q.push(t("fix"), t("{}")).1;
        }
        assert_eq!((dropped, q.dropped(), q.head(), q.len()), (2, 2, 3, 3));
    }

    #[test]
    fn spool_survives_reopen_and_a_torn_last_line() {
        let dir = tmpdir("reopen");
        {
            let mut s = Spool::open(&dir, u64::MAX).expect("open");
            for i in 1..=5 {
                s.append(t("fix"), t(&format!("{{\"n\":{i}}}")))
                    .expect("append");
            }
            s.ack(1).expect("ack");
            s.ack(2).expect("ack");
        }
        // A crash mid-write left half a line.
        let seg = dir.join(segment_name(1));
        let mut f = OpenOptions::new().append(true).open(&seg).expect("seg");
        f.write_all(b"6\tfix\t{\"n\"").expect("write");
        drop(f);
        let mut s = Spool::open(&dir, u64::MAX).expect("reopen");
        assert_eq!(s.corrupt, 1);
        assert_eq!(unsent(s.queue()), [3, 4, 5]);
        // Numbering continues after what was on disk; the new line starts on a fresh line.
        s.append(t("fix"), t("{\"n\":6}")).expect("append");
        drop(s);
        let mut s = Spool::open(&dir, u64::MAX).expect("reopen");
        assert_eq!(s.corrupt, 0);
        assert_eq!(unsent(s.queue()), [3, 4, 5, 6]);
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn acknowledged_segments_are_deleted_and_the_numbering_survives_an_empty_spool() {
        let dir = tmpdir("segments");
        let big = "x".repeat(300 * 1024);
        let mut s = Spool::open(&dir, u64::MAX).expect("open");
        // 300 KiB each: three fit in a 1 MiB segment, the fourth starts a second one.
        for _ in 0..5 {
            s.append(t("fix"), Arc::from(big.as_str())).expect("append");
        }
        let count = || {
            fs::read_dir(&dir)
                .expect("dir")
                .filter(|e| {
                    e.as_ref()
                        .is_ok_and(|e| e.path().extension().is_some_and(|x| x == "seg"))
                })
                .count()
        };
        assert_eq!(count(), 2);
        for seq in 1..=4 {
            s.ack(seq).expect("ack");
        }
        assert_eq!(count(), 1);
        s.ack(5).expect("ack");
        assert_eq!(count(), 0);
        drop(s);
        let mut s = Spool::open(&dir, u64::MAX).expect("reopen");
        assert!(s.queue().is_empty());
        s.append(t("fix"), t("{}")).expect("append");
        assert_eq!(s.queue().next_unsent().map(|r| r.seq), Some(6));
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_full_spool_drops_the_oldest_on_disk_too() {
        let dir = tmpdir("full");
        let payload = "y".repeat(400 * 1024);
        let size = Record {
            seq: 1,
            topic: t("fix"),
            payload: Arc::from(payload.as_str()),
        }
        .size();
        // Room for three such records (sequence numbers stay one digit).
        let mut s = Spool::open(&dir, 3 * size).expect("open");
        let mut dropped = 0;
        for _ in 0..5 {
            dropped += s
                .append(t("fix"), Arc::from(payload.as_str()))
                .expect("append");
        }
        assert_eq!((dropped, s.queue().dropped()), (2, 2));
        drop(s);
        // Reopened, only the three newest are there; the first segment is gone from disk.
        let mut s = Spool::open(&dir, 3 * size).expect("reopen");
        assert_eq!(unsent(s.queue()), [3, 4, 5]);
        assert!(!dir.join(segment_name(1)).exists());
        let _ = fs::remove_dir_all(&dir);
    }
}
