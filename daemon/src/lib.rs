//! starfix's service and tools: sources, the fusion task, publishers, systemd, and the
//! command-line entry points over the pipeline (`starfix-pipeline`) and the simulated rig
//! (`starfix-sim`).
//!
//! **Architecture Invariant:** this is the only crate with tasks, sockets, threads and the
//! host's clock. Decoding, the clock model, windows and the FIX objects live in the pipeline
//! crate, which cannot reach any of them; here they are driven, never reimplemented.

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
