//! The simulated rig as a live source (`starfixd --demo`): the simulator's wire output for
//! every sensor, generated on a thread of its own and paced in real time, then decoded and
//! delivered exactly like bytes from a serial port or frames from a CAN bus.

use std::time::{Duration, SystemTime};

use tokio::sync::mpsc;

use super::SourceCtx;
use crate::clock::posix_us;
use crate::health::SourceState;
use ::sim::writers::Wire;
use ::sim::{Generator, Scenario, StarSky};

/// What the simulated rig needs: the scenario and the Earth orientation text.
#[derive(Debug, Clone)]
pub struct SimRig {
    /// The scenario; its `start` should be about now, so sim time is host time.
    pub scenario: Scenario,
    /// `finals2000A.all` text.
    pub finals: &'static str,
    /// `Leap_Second.dat` text.
    pub leap: Option<&'static str>,
    /// Simulated seconds per second of host time (1: real time).
    pub pace: f64,
}

/// The simulated host clock: real time from the scenario's start, `pace` times as fast. At
/// pace 1 it is the host clock itself; faster, the rig's receive stamps still follow the
/// simulated time, so the pipeline sees the rig it would in real time.
#[derive(Debug, Clone, Copy)]
struct SimClock {
    start_us: i64,
    pace: f64,
}

impl SimClock {
    /// Simulated time at host time `host_us`.
    fn sim_us(&self, host_us: i64) -> i64 {
        self.start_us + ((host_us - self.start_us) as f64 * self.pace).round() as i64
    }

    /// Host time at which simulated time `sim_us` is due.
    fn host_us(&self, sim_us: i64) -> i64 {
        self.start_us + ((sim_us - self.start_us) as f64 / self.pace).round() as i64
    }
}

/// Runs the rig: `ctxs` has one context per scenario sensor, in order.
pub async fn run(rig: SimRig, ctxs: Vec<SourceCtx>) {
    let (tx, mut rx) = mpsc::channel::<(usize, Wire)>(256);
    let mut shutdown = match ctxs.first() {
        Some(c) => c.shutdown.clone(),
        None => return,
    };
    let clock = match rig.scenario.start_us() {
        Ok(start_us) => SimClock {
            start_us,
            pace: rig.pace,
        },
        Err(e) => {
            for c in &ctxs {
                c.set_state(SourceState::Down, Some(format!("simulator: {e}")));
            }
            return;
        }
    };
    let thread = std::thread::Builder::new()
        .name("starfix-sim".into())
        .spawn(move || generate(rig, clock, tx));
    if let Err(e) = thread {
        for c in &ctxs {
            c.set_state(SourceState::Down, Some(format!("simulator thread: {e}")));
        }
        return;
    }
    for c in &ctxs {
        c.health.set_timestamps("host");
        c.set_state(SourceState::Open, None);
    }
    let mut ctxs = ctxs;
    loop {
        let msg = tokio::select! {
            m = rx.recv() => m,
            _ = shutdown.changed() => return,
        };
        let Some((sensor, wire)) = msg else { break };
        let Some(ctx) = ctxs.get_mut(sensor) else {
            continue;
        };
        let now = SystemTime::now();
        let stamp = clock.sim_us(posix_us(now));
        match wire {
            Wire::Bytes(b) => {
                let obs = ctx.decoder.feed(&b);
                ctx.health
                    .record_read(b.len(), obs.len(), now, &ctx.decoder.stats());
                ctx.deliver_live(obs, stamp);
            }
            Wire::Can { id, data } => {
                let obs = ctx.decoder.handle_can(id, &data);
                ctx.health.record_read(
                    data.len(),
                    usize::from(obs.is_some()),
                    now,
                    &ctx.decoder.stats(),
                );
                ctx.deliver_live(obs.into_iter().collect(), stamp);
            }
            _ => {}
        }
    }
    for c in &ctxs {
        c.set_state(SourceState::Finished, None);
    }
}

/// The generator thread: every event at its time; ends with the scenario or the receiver.
fn generate(rig: SimRig, clock: SimClock, tx: mpsc::Sender<(usize, Wire)>) {
    let sky = match StarSky::from_text(&rig.scenario, rig.finals, rig.leap) {
        Ok(s) => s,
        Err(e) => {
            tracing::error!("simulator: {e:#}");
            return;
        }
    };
    let gen = match Generator::new(&rig.scenario, &sky) {
        Ok(g) => g,
        Err(e) => {
            tracing::error!("simulator: {e:#}");
            return;
        }
    };
    let (mut sent, mut behind) = (false, 0u64);
    for ev in gen {
        let ev = match ev {
            Ok(ev) => ev,
            Err(e) => {
                tracing::error!("simulator stopped: {e:#}");
                return;
            }
        };
        let wait = clock.host_us(ev.time_us) - posix_us(SystemTime::now());
        // Events already overdue (the sky took a while to set up) are skipped, not sent in
        // a burst: a burst would stamp seconds of frames with one receive time. Later, a
        // simulator that cannot keep up with its pace says so (at 1, 2, 4, 8… skipped).
        if wait < -50_000 {
            if sent {
                behind += 1;
                if behind.is_power_of_two() {
                    tracing::warn!(
                        "simulator: {behind} events skipped, behind the clock at pace x{}",
                        clock.pace
                    );
                }
            }
            continue;
        }
        sent = true;
        if wait > 0 {
            std::thread::sleep(Duration::from_micros(wait.unsigned_abs()));
        }
        if tx.blocking_send((ev.sensor, ev.wire)).is_err() {
            return;
        }
    }
}
