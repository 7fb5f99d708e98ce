//! Protocol writers: each simulated sample becomes what the sensor puts on its wire — serial
//! bytes or CAN frames — with the byte-level faults (garbage, corruption, truncation).

use embedded_can::{Id, StandardId};
use protocols::{cia410, j1939, jewell, native, nivel, nmea, sagitta, TimeScale};
use rand::Rng;

use protocols::canopen_time::civil_from_days;

use crate::kinds::{Protocol, Transport};
use crate::random::stream;
use crate::scenario::{Faults, SensorSpec};
use crate::sensors::Sample;

/// What goes on the wire at one instant.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Wire {
    /// Bytes of a serial stream.
    Bytes(Vec<u8>),
    /// One classic CAN data frame.
    Can {
        /// Identifier.
        id: Id,
        /// Payload, 0–8 bytes.
        data: Vec<u8>,
    },
    /// A SocketCAN error frame (class bits as in `linux/can/error.h`).
    CanError {
        /// The error class bits.
        class: u32,
    },
}

/// Encodes one sensor's samples in its protocol and injects the byte-level faults.
pub struct Writer {
    protocol: Protocol,
    name: String,
    faults: Faults,
    rng: rand::rngs::StdRng,
    sigma_arcsec: Option<[f32; 3]>,
    cia410: Option<cia410::Cia410Config>,
    source_address: u8,
    nivel_unit: nivel::NivelUnit,
    native_base: Id,
    cob_time: StandardId,
    sets: u8,
    period_s: f64,
    /// Keys this writer used, with the values it used (for `rig.toml`).
    keys: toml::Table,
}

fn key_int(spec: &SensorSpec, k: &str, default: i64) -> anyhow::Result<i64> {
    match spec.keys.get(k) {
        None => Ok(default),
        Some(toml::Value::Integer(i)) => Ok(*i),
        Some(v) => anyhow::bail!("sensor {}: {k} = {v}: an integer is needed", spec.name),
    }
}

fn key_f64(spec: &SensorSpec, k: &str, default: f64) -> anyhow::Result<f64> {
    match spec.keys.get(k) {
        None => Ok(default),
        Some(toml::Value::Float(f)) => Ok(*f),
        Some(toml::Value::Integer(i)) => Ok(*i as f64),
        Some(v) => anyhow::bail!("sensor {}: {k} = {v}: a number is needed", spec.name),
    }
}

impl Writer {
    /// The writer of sensor `index` (seeded from the scenario seed), with the tracker's
    /// white-noise σ (cross, cross, roll) in arcseconds for protocols that carry one.
    pub fn new(
        spec: &SensorSpec,
        seed: u64,
        index: usize,
        sigma_arcsec: [f64; 3],
    ) -> anyhow::Result<Writer> {
        let protocol = Protocol::parse(&spec.protocol)
            .ok_or_else(|| anyhow::anyhow!("unknown protocol {:?}", spec.protocol))?;
        let mut keys = spec.keys.clone();
        let mut w = Writer {
            protocol,
            name: spec.name.clone(),
            faults: spec.faults.clone(),
            rng: stream(seed, 4, index as u64),
            sigma_arcsec: (sigma_arcsec.iter().any(|&s| s > 0.0))
                .then(|| sigma_arcsec.map(|s| s as f32)),
            cia410: None,
            source_address: 0xE2,
            nivel_unit: nivel::NivelUnit::default(),
            native_base: native::NativeCanConfig::default().base,
            cob_time: StandardId::new(0x100).unwrap_or(StandardId::ZERO),
            sets: 0,
            period_s: 1.0 / spec.rate_hz,
            keys: toml::Table::new(),
        };
        match protocol {
            Protocol::Cia410 => {
                let node = key_int(spec, "node_id", 0x10)?;
                let res = key_f64(spec, "resolution_deg", 0.0001)?;
                let node = u8::try_from(node).map_err(|_| {
                    anyhow::anyhow!("sensor {}: node_id {node} out of range", spec.name)
                })?;
                w.cia410 = Some(
                    cia410::Cia410Config::new(node, res)
                        .map_err(|e| anyhow::anyhow!("sensor {}: {e}", spec.name))?,
                );
                keys.insert("node_id".into(), toml::Value::Integer(node.into()));
                keys.insert("resolution_deg".into(), toml::Value::Float(res));
            }
            Protocol::J1939Ssi2 | Protocol::J1939Ssi | Protocol::J1939Time => {
                let sa = key_int(spec, "source_address", 0xE2)?;
                w.source_address = u8::try_from(sa).map_err(|_| {
                    anyhow::anyhow!("sensor {}: source_address {sa} out of range", spec.name)
                })?;
                keys.insert("source_address".into(), toml::Value::Integer(sa));
            }
            Protocol::Nivel => {
                if let Some(u) = spec.keys.get("unit").and_then(|v| v.as_str()) {
                    w.nivel_unit = nivel::NivelUnit::parse(u).ok_or_else(|| {
                        anyhow::anyhow!("sensor {}: unit {u:?} unknown", spec.name)
                    })?;
                }
            }
            Protocol::CanopenTime => {
                let cob = key_int(spec, "cob_id", 0x100)?;
                w.cob_time = u16::try_from(cob)
                    .ok()
                    .and_then(StandardId::new)
                    .ok_or_else(|| anyhow::anyhow!("sensor {}: cob_id {cob}", spec.name))?;
            }
            _ => {}
        }
        w.keys = keys;
        Ok(w)
    }

    /// The protocol keys of the `[[source]]` (the scenario's, plus defaults the writer chose).
    pub fn keys(&self) -> &toml::Table {
        &self.keys
    }

    /// The wire units of one sample received at `host_us`, with the byte-level faults:
    /// `(host time µs, wire, whether the unit starts the sample)`, in order (garbage first).
    pub fn write(
        &mut self,
        sample: &Sample,
        host_us: i64,
    ) -> anyhow::Result<Vec<(i64, Wire, bool)>> {
        let mut out: Vec<(i64, Wire)> = Vec::new();
        let ctx = |e: protocols::Error| anyhow::anyhow!("sensor {}: {e}", self.name);
        match (self.protocol, sample) {
            (
                Protocol::Sagitta,
                Sample::Attitude {
                    label_us,
                    q,
                    counter,
                },
            ) => {
                let s = sagitta::Solution {
                    counter: *counter,
                    time_us: u64::try_from(*label_us).unwrap_or(0),
                    quaternion: q.map(|v| v as f32),
                    tracking_confidence: 1.0,
                    tracking_quaternion: q.map(|v| v as f32),
                    stars_centroided: 24,
                    stars_matched: 20,
                    mode: 1,
                    valid: 1,
                    stable_count: *counter,
                    ..sagitta::Solution::default()
                };
                let mut b = Vec::new();
                sagitta::encode(&s, &mut b);
                out.push((host_us, Wire::Bytes(b)));
            }
            (
                Protocol::Native | Protocol::NativeCan,
                Sample::Attitude {
                    label_us,
                    q,
                    counter,
                },
            ) => {
                let s = native::Solution {
                    counter: *counter,
                    time: protocols::DeviceTime {
                        scale: TimeScale::Utc,
                        micros: *label_us,
                        leap: false,
                    },
                    q: *q,
                    sigma_arcsec: self.sigma_arcsec,
                    stars: 20,
                    valid: true,
                };
                if self.protocol == Protocol::Native {
                    let mut b = Vec::new();
                    native::encode_serial(&s, &mut b).map_err(ctx)?;
                    out.push((host_us, Wire::Bytes(b)));
                } else {
                    let frames = native::encode_can(&s, self.sets).map_err(ctx)?;
                    self.sets = self.sets.wrapping_add(1);
                    // 9 frames back to back at 1 Mbit/s: about 130 µs apart.
                    for (i, f) in frames.iter().enumerate() {
                        out.push((
                            host_us + 130 * i as i64,
                            Wire::Can {
                                id: self.native_base,
                                data: f.to_vec(),
                            },
                        ));
                    }
                }
            }
            (
                p,
                Sample::Tilt {
                    angles_deg,
                    temperature_c,
                    ..
                },
            ) => {
                let (id, data) = match p {
                    Protocol::Cia410 => {
                        // Invariant: set in `new` for CiA 410.
                        let Some(cfg) = &self.cia410 else {
                            anyhow::bail!("sensor {}: no CiA 410 configuration", self.name)
                        };
                        cia410::encode_slopes_deg(cfg, cia410::SlopeWidth::Auto, *angles_deg)
                            .map_err(ctx)?
                    }
                    Protocol::J1939Ssi2 => j1939::encode_ssi2(
                        &j1939::Ssi2 {
                            pitch_deg: angles_deg[0],
                            roll_deg: angles_deg[1],
                            pitch_compensation: j1939::Compensation::On,
                            pitch_merit: j1939::FigureOfMerit::Normal,
                            roll_compensation: j1939::Compensation::On,
                            roll_merit: j1939::FigureOfMerit::Normal,
                            latency_ms: Some(0.0),
                        },
                        self.source_address,
                    )
                    .map_err(ctx)?,
                    Protocol::J1939Ssi => j1939::encode_ssi(
                        &j1939::Ssi {
                            pitch_deg: angles_deg[0],
                            roll_deg: angles_deg[1],
                            pitch_rate_dps: Some(0.0),
                            pitch_merit: j1939::FigureOfMerit::Normal,
                            roll_merit: j1939::FigureOfMerit::Normal,
                            pitch_rate_merit: j1939::FigureOfMerit::Normal,
                            compensation: j1939::Compensation::On,
                            latency_ms: Some(0.0),
                        },
                        self.source_address,
                    )
                    .map_err(ctx)?,
                    Protocol::Nivel => {
                        let u = self.nivel_unit;
                        let (Some(x), Some(y)) =
                            (from_deg(u, angles_deg[0]), from_deg(u, angles_deg[1]))
                        else {
                            anyhow::bail!("sensor {}: Nivel unit {u:?} not supported", self.name)
                        };
                        let r = nivel::Reading {
                            channel: 0,
                            node: 0,
                            x,
                            y,
                            temperature_c: Some(*temperature_c),
                            unit: u,
                        };
                        let mut b = Vec::new();
                        nivel::encode(&r, &mut b).map_err(ctx)?;
                        out.push((host_us, Wire::Bytes(b)));
                        return Ok(self.faulted(out));
                    }
                    Protocol::Jewell => {
                        let r = jewell::Reading {
                            address: 1,
                            x_mdeg: (angles_deg[0] * 1000.0).round() as i32,
                            y_mdeg: (angles_deg[1] * 1000.0).round() as i32,
                            t_mc: (temperature_c * 1000.0).round() as i32,
                        };
                        let mut b = Vec::new();
                        jewell::encode(&r, &mut b);
                        out.push((host_us, Wire::Bytes(b)));
                        return Ok(self.faulted(out));
                    }
                    _ => anyhow::bail!("sensor {}: {p:?} does not carry tilt", self.name),
                };
                out.push((host_us, Wire::Can { id, data }));
            }
            (p, Sample::Time { time_us }) => {
                let secs = time_us.div_euclid(1_000_000);
                let (year, m, d) = civil_from_days(secs.div_euclid(86_400));
                let sod_us = time_us.rem_euclid(86_400_000_000);
                match p {
                    Protocol::Nmea => {
                        let mark = protocols::TimeMark {
                            year,
                            month: m,
                            day: d,
                            second_of_day: sod_us as f64 * 1e-6,
                            valid: true,
                        };
                        let mut b = Vec::new();
                        for kind in [nmea::SentenceKind::Zda, nmea::SentenceKind::Rmc] {
                            let s = nmea::TimeSentence {
                                kind,
                                talker: *b"GP",
                                mark,
                                local_offset_min: Some(0),
                            };
                            nmea::encode(&s, 2, &mut b).map_err(ctx)?;
                        }
                        out.push((host_us, Wire::Bytes(b)));
                    }
                    Protocol::J1939Time => {
                        let sod = sod_us as f64 * 1e-6;
                        let t = j1939::TimeDate {
                            year,
                            month: m,
                            day: d,
                            hour: (sod / 3600.0) as u8,
                            minute: (sod / 60.0 % 60.0) as u8,
                            second: (sod % 60.0 * 4.0).floor() / 4.0,
                            local_minute_offset: Some(0),
                            local_hour_offset: Some(0),
                        };
                        let (id, data) =
                            j1939::encode_time_date(&t, self.source_address).map_err(ctx)?;
                        out.push((host_us, Wire::Can { id, data }));
                    }
                    Protocol::CanopenTime => {
                        let t = protocols::canopen_time::TimeOfDay::from_civil(
                            year,
                            m,
                            d,
                            (sod_us / 1000) as u32,
                        )
                        .map_err(ctx)?;
                        let (id, data) = protocols::canopen_time::encode_time(self.cob_time, &t);
                        out.push((host_us, Wire::Can { id, data }));
                    }
                    _ => anyhow::bail!("sensor {}: {p:?} does not carry time", self.name),
                }
            }
            (p, s) => anyhow::bail!("sensor {}: {p:?} cannot carry {s:?}", self.name),
        }
        Ok(self.faulted(out))
    }

    /// Byte-level faults: garbage before the frame, one corrupted byte, a truncated frame.
    /// The draws happen for every frame, so the faults of one kind do not move another's.
    fn faulted(&mut self, out: Vec<(i64, Wire)>) -> Vec<(i64, Wire, bool)> {
        let mut out: Vec<(i64, Wire, bool)> = out
            .into_iter()
            .enumerate()
            .map(|(i, (t, w))| (t, w, i == 0))
            .collect();
        let f = &self.faults;
        let u: [f64; 3] = [self.rng.random(), self.rng.random(), self.rng.random()];
        let pos: f64 = self.rng.random();
        let flip: u8 = self.rng.random_range(1..=255);
        if u[1] < f.corrupt_fraction {
            if let Some((_, w, _)) = out.first_mut() {
                match w {
                    Wire::Bytes(b) | Wire::Can { data: b, .. } if !b.is_empty() => {
                        let i = ((b.len() - 1) as f64 * pos) as usize;
                        b[i] ^= flip;
                    }
                    _ => {}
                }
            }
        }
        if u[2] < f.truncate_fraction {
            if let Some((_, w, _)) = out.last_mut() {
                match w {
                    Wire::Bytes(b) | Wire::Can { data: b, .. } if !b.is_empty() => {
                        b.truncate(((b.len() - 1) as f64 * pos) as usize);
                    }
                    _ => {}
                }
            }
        }
        // Garbage bursts arrive as a Poisson process of rate garbage_per_s; per frame the
        // chance is rate × period, drawn with u[0].
        if f.garbage_per_s > 0.0 && u[0] < f.garbage_per_s * self.period_s {
            let t = out.first().map(|(t, _, _)| *t - 500).unwrap_or(0);
            let g = if matches!(self.protocol.transport(), Transport::Can) {
                let n = self.rng.random_range(0..=8usize);
                // Ids 0x700–0x77F (NMT heartbeats of other nodes): no decoder's.
                let id = StandardId::new(0x700 + self.rng.random_range(0..0x80u16))
                    .unwrap_or(StandardId::ZERO);
                Wire::Can {
                    id: Id::Standard(id),
                    data: (0..n).map(|_| self.rng.random()).collect(),
                }
            } else {
                let n = self.rng.random_range(1..=48usize);
                Wire::Bytes((0..n).map(|_| self.rng.random()).collect())
            };
            out.insert(0, (t, g, false));
        }
        out
    }
}

/// Degrees to a Nivel unit (the inverse of `NivelUnit::to_deg`).
pub fn from_deg(u: nivel::NivelUnit, deg: f64) -> Option<f64> {
    Some(match u {
        nivel::NivelUnit::Mrad => deg.to_radians() * 1e3,
        nivel::NivelUnit::Urad => deg.to_radians() * 1e6,
        nivel::NivelUnit::MmPerM => deg.to_radians().tan() * 1e3,
        nivel::NivelUnit::Deg => deg,
        nivel::NivelUnit::Arcsec => deg * 3600.0,
        _ => return None,
    })
}
