//! Publishers: where fixes and health objects go.
//!
//! The fusion task serialises every object once into an [`Event`] and hands it on:
//! network clients ([`tcp`], [`unix`]) subscribe to a `broadcast` channel, each through its
//! own bounded queue ([`client`]); the local sinks ([`stdout`], [`filelog`]) get a bounded
//! `mpsc` each; the MQTT sink ([`mqtt`]) gets one too and keeps what it has not delivered
//! in its on-disk [`spool`]. Nothing here can block the fusion task: a client that does not
//! read is dropped and counted, a sink that cannot keep up drops and counts.

pub mod client;
pub mod filelog;
pub mod mqtt;
pub mod spool;
pub mod stdout;
pub mod tcp;
pub mod unix;

use std::sync::Arc;

use tokio::sync::{broadcast, watch};

use crate::health::HealthBoard;
use crate::messages::{Control, Event};

/// Capacity of the broadcast channel every client subscribes to.
pub const BROADCAST_CAPACITY: usize = 256;

/// What every network client session needs: the stream, the latest fix, health, shutdown.
#[derive(Debug, Clone)]
pub struct Hub {
    /// Every published object (FIX, SOURCE, STATUS), in order.
    pub events: broadcast::Sender<Event>,
    /// The latest FIX, for `?POLL;`.
    pub latest_fix: watch::Receiver<Option<Event>>,
    /// The latest SESSION, for `?SESSION;`.
    pub latest_session: watch::Receiver<Option<Event>>,
    /// Requests to the fusion task (`?SESSION={"reset":true};`).
    pub control: tokio::sync::mpsc::Sender<Control>,
    /// Sources and counters, for `?DEVICES;` and `STATUS`.
    pub health: Arc<HealthBoard>,
    /// Becomes `true` when the service shuts down.
    pub shutdown: watch::Receiver<bool>,
    /// `[publish] client_idle_s` and `max_clients`.
    pub limits: Limits,
}

/// Limits on network clients.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// Close a client neither sending nor sent anything this long (`None`: never).
    pub idle: Option<std::time::Duration>,
    /// Clients served at once.
    pub max_clients: usize,
}

impl Limits {
    /// From `[publish]` (the defaults without one).
    pub fn from_config(p: Option<&pipeline::config::Publish>) -> Self {
        use pipeline::config::{CLIENT_IDLE_S_DEFAULT, MAX_CLIENTS_DEFAULT};
        let (idle_s, max) = p.map_or((CLIENT_IDLE_S_DEFAULT, MAX_CLIENTS_DEFAULT), |p| {
            (p.client_idle_s, p.max_clients)
        });
        Limits {
            idle: (idle_s > 0.0).then(|| std::time::Duration::from_secs_f64(idle_s)),
            max_clients: max,
        }
    }
}
