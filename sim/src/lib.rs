//! The simulated rig: a static rig at a known position and attitude whose sensors follow the
//! paper's error model, written in every protocol starfix reads (docs/simulation.md).
//!
//! ```text
//! Scenario ──► Rig (truth, per-epoch biases) ──► SensorModel (samples, noise, faults)
//!          ──► writers (bytes / CAN frames, byte faults) ──► Generator (time-ordered events)
//!          ──► Recordings (files, rig.toml, truth.json)
//! ```
//!
//! The tracker is simulated at star level through a [`Sky`] (the star-field forward model),
//! never by adding a correction back. Frames, rotations and angle units are fusion's
//! (`fusion::solver`, `fusion::rotation`, `fusion::units`), so the simulated truth is built
//! by the same formulas the solve inverts.
//!
//! # Architecture Invariant
//!
//! The simulator yields bytes and CAN frames and never decides where they go: no tokio, no
//! sockets, no threads, no clock. Time is a parameter; the daemon's demo source and `starfix
//! simulate` pace, send or write the events. Cargo.toml carries no async runtime and
//! sim/clippy.toml refuses the clock, threads and sockets.
//!
//! # Modules
//!
//! Dependencies point one way, each module only on those above it:
//!
//! - [`kinds`]: sensor roles, protocols and their transports (a leaf).
//! - [`random`]: the seeded random streams and normal draws (a leaf).
//! - [`scenario`]: the scenario file, parsed and checked.
//! - [`rig`]: the rig's true frames and the per-epoch bias draws.
//! - [`sky`]: what a tracker sees ([`Sky`]) and its star-level model ([`StarSky`]).
//! - [`sensors`]: per-sensor samples with the error model and sample-level faults.
//! - [`writers`]: samples encoded on the wire, with byte-level faults.
//! - [`events`]: every sensor's wire units merged in time order ([`Generator`]).
//! - [`record`]: recordings, `rig.toml` and `truth.json` ([`simulate`]).

pub mod events;
pub mod kinds;
pub mod random;
pub mod record;
pub mod rig;
pub mod scenario;
pub mod sensors;
pub mod sky;
pub mod writers;

pub use events::{Event, Generator};
pub use record::{simulate, simulate_with, Recordings, Truth};
pub use scenario::Scenario;
pub use sky::{Sky, StarSky};
