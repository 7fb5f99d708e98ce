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
//! never by adding a correction back.

pub mod events;
pub mod record;
pub mod rig;
pub mod scenario;
pub mod sensors;
pub mod sky;
pub mod writers;

pub use events::{Event, Generator};
pub use record::{simulate, simulate_with, Recordings, Truth};
pub use scenario::Scenario;
pub use sensors::Sky;
pub use sky::StarSky;
