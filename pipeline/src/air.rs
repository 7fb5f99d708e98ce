//! The air a window is solved with: a meteo source's readings averaged over the window
//! ([`AirMean`]), or the configured `[refraction]` air when the sensor was silent; the
//! refraction model it gives and that refraction's 1σ ([`WindowAir`]).

use protocols::{Air, Quantity};

use fusion::correct::Reducer;
use fusion::solver::Mount;
use fusion::units::ARCSEC;

use crate::config::{self, RefractionModel, Role};
use crate::fixout::AirReport;
use crate::settings::Settings;
use crate::settings::SourceSpec;

/// Physical range of a reading: pressure hPa (5500 m to below sea level), temperature °C,
/// relative humidity % (a capacitive sensor reads a little over 100 in fog: clamped).
const RANGE: [(f64, f64); 3] = [(-80.0, 60.0), (500.0, 1100.0), (0.0, 105.0)];
const QUANTITIES: [Quantity; 3] = [
    Quantity::Temperature,
    Quantity::Pressure,
    Quantity::Humidity,
];

/// The air measured while the open window was open: per quantity (temperature, pressure,
/// humidity) the sum and count of in-range readings.
#[derive(Debug, Default)]
pub(crate) struct AirMean {
    sum: [f64; 3],
    n: [u32; 3],
    /// The meteo source of the last reading taken.
    source: Option<usize>,
    /// The last window's air, for STATUS.
    pub(crate) last: Option<WindowAir>,
}

impl AirMean {
    /// Adds what `air` from `spec` (source `source`) carries; returns the readings out of
    /// physical range (skipped) and whether any was taken.
    pub(crate) fn add(&mut self, source: usize, spec: &SourceSpec, air: &Air) -> (u64, bool) {
        let (mut bad, mut took) = (0, false);
        for (k, q) in QUANTITIES.iter().enumerate() {
            let id = spec.meteo_ids[k].as_deref();
            let Some(v) = air.get(*q, id) else { continue };
            let (lo, hi) = RANGE[k];
            if !(lo..=hi).contains(&v) {
                bad += 1;
                continue;
            }
            self.sum[k] += if k == 2 { v.min(100.0) } else { v };
            self.n[k] += 1;
            took = true;
        }
        if took {
            self.source = Some(source);
        }
        (bad, took)
    }

    /// The air of a window that closes now: the mean of each quantity measured during it,
    /// the configured value for one that was not.
    pub(crate) fn take(&mut self, cfg: &config::Refraction) -> WindowAir {
        let configured = [cfg.temperature_c, cfg.pressure_kpa * 10.0, cfg.humidity_pct];
        let mut v = configured;
        let mut measured = [false; 3];
        for k in 0..3 {
            if self.n[k] > 0 {
                v[k] = self.sum[k] / f64::from(self.n[k]);
                measured[k] = true;
            }
        }
        let samples = self.n.iter().copied().max().unwrap_or(0);
        let air = WindowAir {
            temperature_c: v[0],
            pressure_hpa: v[1],
            humidity_pct: v[2],
            measured,
            source: if samples > 0 { self.source } else { None },
            samples,
        };
        self.sum = [0.0; 3];
        self.n = [0; 3];
        self.last = Some(air);
        air
    }
}

/// The air one window was solved with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowAir {
    /// Temperature, °C.
    pub temperature_c: f64,
    /// Pressure, hPa.
    pub pressure_hpa: f64,
    /// Relative humidity, %.
    pub humidity_pct: f64,
    /// Which of temperature, pressure and humidity were measured (else configured).
    pub measured: [bool; 3],
    /// The meteo source (index) the measured ones came from.
    pub source: Option<usize>,
    /// Readings averaged (the most of any quantity).
    pub samples: u32,
}

impl WindowAir {
    /// Whether every quantity was measured.
    pub fn all_measured(&self) -> bool {
        self.measured.iter().all(|m| *m)
    }

    /// The refraction model for this air. Errors: air out of the model's range.
    pub fn model(
        &self,
        cfg: &config::Refraction,
    ) -> Result<fusion::sky::Refraction, fusion::Error> {
        cfg.model_for(Some((
            self.pressure_hpa,
            self.temperature_c,
            self.humidity_pct,
        )))
    }

    /// 1σ of the refraction `r_arcsec` this air gives: the air's σ (a meteo source's per
    /// reading, [`config::CONFIGURED_AIR_SIGMA`] for a configured value) through the model's
    /// sensitivities, and the formula's own. R scales as P/T (Bennett's eq. 2 exactly; ERFA's
    /// A to 0.1 %, `refco`), humidity through `refco`'s water-vapour term; the formula:
    /// `refco` against ray tracing 8 mas RMS (15–75°, ERFA's notes), Bennett 3 % of R (1″ of
    /// 33″ at 30° from the zenith against `refco`).
    pub fn sigma_arcsec(&self, cfg: &config::Refraction, r_arcsec: f64) -> f64 {
        let meas = [
            cfg.temperature_sigma_c,
            cfg.pressure_sigma_hpa,
            cfg.humidity_sigma_pct,
        ];
        let s: [f64; 3] = std::array::from_fn(|k| {
            if self.measured[k] {
                meas[k]
            } else {
                config::CONFIGURED_AIR_SIGMA[k]
            }
        });
        let rel_t = s[0] / (self.temperature_c + 273.15);
        let rel_p = s[1] / self.pressure_hpa.max(1.0);
        let (rel_h, formula) = match cfg.model {
            RefractionModel::None => return 0.0,
            RefractionModel::Bennett => (0.0, 0.03 * r_arcsec),
            RefractionModel::Erfa => {
                let a = |rh: f64| match fusion::sky::Refraction::erfa(fusion::sky::Air {
                    pressure_hpa: self.pressure_hpa,
                    temperature_c: self.temperature_c,
                    humidity_pct: rh,
                    wavelength_um: cfg.wavelength_um,
                }) {
                    Ok(fusion::sky::Refraction::Erfa { a, .. }) => a,
                    _ => 0.0,
                };
                let (lo, hi) = (
                    (self.humidity_pct - 5.0).max(0.0),
                    (self.humidity_pct + 5.0).min(100.0),
                );
                let a0 = a(self.humidity_pct);
                let d = if hi > lo && a0 != 0.0 {
                    (a(hi) - a(lo)) / (hi - lo) / a0
                } else {
                    0.0
                };
                (d * s[2], 0.008)
            }
        };
        let air = r_arcsec.abs() * (rel_t * rel_t + rel_p * rel_p + rel_h * rel_h).sqrt();
        air.hypot(formula)
    }
}

/// The reducer a window with `air` is solved with: `captured` (the configured air) unless
/// the window measured some of it, then one for its own air sharing `captured`'s table.
/// Errors: measured air out of the model's range.
pub(crate) fn reducer_for(
    air: Option<&WindowAir>,
    cfg: &config::Refraction,
    captured: &Reducer,
) -> Result<Option<Reducer>, fusion::Error> {
    match air {
        Some(a) if a.measured.iter().any(|m| *m) => {
            Ok(Some(captured.with_refraction(a.model(cfg)?)?))
        }
        _ => Ok(None),
    }
}

/// The FIX's `refraction` for a window solved with `air`, and whether the configured air
/// stood in for a meteo source; the refraction's σ added to `fix`'s covariance (as a
/// rotation about the horizontal axis normal to the boresight's vertical circle).
pub(crate) fn report(
    air: &WindowAir,
    settings: &Settings,
    mount: Mount,
    fix: &mut fusion::fix::Fix,
) -> Result<(AirReport, bool), fusion::Error> {
    let sigma = air.sigma_arcsec(&settings.refraction, fix.applied.refraction_arcsec);
    let rig = fusion::covariance::Rig::at(&fix.solution, fix.tilt.tilt, mount);
    fix.cov += fusion::covariance::refraction(&rig, sigma * ARCSEC)?;
    fix.sigmas = fusion::covariance::Sigmas::of(&fix.cov);
    let source = air
        .source
        .and_then(|i| settings.sources.get(i))
        .map_or_else(|| "config".to_string(), |s| s.name.clone());
    let meteo = settings.sources.iter().any(|s| s.role == Role::Meteo);
    Ok((
        AirReport {
            model: settings.refraction.model.name(),
            pressure_hpa: air.pressure_hpa,
            temperature_c: air.temperature_c,
            humidity_pct: air.humidity_pct,
            source,
            samples: air.samples,
            sigma_arcsec: sigma,
        },
        meteo && !air.all_measured(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocols::{Reading, TransducerId};

    fn spec(ids: [Option<&str>; 3]) -> SourceSpec {
        SourceSpec {
            name: "ptu".into(),
            role: Role::Meteo,
            convention: fusion::tilt::Convention::Slopes,
            clock: crate::clock::SourceClock {
                timestamps: config::Timestamps::Receive,
                latency_s: 0.0,
                mark_sigma_s: 0.02,
                mark_latency_s: 0.0,
                pps: None,
            },
            meteo_ids: ids.map(|i| i.map(|s| s.as_bytes().to_vec())),
        }
    }

    fn air(readings: &[(Quantity, f64, &str)]) -> Air {
        let mut a = Air::default();
        for (quantity, value, id) in readings {
            a.push(Reading {
                quantity: *quantity,
                value: *value,
                id: TransducerId::new(id.as_bytes()).unwrap(),
            });
        }
        a
    }

    #[test]
    fn a_window_averages_its_readings_skips_the_impossible_and_falls_back() {
        let cfg = config::Refraction::default();
        let s = spec([Some("0"), None, None]);
        let mut m = AirMean::default();
        let q = |t, p, h| {
            air(&[
                (Quantity::Temperature, 99.0, "1"),
                (Quantity::Temperature, t, "0"),
                (Quantity::Pressure, p, "B"),
                (Quantity::Humidity, h, "H"),
            ])
        };
        assert_eq!(m.add(3, &s, &q(10.0, 836.0, 40.0)), (0, true));
        assert_eq!(m.add(3, &s, &q(12.0, 838.0, 50.0)), (0, true));
        // 5000 hPa is no air: skipped and counted; the rest of the sentence is taken.
        assert_eq!(m.add(3, &s, &q(11.0, 5000.0, 45.0)), (1, true));
        let w = m.take(&cfg);
        assert_eq!(
            (w.temperature_c, w.pressure_hpa, w.humidity_pct),
            (11.0, 837.0, 45.0)
        );
        assert!(w.all_measured());
        assert_eq!((w.source, w.samples), (Some(3), 3));
        // A silent window: the configured air, no source.
        let w = m.take(&cfg);
        assert_eq!(w.pressure_hpa, 1010.0);
        assert_eq!(w.temperature_c, 10.0);
        assert!(!w.measured.iter().any(|x| *x));
        assert_eq!(w.source, None);
        assert_eq!(m.last, Some(w));
    }

    #[test]
    fn the_refractions_sigma_follows_the_air_and_the_formula() {
        let mut cfg = config::Refraction {
            model: RefractionModel::Erfa,
            ..config::Refraction::default()
        };
        let w = WindowAir {
            temperature_c: 10.0,
            pressure_hpa: 1013.0,
            humidity_pct: 50.0,
            measured: [true; 3],
            source: Some(0),
            samples: 6,
        };
        // 33.5″ at 30°: 0.3 K → 0.036″, 0.3 hPa → 0.010″, 5 % → 0.003″, refco 0.008″.
        let s = w.sigma_arcsec(&cfg, 33.5);
        assert!((s - 0.039).abs() < 0.003, "{s}");
        // The configured air (±10 hPa, ±5 K): 0.6″.
        let c = WindowAir {
            measured: [false; 3],
            ..w
        };
        let s = c.sigma_arcsec(&cfg, 33.5);
        assert!((s - 0.64).abs() < 0.05, "{s}");
        cfg.model = RefractionModel::Bennett;
        assert!(w.sigma_arcsec(&cfg, 33.5) > 1.0);
        cfg.model = RefractionModel::None;
        assert_eq!(w.sigma_arcsec(&cfg, 33.5), 0.0);
    }
}
