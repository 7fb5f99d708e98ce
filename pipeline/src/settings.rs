//! [`Settings`]: what a [`crate::Pipeline`] is configured with, one [`SourceSpec`] per source,
//! and the stateless first step of an observation ([`Settings::input`]).

use fusion::tilt::{self, Convention};
use protocols::Observation;

use crate::clock::SourceClock;
use crate::config::{self, Config, Role};

/// One source as the pipeline sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct SourceSpec {
    /// Name, for reports.
    pub name: String,
    /// Role.
    pub role: Role,
    /// For inclinometers: the meaning of the two angles.
    pub convention: Convention,
    /// Clock settings.
    pub clock: SourceClock,
    /// A meteo source's transducer ids: temperature, pressure, humidity (`None`: the first).
    pub meteo_ids: [Option<Vec<u8>>; 3],
}

impl SourceSpec {
    /// From a configured source (`angles = "euler"` among its protocol keys selects Euler).
    pub fn from_config(s: &config::Source) -> Self {
        let convention = match s.protocol_keys.get("angles").and_then(|v| v.as_str()) {
            Some("euler") => Convention::Euler,
            _ => Convention::Slopes,
        };
        SourceSpec {
            name: s.name.clone(),
            role: s.role,
            convention,
            clock: SourceClock {
                timestamps: s.timestamps,
                latency_s: s.latency_s,
                mark_sigma_s: s.time.sigma_s,
                mark_latency_s: s.time.latency_s,
                pps: s.time.pps.as_ref().map(|_| s.time.pps_pairing),
            },
            meteo_ids: s.meteo_ids.clone().map(|id| id.map(String::into_bytes)),
        }
    }
}

/// An observation ready for [`crate::Pipeline::handle_input`] ([`Settings::input`]): an
/// inclinometer's tilt already taken to its specific force. That step is the costliest of
/// a sample's (two sines, a square root, an arctangent) and a pure function of the sample
/// and its source, so a reading thread can take it off the pipeline's.
#[derive(Debug, Clone, PartialEq)]
pub struct Input(pub(crate) InputKind);

#[derive(Debug, Clone, PartialEq)]
pub(crate) enum InputKind {
    Observation(Observation),
    /// A tilt of an inclinometer source: what the pipeline keeps of it.
    Tilt {
        time: Option<protocols::DeviceTime>,
        /// `None`: angles that no tilt below 90° has (the sample is counted as ignored).
        sensed: Option<tilt::Sensed>,
        degraded: bool,
    },
}

/// Settings of the pipeline (from `[window]`, `[errors]`, `[mount]`, `[site]`, `[clock]`).
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// The window.
    pub window: config::Window,
    /// The error specs (σT replaced per window by the clock model's).
    pub errors: config::Errors,
    /// `[mount]` angles, degrees.
    pub mount_deg: [f64; 3],
    /// `[site]`, for geodetic output.
    pub site: Option<config::Site>,
    /// `[clock]`.
    pub clock: config::ClockConfig,
    /// `[refraction]`: the model, the configured air and the meteo sources' σ.
    pub refraction: config::Refraction,
    /// Whether every FIX reports the air it was solved with (a meteo source or
    /// `model = "erfa"` configured).
    pub report_air: bool,
    /// Sources, in configuration order.
    pub sources: Vec<SourceSpec>,
    /// `[eop] warn_days`: fixes with fewer days left in the table are flagged `eop-expiring`.
    pub eop_warn_days: f64,
    /// `[session]`: the turn rules that close a window (faces are the session's).
    pub session: config::Session,
    /// `[calibration]`: removed from every window's tilt.
    pub calibration: Option<config::Calibration>,
}

impl Settings {
    /// `obs` of `source` made ready for [`crate::Pipeline::handle_input`]: a tilt of an
    /// inclinometer source taken to its specific force ([`tilt::to_sensed`] in the source's
    /// convention), anything else as it is. Never inlined: inlined into the pipeline's own
    /// caller (`Pipeline::handle_observation`) it slows that thread's loop; the reader's
    /// loop inlines its body through [`Inputs::input`] instead.
    #[inline(never)]
    pub fn input(&self, source: usize, obs: Observation) -> Input {
        self.input_with(source, obs, None)
    }

    /// [`Settings::input`], the slope sines from `memo` where given (the same value).
    /// Always inlined: out of line, the observation and the input are copied through memory
    /// once more per event.
    #[inline(always)]
    fn input_with(
        &self,
        source: usize,
        obs: Observation,
        memo: Option<&mut tilt::SlopeSines>,
    ) -> Input {
        match (self.sources.get(source), obs) {
            (Some(spec), Observation::Tilt(t)) if spec.role == Role::Inclinometer => {
                let [a, b] = t.angles_deg;
                let (a, b) = (a.to_radians(), b.to_radians());
                let sensed = match memo {
                    Some(memo) => tilt::sensed_memo(spec.convention, a, b, memo),
                    None => tilt::to_sensed(spec.convention, a, b).ok(),
                };
                Input(InputKind::Tilt {
                    time: t.time,
                    sensed,
                    degraded: t.degraded,
                })
            }
            (_, obs) => Input(InputKind::Observation(obs)),
        }
    }

    /// [`Settings::input`] of a stream of observations: the same inputs, each inclinometer
    /// source's slope sines remembered ([`tilt::SlopeSines`]: most angles repeat).
    pub fn inputs(&self) -> Inputs<'_> {
        Inputs {
            settings: self,
            sines: self
                .sources
                .iter()
                .map(|s| (s.role == Role::Inclinometer).then(Default::default))
                .collect(),
        }
    }

    /// From a configuration (which has `[mount]`: see [`Config::for_solve`]).
    pub fn from_config(c: &Config) -> Self {
        let m = c.mount.unwrap_or(config::Mount {
            roll_deg: 0.0,
            pitch_deg: 0.0,
            yaw_deg: 0.0,
        });
        Settings {
            window: c.window,
            errors: c.errors,
            mount_deg: [m.roll_deg, m.pitch_deg, m.yaw_deg],
            site: c.site.clone(),
            clock: c.clock,
            refraction: c.refraction,
            report_air: c.refraction.model == config::RefractionModel::Erfa
                || c.sources.iter().any(|s| s.role == Role::Meteo),
            sources: c.sources.iter().map(SourceSpec::from_config).collect(),
            eop_warn_days: c
                .eop
                .as_ref()
                .map_or(config::WARN_DAYS_DEFAULT, |e| e.warn_days),
            session: c.session.clone(),
            calibration: c.calibration,
        }
    }
}

/// [`Settings::input`] with a memo of each inclinometer source's slope sines
/// ([`Settings::inputs`]).
#[derive(Debug, Clone)]
pub struct Inputs<'a> {
    settings: &'a Settings,
    /// Per source; `None` for a source that is no inclinometer.
    sines: Vec<Option<tilt::SlopeSines>>,
}

impl Inputs<'_> {
    /// [`Settings::input`] of `obs` of `source`.
    #[inline]
    pub fn input(&mut self, source: usize, obs: Observation) -> Input {
        let memo = self.sines.get_mut(source).and_then(Option::as_mut);
        self.settings.input_with(source, obs, memo)
    }
}
