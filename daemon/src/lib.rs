//! starfix's service and tools: sources, the fusion task, publishers, systemd, and the
//! command-line entry points over the pipeline (`starfix-pipeline`) and the simulated rig
//! (`starfix-sim`).
//!
//! **Architecture Invariant:** this is the only crate with tasks, sockets, threads and the
//! host's clock, and every channel it makes is bounded: a slow reader drops and counts, or
//! waits, and memory stays flat. Decoding, the clock model, windows and the FIX objects live
//! in the pipeline crate, which cannot reach any of them; here they are driven, never
//! reimplemented.
//!
//! Modules, lowest first (each uses only those above it, and `cmd` any of them):
//!
//! - [`clock`]: the host's clock as POSIX µs and ISO-8601 UTC (the pipeline's formatter).
//! - [`messages`]: what the tasks hand each other: [`messages::Event`], the non-FIX stream
//!   objects, clients' [`messages::Control`] requests.
//! - [`health`]: per-source and service health, STATUS `eop`; written by sources and the
//!   fusion task, read by publishers.
//! - [`systemd`]: `sd_notify` (READY, STATUS, WATCHDOG, STOPPING).
//! - [`logging`]: `tracing` to the journal or stderr.
//! - [`exit`]: exit codes (sysexits) from errors.
//! - [`sources`]: one task per `[[source]]` (serial, SocketCAN, recording, simulated rig)
//!   feeding the fusion task.
//! - [`publish`]: TCP/Unix clients, stdout, the file log, MQTT with its spool.
//! - [`service`]: `starfixd`'s wiring, the fusion task, its pipeline core, `--demo`.
//! - [`plot`]: the budget figure (SVG/PNG).
//! - [`cmd`]: the `starfix` subcommands.

/// The build's source revision (`daemon/build.rs`): the abbreviated git commit, with
/// `-dirty` when the checkout had changes, or `unknown` (built outside a checkout).
pub const REV: &str = env!("STARFIX_REV");

/// What `--version` prints after the program name: the release and the revision.
pub const LONG_VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (rev ",
    env!("STARFIX_REV"),
    ")"
);

pub mod clock;
pub mod cmd;
pub mod exit;
pub mod health;
pub mod logging;
pub mod messages;
pub mod plot;
pub mod publish;
pub mod service;
pub mod sources;
pub mod systemd;
