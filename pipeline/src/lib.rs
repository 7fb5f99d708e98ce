//! starfix's pipeline: what the service and `starfix solve` share, from decoded observations
//! to FIX and WINDOW objects.
//!
//! **Architecture Invariant:** this crate has no async runtime, no sockets and no threads, and
//! reads no clock: time arrives with every observation. It reads files only where its caller
//! names them (the configuration, the IERS tables, recordings) and writes only to a `Write` it
//! is handed. A window is solved with one IERS table: the one in use when it opened (or one
//! its caller hands the job whole, [`WindowJob::with_reducer`]), never a mix. Its `Cargo.toml`
//! depends on no tokio and no I/O crate, so the compiler keeps the live service and `starfix
//! solve` on the same code; only where the bytes come from differs.
//!
//! Modules, in the order data flows:
//! - `config`: the rig configuration (TOML), parsed and validated; `error`: [`ConfigError`].
//! - `decoders`: protocol key + table → `SourceDecoder`; the `Decode` trait readers drive.
//! - `recording`: recordings → one time-ordered stream (`keys`, `stream`, `files`, `merge`).
//! - `clock`: the clock model, a UTC time and its σ for every observation.
//! - `settings`: [`Settings`], [`SourceSpec`], [`Input`] (the stateless first step).
//! - `pipeline`: [`Pipeline`], the state machine (windows, tilt buffer, jobs, output order).
//! - `job`: [`WindowJob`], a closed window → FIX or discarded WINDOW.
//! - `window`, `solve`: a window's frames and samples, and its solve through fusion.
//! - `eop`: the IERS files → the reducer, and what the table covers.
//! - `fixout`: FIX / WINDOW objects (NDJSON, CSV, GeoJSON); `session`: faces adjusted together.
//! - `air`: a meteo source's readings averaged per window; the refraction and σ they give.
//! - `gravity`: `[site]`'s gravity model (bundled EGM96 or GeographicLib's files), the
//!   geodetic position it gives, and the geodetic references (GGA, `[site]`).
//! - `timefmt`: ISO-8601 text of every time the crate writes, and its parse.
//!
//! ```text
//!  [[source]] ──► config ──► decoders::SourceDecoder  (bytes / CAN frames → Observation)
//!                                 │          recording: files read through the same decoders,
//!                                 ▼          merged in time order (offline)
//!                             clock          (every observation gets a UTC time and its σ)
//!                                 ▼
//!                             Pipeline       (windows, tilt matched to them: pipeline;
//!                                 ▼           motion check, fusion's solve: job, solve)
//!                             fixout         (FIX / WINDOW objects: NDJSON, CSV, GeoJSON)
//! ```
//!
//! [`Pipeline`] is sans-I/O in the quinn style. The caller — the service (live sources) or
//! `starfix solve` (recordings) — passes each decoded observation with the index of its
//! source and its receive time, then polls for output.
//!
//! ```text
//!   handle_observation(source, receive_us, Observation)   (in time order)
//!        │   Time  → clock model          Tilt → timed tilt buffer
//!        │   Attitude → timed frame → current window ── full (frames | seconds) ──┐
//!        ▼                                                                         ▼
//!   poll_output() ◄── FIX | WINDOW (discarded: motion, too few frames/samples) ◄── solve
//!   finish()      — end of recording: the partial window, published only if it meets
//!                   the minimum, flagged `partial`
//! ```
//!
//! Order of calls: any number of `handle_observation`, `poll_output` until `None` whenever
//! convenient, `finish` once at the end, then `poll_output` until `None`.
//!
//! `handle_observation` is [`Settings::input`] (the stateless step: an inclinometer's
//! angles taken to a specific force) then [`Pipeline::handle_input`]; a caller with a
//! thread to spare does the first where it reads (`starfix solve` does).

pub mod air;
pub mod clock;
pub mod config;
pub mod decoders;
pub mod eop;
mod error;
pub mod fixout;
pub mod gravity;
mod job;
mod pipeline;
pub mod recording;
pub mod session;
mod settings;
pub mod solve;
pub mod timefmt;
pub mod window;

pub use error::ConfigError;
pub use job::{WindowDone, WindowJob};
pub use pipeline::{Counters, Pipeline};
pub use settings::{Input, Inputs, Settings, SourceSpec};
