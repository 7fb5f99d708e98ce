//! One network client: the gpsd-style request language over any byte stream (TCP or Unix).
//!
//! ```text
//!   connect            → VERSION
//!   ?WATCH={"enable":true};  → DEVICES, WATCH, then every FIX / SOURCE / STATUS
//!   ?WATCH={"enable":false}; → WATCH (stream stops)
//!   ?WATCH;            → WATCH (the current policy)
//!   ?POLL;             → POLL {"time","active","fix": latest FIX or null}
//!   ?DEVICES;          → DEVICES
//!   ?STATUS;           → STATUS
//!   ?VERSION;          → VERSION
//!   ?SESSION;          → the current SESSION (ERROR while there is none)
//!   ?SESSION={"reset":true}; → RESET {"what":"session"}; a new session starts (a new station)
//!   anything else      → ERROR {"message"}
//! ```
//!
//! A request line is at most [`MAX_REQUEST`] bytes: a longer line is answered with one
//! `ERROR` and discarded up to its newline, without being buffered. Several requests may share
//! a line, each ended by `;`.
//!
//! Output goes through one bounded queue per client ([`CLIENT_QUEUE`] objects) drained by a
//! writer task: when the queue is full the client is not reading, so it is dropped and
//! counted in `clients_dropped` — the fusion task and other clients never wait for it.
//!
//! Limits (`[publish]`): a client that neither sends a request nor has a write to it complete
//! for `client_idle_s` is closed and counted in `clients_idle_closed` (a watcher is sent a
//! STATUS every 10 s, so only a silent connection or one that stopped reading idles). At
//! `max_clients` a new client is sent one `ERROR` object, closed and counted in
//! `clients_refused`.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, SystemTime};

use serde_json::Value;
use tokio::io::{AsyncBufReadExt, AsyncRead, AsyncWrite, AsyncWriteExt, BufReader};
use tokio::sync::{broadcast, mpsc};

use super::Hub;
use crate::messages::{self, Control, Event};

/// Longest request line accepted, in bytes (without the newline).
pub const MAX_REQUEST: usize = 4096;
/// Objects queued for one client before it counts as not reading.
pub const CLIENT_QUEUE: usize = 128;

/// What a bounded read produced.
#[derive(Debug, PartialEq, Eq)]
pub enum Line {
    /// A complete line (without the newline), lossily UTF-8.
    Text(String),
    /// A line exceeded [`MAX_REQUEST`]; the rest of it is being discarded.
    TooLong,
}

/// Reads newline-terminated lines of at most `max` bytes without ever buffering more.
///
/// Cancel-safe: the only await is `fill_buf`, and state changes only after it returns.
#[derive(Debug)]
pub struct LineReader<R> {
    rd: BufReader<R>,
    buf: Vec<u8>,
    max: usize,
    discarding: bool,
}

impl<R: AsyncRead + Unpin> LineReader<R> {
    /// A reader bounded to `max` bytes a line.
    pub fn new(rd: R, max: usize) -> Self {
        LineReader {
            rd: BufReader::with_capacity(4096, rd),
            buf: Vec::new(),
            max,
            discarding: false,
        }
    }

    /// The next line; `None` at end of stream.
    pub async fn next(&mut self) -> std::io::Result<Option<Line>> {
        loop {
            let avail = self.rd.fill_buf().await?;
            if avail.is_empty() {
                return Ok(None);
            }
            let nl = avail.iter().position(|&b| b == b'\n');
            let take = nl.map_or(avail.len(), |i| i + 1);
            if self.discarding {
                self.rd.consume(take);
                if nl.is_some() {
                    self.discarding = false;
                }
                continue;
            }
            let body = &avail[..nl.unwrap_or(avail.len())];
            if self.buf.len() + body.len() > self.max {
                self.buf = Vec::new();
                self.discarding = nl.is_none();
                self.rd.consume(take);
                return Ok(Some(Line::TooLong));
            }
            self.buf.extend_from_slice(body);
            self.rd.consume(take);
            if nl.is_some() {
                let line = String::from_utf8_lossy(&self.buf).into_owned();
                self.buf.clear();
                return Ok(Some(Line::Text(line)));
            }
        }
    }
}

/// A parsed request.
#[derive(Debug, PartialEq)]
pub enum Request {
    /// `?WATCH;` or `?WATCH={…};` with the `enable` it set, if any.
    Watch(Option<bool>),
    /// `?POLL;`
    Poll,
    /// `?DEVICES;`
    Devices,
    /// `?STATUS;`
    Status,
    /// `?VERSION;`
    Version,
    /// `?SESSION;` (false) or `?SESSION={"reset":true};` (true).
    Session(bool),
}

/// Splits a line into requests; each is parsed or explained.
pub fn parse_line(line: &str) -> Vec<Result<Request, String>> {
    let mut out = Vec::new();
    for part in line.split(';') {
        let part = part.trim();
        if part.is_empty() {
            continue;
        }
        out.push(parse_request(part));
    }
    out
}

fn parse_request(s: &str) -> Result<Request, String> {
    let Some(body) = s.strip_prefix('?') else {
        return Err(format!("requests start with '?': {}", clip(s)));
    };
    let (name, arg) = match body.split_once('=') {
        Some((n, a)) => (n, Some(a)),
        None => (body, None),
    };
    match (name, arg) {
        ("WATCH", None) => Ok(Request::Watch(None)),
        ("WATCH", Some(a)) => match serde_json::from_str::<Value>(a) {
            Ok(Value::Object(m)) => match m.get("enable") {
                None => Ok(Request::Watch(None)),
                Some(Value::Bool(b)) => Ok(Request::Watch(Some(*b))),
                Some(_) => Err("WATCH: \"enable\" must be true or false".into()),
            },
            _ => Err(format!("WATCH: argument is not a JSON object: {}", clip(a))),
        },
        ("SESSION", None) => Ok(Request::Session(false)),
        ("SESSION", Some(a)) => match serde_json::from_str::<Value>(a) {
            Ok(Value::Object(m)) => match m.get("reset") {
                None | Some(Value::Bool(false)) => Ok(Request::Session(false)),
                Some(Value::Bool(true)) => Ok(Request::Session(true)),
                Some(_) => Err("SESSION: \"reset\" must be true or false".into()),
            },
            _ => Err(format!(
                "SESSION: argument is not a JSON object: {}",
                clip(a)
            )),
        },
        ("POLL", None) => Ok(Request::Poll),
        ("DEVICES", None) => Ok(Request::Devices),
        ("STATUS", None) => Ok(Request::Status),
        ("VERSION", None) => Ok(Request::Version),
        ("POLL" | "DEVICES" | "STATUS" | "VERSION", Some(_)) => {
            Err(format!("{name} takes no argument"))
        }
        _ => Err(format!("unrecognized request '{}'", clip(name))),
    }
}

/// At most 64 characters of client input, for error messages.
fn clip(s: &str) -> String {
    s.chars().take(64).collect()
}

/// Why a session ended.
#[derive(Debug, PartialEq, Eq)]
pub enum End {
    /// The client closed or the connection failed.
    Closed,
    /// The client did not read: its queue filled.
    Slow,
    /// The service is shutting down.
    Shutdown,
    /// Neither a request nor a completed write for `client_idle_s`.
    Idle,
    /// `max_clients` were being served already.
    Refused,
}

/// How long a refused client's ERROR may take to write.
const REFUSE_WRITE: Duration = Duration::from_secs(1);

/// Serves one client until it leaves, is dropped, or the service stops.
pub async fn serve<R, W>(rd: R, wr: W, hub: Hub, peer: String) -> End
where
    R: AsyncRead + Unpin + Send + 'static,
    W: AsyncWrite + Unpin + Send + 'static,
{
    let counters = &hub.health.counters;
    let max = hub.limits.max_clients;
    if counters
        .clients
        .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
            (n < max).then_some(n + 1)
        })
        .is_err()
    {
        counters.clients_refused.fetch_add(1, Ordering::Relaxed);
        tracing::debug!(%peer, "client refused: max_clients = {max} served already");
        refuse(wr, max).await;
        drop(rd);
        return End::Refused;
    }
    counters.clients_total.fetch_add(1, Ordering::Relaxed);
    let end = converse(rd, wr, &hub).await;
    counters.clients.fetch_sub(1, Ordering::Relaxed);
    match end {
        End::Idle => {
            counters.clients_idle.fetch_add(1, Ordering::Relaxed);
            tracing::info!(%peer, "client closed: idle for {:?}", hub.limits.idle.unwrap_or_default());
        }
        End::Refused => {}
        End::Slow => {
            counters.clients_dropped.fetch_add(1, Ordering::Relaxed);
            tracing::warn!(%peer, "client dropped: not reading (queue of {CLIENT_QUEUE} full)");
        }
        End::Closed => tracing::debug!(%peer, "client left"),
        End::Shutdown => {}
    }
    end
}

/// One ERROR to a client over the limit, then close (bounded: it may not read either).
async fn refuse<W: AsyncWrite + Unpin>(mut wr: W, max: usize) {
    let e = messages::error(&format!(
        "too many clients: max_clients = {max} are connected; try again later"
    ));
    let mut line = e.line.as_bytes().to_vec();
    line.push(b'\n');
    let _ = tokio::time::timeout(REFUSE_WRITE, async {
        let _ = wr.write_all(&line).await;
        let _ = wr.shutdown().await;
    })
    .await;
}

/// Milliseconds since `base` of the latest activity (a request read, a write completed).
#[derive(Debug)]
struct Activity {
    base: tokio::time::Instant,
    last_ms: AtomicU64,
}

impl Activity {
    fn touch(&self) {
        let ms = u64::try_from(self.base.elapsed().as_millis()).unwrap_or(u64::MAX);
        self.last_ms.fetch_max(ms, Ordering::Relaxed);
    }
    fn last(&self) -> tokio::time::Instant {
        self.base + Duration::from_millis(self.last_ms.load(Ordering::Relaxed))
    }
}

async fn converse<R, W>(rd: R, wr: W, hub: &Hub) -> End
where
    R: AsyncRead + Unpin + Send + 'static,
    W: AsyncWrite + Unpin + Send + 'static,
{
    let (out_tx, out_rx) = mpsc::channel::<Event>(CLIENT_QUEUE);
    let activity = Arc::new(Activity {
        base: tokio::time::Instant::now(),
        last_ms: AtomicU64::new(0),
    });
    let writer = tokio::spawn(write_loop(wr, out_rx, activity.clone()));
    let abort = writer.abort_handle();
    let end = drive(rd, hub, out_tx, writer, &activity).await;
    // The writer may be stuck in a write to a client that does not read: stop it.
    abort.abort();
    end
}

async fn drive<R: AsyncRead + Unpin>(
    rd: R,
    hub: &Hub,
    out: mpsc::Sender<Event>,
    mut writer: tokio::task::JoinHandle<()>,
    activity: &Activity,
) -> End {
    let mut lines = LineReader::new(rd, MAX_REQUEST);
    // Far enough away to mean never, without overflowing an Instant.
    let idle = hub
        .limits
        .idle
        .unwrap_or(Duration::from_secs(100 * 365 * 86_400));
    let idle_check = tokio::time::sleep(idle);
    tokio::pin!(idle_check);
    let mut events: Option<broadcast::Receiver<Event>> = None;
    let mut shutdown = hub.shutdown.clone();
    let send = |e: Event| out.try_send(e).is_ok();
    if !send(messages::version()) {
        return End::Slow;
    }
    loop {
        tokio::select! {
            biased;
            _ = shutdown.changed() => return End::Shutdown,
            _ = &mut writer => return End::Closed,
            _ = &mut idle_check => {
                let due = activity.last() + idle;
                if tokio::time::Instant::now() >= due {
                    return End::Idle;
                }
                idle_check.as_mut().reset(due);
            }
            ev = recv(&mut events) => match ev {
                Ok(e) => if !send(e) { return End::Slow },
                Err(broadcast::error::RecvError::Lagged(_)) => return End::Slow,
                Err(broadcast::error::RecvError::Closed) => return End::Shutdown,
            },
            line = lines.next() => {
                let line = match line {
                    Ok(Some(l)) => l,
                    Ok(None) | Err(_) => return End::Closed,
                };
                activity.touch();
                let reqs = match line {
                    Line::Text(t) => parse_line(&t),
                    Line::TooLong => vec![Err(format!("request line longer than {MAX_REQUEST} bytes"))],
                };
                for r in reqs {
                    if !answer(r, hub, &mut events, &send) {
                        return End::Slow;
                    }
                }
            }
        }
    }
}

/// Waits for the next broadcast event, or forever while not watching.
async fn recv(
    events: &mut Option<broadcast::Receiver<Event>>,
) -> Result<Event, broadcast::error::RecvError> {
    match events {
        Some(rx) => rx.recv().await,
        None => std::future::pending().await,
    }
}

fn answer(
    r: Result<Request, String>,
    hub: &Hub,
    events: &mut Option<broadcast::Receiver<Event>>,
    send: &impl Fn(Event) -> bool,
) -> bool {
    match r {
        Err(msg) => {
            hub.health
                .counters
                .bad_requests
                .fetch_add(1, Ordering::Relaxed);
            send(messages::error(&msg))
        }
        Ok(Request::Watch(enable)) => {
            if let Some(on) = enable {
                if on && events.is_none() {
                    *events = Some(hub.events.subscribe());
                } else if !on {
                    *events = None;
                }
                if on && !send(hub.health.devices()) {
                    return false;
                }
            }
            send(messages::watch(events.is_some()))
        }
        Ok(Request::Poll) => {
            let latest = hub.latest_fix.borrow().clone();
            send(messages::poll(
                SystemTime::now(),
                hub.health.active(),
                latest.as_ref(),
            ))
        }
        Ok(Request::Session(reset)) => session_answer(reset, hub, send),
        Ok(Request::Devices) => send(hub.health.devices()),
        Ok(Request::Status) => send(hub.health.status()),
        Ok(Request::Version) => send(messages::version()),
    }
}

async fn write_loop<W: AsyncWrite + Unpin>(
    mut wr: W,
    mut rx: mpsc::Receiver<Event>,
    activity: Arc<Activity>,
) {
    let mut buf = Vec::with_capacity(1024);
    while let Some(e) = rx.recv().await {
        buf.clear();
        buf.extend_from_slice(e.line.as_bytes());
        buf.push(b'\n');
        // Coalesce what is already queued into one write.
        while buf.len() < 16 * 1024 {
            match rx.try_recv() {
                Ok(e) => {
                    buf.extend_from_slice(e.line.as_bytes());
                    buf.push(b'\n');
                }
                Err(_) => break,
            }
        }
        if wr.write_all(&buf).await.is_err() {
            return;
        }
        activity.touch();
    }
    let _ = wr.shutdown().await;
}

/// `?SESSION;` and `?SESSION={"reset":true};`.
fn session_answer(reset: bool, hub: &Hub, send: &impl Fn(Event) -> bool) -> bool {
    if reset {
        return match hub.control.try_send(Control::ResetSession) {
            Ok(()) => send(Event::new(
                "RESET",
                &serde_json::json!({"class": "RESET", "what": "session"}),
            )),
            Err(_) => send(messages::error(
                "SESSION: the service is busy; reset not done",
            )),
        };
    }
    let latest = hub.latest_session.borrow().clone();
    match latest {
        Some(e) => send(e),
        None => send(messages::error(
            "SESSION: no session yet (no fix published)",
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_gpsd_requests() {
        assert_eq!(
            parse_line("?WATCH={\"enable\":true,\"json\":true};"),
            vec![Ok(Request::Watch(Some(true)))]
        );
        assert_eq!(
            parse_line("?POLL;?DEVICES;"),
            vec![Ok(Request::Poll), Ok(Request::Devices)]
        );
        assert_eq!(parse_line("?WATCH"), vec![Ok(Request::Watch(None))]);
        assert!(parse_line("?FOO;")[0].is_err());
        assert!(parse_line("WATCH;")[0].is_err());
        assert!(parse_line("?WATCH={\"enable\":1};")[0].is_err());
        assert!(parse_line("?WATCH={;")[0].is_err());
        assert!(parse_line("   ").is_empty());
    }

    #[tokio::test]
    async fn long_lines_are_reported_once_and_discarded() {
        let mut input = vec![b'x'; 10_000];
        input.push(b'\n');
        input.extend_from_slice(b"?POLL;\n");
        let mut r = LineReader::new(&input[..], MAX_REQUEST);
        assert_eq!(r.next().await.ok().flatten(), Some(Line::TooLong));
        assert_eq!(
            r.next().await.ok().flatten(),
            Some(Line::Text("?POLL;".into()))
        );
        assert_eq!(r.next().await.ok().flatten(), None);
        // Never held more than the bound.
        assert!(r.buf.capacity() <= MAX_REQUEST + 4096);
    }

    #[tokio::test]
    async fn a_line_of_exactly_the_bound_is_accepted() {
        let mut input = vec![b'a'; MAX_REQUEST];
        input.push(b'\n');
        let mut r = LineReader::new(&input[..], MAX_REQUEST);
        assert!(
            matches!(r.next().await.ok().flatten(), Some(Line::Text(t)) if t.len() == MAX_REQUEST)
        );
    }
}
