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
}

/// Runs the rig: `ctxs` has one context per scenario sensor, in order.
pub async fn run(rig: SimRig, ctxs: Vec<SourceCtx>) {
    let (tx, mut rx) = mpsc::channel::<(usize, Wire)>(256);
    let mut shutdown = match ctxs.first() {
        Some(c) => c.shutdown.clone(),
        None => return,
    };
    let thread = std::thread::Builder::new()
        .name("starfix-sim".into())
        .spawn(move || generate(rig, tx));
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
        match wire {
            Wire::Bytes(b) => {
                let obs = ctx.decoder.feed(&b);
                ctx.health
                    .record_read(b.len(), obs.len(), now, &ctx.decoder.stats());
                ctx.deliver_live(obs, posix_us(now));
            }
            Wire::Can { id, data } => {
                let obs = ctx.decoder.handle_can(id, &data);
                ctx.health.record_read(
                    data.len(),
                    usize::from(obs.is_some()),
                    now,
                    &ctx.decoder.stats(),
                );
                ctx.deliver_live(obs.into_iter().collect(), posix_us(now));
            }
            _ => {}
        }
    }
    for c in &ctxs {
        c.set_state(SourceState::Finished, None);
    }
}

/// The generator thread: every event at its time; ends with the scenario or the receiver.
fn generate(rig: SimRig, tx: mpsc::Sender<(usize, Wire)>) {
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
    for ev in gen {
        let ev = match ev {
            Ok(ev) => ev,
            Err(e) => {
                tracing::error!("simulator stopped: {e:#}");
                return;
            }
        };
        let wait = ev.time_us - posix_us(SystemTime::now());
        // Events already overdue (the sky took a while to set up) are skipped, not sent in
        // a burst: a burst would stamp seconds of frames with one receive time.
        if wait < -50_000 {
            continue;
        }
        if wait > 0 {
            std::thread::sleep(Duration::from_micros(wait.unsigned_abs()));
        }
        if tx.blocking_send((ev.sensor, ev.wire)).is_err() {
            return;
        }
    }
}
