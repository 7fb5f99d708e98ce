//! Publishers: where fixes and health objects go.
//!
//! The fusion task serialises every object once into an [`Event`] and hands it on:
//! network clients ([`tcp`], [`unix`]) subscribe to a `broadcast` channel, each through its
//! own bounded queue ([`client`]); the local sinks ([`stdout`], [`filelog`]) get a bounded
//! `mpsc` each; the MQTT sink ([`mqtt`]) gets one too and keeps what it has not delivered
//! in its on-disk [`spool`]. Nothing here can block the fusion task: a client that does not read is
//! dropped and counted, a sink that cannot keep up drops and counts.

pub mod client;
pub mod filelog;
pub mod messages;
pub mod mqtt;
pub mod spool;
pub mod stdout;
pub mod tcp;
pub mod unix;

use std::sync::Arc;

use tokio::sync::{broadcast, watch};

pub use messages::Event;

use crate::service::health::HealthBoard;

/// Capacity of the broadcast channel every client subscribes to.
pub const BROADCAST_CAPACITY: usize = 256;

/// What every network client session needs: the stream, the latest fix, health, shutdown.
#[derive(Debug, Clone)]
pub struct Hub {
    /// Every published object (FIX, SOURCE, STATUS), in order.
    pub events: broadcast::Sender<Event>,
    /// The latest FIX, for `?POLL;`.
    pub latest_fix: watch::Receiver<Option<Event>>,
    /// Sources and counters, for `?DEVICES;` and `STATUS`.
    pub health: Arc<HealthBoard>,
    /// Becomes `true` when the service shuts down.
    pub shutdown: watch::Receiver<bool>,
}
