//! What starfix's tests, benches and examples share (never shipped: `publish = false`).
//!
//! A small static rig whose recordings tests place frame by frame: a Sagitta raw capture, a
//! J1939 SSI2 `candump -l` log and a stamped NMEA ZDA recording, with faults at chosen frame
//! indices, across a leap second or over several faces, and the `rig.toml` that reads them.
//! Scenario-driven simulation (random faults, every protocol) is `sim`'s; this rig shares
//! its conventions — fusion's forward model for the truth, `sim::rig::true_mount` for the
//! misalignment, `sim::random::normal` for the noise — so the two cannot drift apart.
//!
//! Also the one way tests build a [`reducer`] from the bundled EOP files, and the in-process
//! [`solve`] and error measures tests assert with.
//!
//! - `eop`: the bundled IERS files, [`reducer`], [`reducer_from`], [`trimmed_finals`],
//!   [`leap_table`].
//! - `rig`: [`Rig`], [`Faults`] and the rig's [`truth`].
//! - `wire`: SSI2 and ZDA recording lines.
//! - `record`: [`record`], [`record_with`] (the air changing), [`record_faces`], [`write()`],
//!   [`campaign`].
//! - `wire`: also [`stamped_xdr`], a meteo sensor's stamped XDR recording.
//! - `leap`: [`record_across`] and [`write_across`] (a leap second).
//! - `solve`: [`solve`], [`run_pipeline`], [`solve_session`], [`scratch`], error measures.

mod eop;
mod leap;
mod record;
mod rig;
mod solve;
mod wire;

pub use eop::{eop_file, leap_table, reducer, reducer_from, trimmed_finals, EOP_DIR};
pub use leap::{record_across, write_across, Across, Host, Label};
pub use record::{campaign, record, record_faces, record_with, write, Recordings};
pub use rig::{truth, Faults, Rig};
pub use solve::{
    errors_arcsec, fixes, position_error_arcsec, run_pipeline, scratch, solve, solve_session,
};
pub use wire::{stamped_xdr, SSI2_LSB_DEG};
