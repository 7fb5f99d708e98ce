//! The event generator: every sensor's wire output merged into one time-ordered stream, for
//! recordings and for live use (`starfixd --demo` streams it in real time).

use std::collections::VecDeque;

use crate::kinds::{Protocol, Transport};
use crate::rig::Rig;
use crate::scenario::Scenario;
use crate::sensors::{EpochCache, SampleFaults, SensorModel};
use crate::sky::Sky;
use crate::writers::{Wire, Writer};

/// One unit on a wire.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// Host receive time on the rig clock, POSIX µs.
    pub time_us: i64,
    /// Index of the sensor in [`Scenario::sensors`].
    pub sensor: usize,
    /// The bytes or the CAN frame.
    pub wire: Wire,
    /// Sample-level faults of the sample this unit carries (default for garbage).
    pub faults: SampleFaults,
    /// The first unit of a sample (not garbage, not the 2nd…9th frame of a native CAN set).
    pub starts_sample: bool,
}

struct Lane {
    model: SensorModel,
    writer: Writer,
    pending: VecDeque<Event>,
    errors: VecDeque<(i64, u32)>,
    last_us: i64,
    done: bool,
}

/// The time-ordered stream of a scenario's wire output. An iterator of
/// `anyhow::Result<Event>`: it ends after the first error (a time outside the EOP table, say).
pub struct Generator<'s> {
    rig: Rig,
    sky: &'s dyn Sky,
    lanes: Vec<Lane>,
    epochs: Vec<EpochCache>,
    failed: bool,
}

/// The SocketCAN error class bits of a scenario `class` name (`linux/can/error.h`).
pub fn error_class(name: &str) -> Option<u32> {
    Some(match name {
        "bus-off" => 0x040,
        "controller" => 0x004,
        "protocol" => 0x008,
        "no-ack" => 0x020,
        "bus-error" => 0x080,
        _ => return None,
    })
}

impl<'s> Generator<'s> {
    /// The generator of a checked scenario over `sky`.
    pub fn new(sc: &Scenario, sky: &'s dyn Sky) -> anyhow::Result<Generator<'s>> {
        let start = sc.start_us()?;
        let rig = Rig::new(sc, start);
        let sigma = [
            sc.errors.tracker_cross_arcsec,
            sc.errors.tracker_cross_arcsec,
            sc.errors.tracker_roll_arcsec,
        ];
        let mut lanes = Vec::with_capacity(sc.sensors.len());
        for (i, s) in sc.sensors.iter().enumerate() {
            let mut errors = VecDeque::new();
            for e in &s.faults.error_frames {
                let class = error_class(&e.class).ok_or_else(|| {
                    anyhow::anyhow!(
                        "sensor {}: error frame class {:?} unknown (bus-off, controller, \
                         protocol, no-ack, bus-error)",
                        s.name,
                        e.class
                    )
                })?;
                if Protocol::parse(&s.protocol).map(|p| p.transport()) != Some(Transport::Can) {
                    anyhow::bail!("sensor {}: error frames need a CAN protocol", s.name);
                }
                errors.push_back((start + (e.at_s * 1e6) as i64, class));
            }
            errors.make_contiguous().sort();
            lanes.push(Lane {
                model: SensorModel::new(sc, i, start)?,
                writer: Writer::new(s, sc.seed, i, sigma)?,
                pending: VecDeque::new(),
                errors,
                last_us: i64::MIN,
                done: false,
            });
        }
        Ok(Generator {
            rig,
            sky,
            epochs: (0..lanes.len()).map(|_| EpochCache::default()).collect(),
            lanes,
            failed: false,
        })
    }

    /// The rig model (truth).
    pub fn rig(&self) -> &Rig {
        &self.rig
    }

    /// The protocol keys each sensor's writer used (for `[[source]]`).
    pub fn source_keys(&self) -> Vec<toml::Table> {
        self.lanes.iter().map(|l| l.writer.keys().clone()).collect()
    }

    /// Makes sure lane `i` has a pending event unless it is finished.
    fn fill(&mut self, i: usize) -> anyhow::Result<()> {
        let lane = &mut self.lanes[i];
        while lane.pending.is_empty() && !lane.done {
            match lane
                .model
                .next_sample(&self.rig, &mut self.epochs[i], self.sky)?
            {
                None => lane.done = true,
                Some((host, sample, faults)) => {
                    for (t, wire, starts_sample) in lane.writer.write(&sample, host)? {
                        // A lane's host times never go back (a time source's stamps jump at
                        // a bias epoch boundary; the host would see them in order anyway).
                        let t = t.max(lane.last_us);
                        lane.last_us = t;
                        lane.pending.push_back(Event {
                            time_us: t,
                            sensor: i,
                            wire,
                            faults,
                            starts_sample,
                        });
                    }
                }
            }
        }
        // Error frames due before the next event (or at the end) go first.
        let next = lane.pending.front().map(|e| e.time_us).unwrap_or(i64::MAX);
        let mut at = 0;
        while let Some(&(t, class)) = lane.errors.front() {
            if t > next {
                break;
            }
            lane.errors.pop_front();
            lane.pending.insert(
                at,
                Event {
                    time_us: t.max(lane.last_us.min(next)),
                    sensor: i,
                    wire: Wire::CanError { class },
                    faults: SampleFaults::default(),
                    starts_sample: false,
                },
            );
            at += 1;
        }
        Ok(())
    }

    fn next_event(&mut self) -> anyhow::Result<Option<Event>> {
        let mut best: Option<(i64, usize)> = None;
        for i in 0..self.lanes.len() {
            self.fill(i)?;
            if let Some(e) = self.lanes[i].pending.front() {
                if best.is_none_or(|(t, _)| e.time_us < t) {
                    best = Some((e.time_us, i));
                }
            }
        }
        Ok(best.and_then(|(_, i)| self.lanes[i].pending.pop_front()))
    }
}

impl Iterator for Generator<'_> {
    type Item = anyhow::Result<Event>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        match self.next_event() {
            Ok(e) => e.map(Ok),
            Err(e) => {
                self.failed = true;
                Some(Err(e))
            }
        }
    }
}
