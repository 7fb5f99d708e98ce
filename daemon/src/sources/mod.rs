//! Source tasks: one per `[[source]]`, reading a device (serial, SocketCAN) or a recording,
//! decoding, and sending each observation to the fusion task on a bounded channel.
//!
//! A source never fails the service: when its device disappears (unplug, EOF, read error,
//! open error) it reports `down`, retries with exponential backoff ([`Backoff`]) and reports
//! `open` again when it is back. Live sources use `try_send` and count what the fusion task
//! could not take (`dropped`), so a stalled consumer never stalls a device read; recordings
//! use `send().await`, so `pace = "fast"` plays as fast as fusion consumes and drops nothing.

pub mod can;
pub mod pps;
pub mod replay;
pub mod serial;
pub mod sim;

use std::sync::Arc;
use std::time::Duration;

use pipeline::decoders::SourceDecoder;
use protocols::Observation;
use tokio::sync::{mpsc, watch};

use crate::health::{SourceHealth, SourceState};

/// What the fusion task receives.
#[derive(Debug, Clone, PartialEq)]
pub enum Input {
    /// One decoded observation.
    Observation {
        /// Source index (configuration order).
        source: usize,
        /// Receive time, POSIX microseconds (kernel, host, or a candump log's time stamp);
        /// `None` for a raw serial capture, which records none.
        received_us: Option<i64>,
        /// What was decoded.
        obs: Observation,
    },
    /// A PPS assert edge of a time source's `pps` device.
    Pps {
        /// Source index (the time source the device belongs to).
        source: usize,
        /// The kernel's stamp of the edge, POSIX microseconds.
        host_us: i64,
    },
    /// A source changed state (open, down, finished): publish its `SOURCE` object.
    State {
        /// Source index.
        source: usize,
    },
}

/// Capacity of the channel from all sources to the fusion task.
pub const INPUT_CAPACITY: usize = 1024;

/// Exponential backoff between reconnection attempts: 250 ms doubling to 5 s.
#[derive(Debug, Clone)]
pub struct Backoff {
    next: Duration,
}

impl Backoff {
    /// First delay.
    pub const MIN: Duration = Duration::from_millis(250);
    /// Longest delay.
    pub const MAX: Duration = Duration::from_secs(5);

    /// A fresh backoff.
    pub fn new() -> Self {
        Backoff { next: Self::MIN }
    }

    /// The delay to wait now; the following one doubles.
    pub fn delay(&mut self) -> Duration {
        let d = self.next;
        self.next = (self.next * 2).min(Self::MAX);
        d
    }

    /// Back to the shortest delay (after a successful open).
    pub fn reset(&mut self) {
        self.next = Self::MIN;
    }
}

impl Default for Backoff {
    fn default() -> Self {
        Self::new()
    }
}

/// What every source task holds: its identity, decoder, channel and health.
pub struct SourceCtx {
    /// Source index.
    pub index: usize,
    /// Its health record.
    pub health: Arc<SourceHealth>,
    /// Its decoder (the pipeline's, so a recording decodes here as `starfix solve` decodes it).
    pub decoder: SourceDecoder,
    /// To the fusion task.
    pub tx: mpsc::Sender<Input>,
    /// `true` once the service stops.
    pub shutdown: watch::Receiver<bool>,
}

impl std::fmt::Debug for SourceCtx {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SourceCtx")
            .field("index", &self.index)
            .field("source", &self.health.info.name)
            .finish()
    }
}

impl SourceCtx {
    /// The source's name, for logs.
    pub fn name(&self) -> &str {
        &self.health.info.name
    }

    /// Whether the service is stopping.
    pub fn stopping(&self) -> bool {
        *self.shutdown.borrow()
    }

    /// Records a state change, logs it and tells the fusion task.
    pub fn set_state(&self, state: SourceState, error: Option<String>) {
        let prev = self.health.state();
        let changed = self.health.set_state(state, error.clone());
        if !changed {
            return;
        }
        let info = &self.health.info;
        match (prev, state) {
            (SourceState::Down, SourceState::Open) => {
                tracing::info!(source = %info.name, path = %info.path, "source recovered")
            }
            (_, SourceState::Open) => {
                tracing::info!(source = %info.name, path = %info.path, "source open")
            }
            (_, SourceState::Down) => tracing::warn!(
                source = %info.name, path = %info.path,
                "source down: {}; retrying", error.as_deref().unwrap_or("unknown")
            ),
            (_, SourceState::Finished) => {
                tracing::info!(source = %info.name, path = %info.path, "recording finished")
            }
            (_, SourceState::Opening) => {}
        }
        let _ = self.tx.try_send(Input::State { source: self.index });
    }

    /// Live delivery: never waits; counts what the fusion queue could not take.
    pub fn deliver_live(&self, obs: Vec<Observation>, received_us: i64) {
        for obs in obs {
            let msg = Input::Observation {
                source: self.index,
                received_us: Some(received_us),
                obs,
            };
            if self.tx.try_send(msg).is_err() {
                self.health.record_dropped(1);
            }
        }
    }

    /// Recording delivery: waits for room (backpressure); `false` once fusion is gone.
    pub async fn deliver_wait(&mut self, obs: Observation, received_us: Option<i64>) -> bool {
        let msg = Input::Observation {
            source: self.index,
            received_us,
            obs,
        };
        self.tx.send(msg).await.is_ok()
    }

    /// Sleeps `d` unless the service stops first; returns `false` on shutdown.
    pub async fn sleep(&mut self, d: Duration) -> bool {
        if self.stopping() {
            return false;
        }
        tokio::select! {
            _ = tokio::time::sleep(d) => !self.stopping(),
            _ = self.shutdown.changed() => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_to_the_cap_and_resets() {
        let mut b = Backoff::new();
        let seq: Vec<u128> = (0..7).map(|_| b.delay().as_millis()).collect();
        assert_eq!(seq, vec![250, 500, 1000, 2000, 4000, 5000, 5000]);
        b.reset();
        assert_eq!(b.delay(), Backoff::MIN);
    }
}
