//! Inclinometer tilt: the two docs/interface.md conventions, exact conversion between them, and the
//! window average.
//!
//! With NED-style body axes at rest the specific force is `A^b = −C_n^b g^n`,
//! `g^n = (0, 0, γ)` (paper eq. 3), so with `C_b^n = Rz(ψb) Ry(θb) Rx(φb)` (eq. 4)
//!
//! ```text
//! A^b / γ = (sin θb, −sin φb cos θb, −cos φb cos θb)
//! ```
//!
//! - `euler`: the paper's roll `φb = atan(Ay/Az)` and pitch `θb = asin(Ax/γ)` (eq. 5);
//! - `slopes`: first `asin(Ax/|A|) = θb`, second `asin(−Ay/|A|) = asin(sin φb cos θb)`.
//!
//! Both describe the same direction of `A`, so the conversion is exact both ways for every
//! tilt below 90°. The tilt is the angle between body +z and the plumb line,
//! `acos(cos φb cos θb)`; 90° and beyond (the rig on its side or upside down) is an error.

use nalgebra::Vector3;

use crate::Error;

/// Which pair of angles an inclinometer sends (docs/interface.md `angles = "slopes" | "euler"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Convention {
    /// Per-axis slopes to the horizontal (the CiA 410 and J1939 default).
    #[default]
    Slopes,
    /// The paper's roll φb and pitch θb (equation 5).
    Euler,
}

/// Roll φb and pitch θb of the body (paper eq. 5), radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tilt {
    /// Roll φb about body x, radians.
    pub roll: f64,
    /// Pitch θb about body y, radians.
    pub pitch: f64,
}

/// Per-axis slopes of body x and y to the horizontal (docs/interface.md), radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Slopes {
    /// `asin(Ax/|A|)`, positive when +x points above the horizon.
    pub first: f64,
    /// `asin(−Ay/|A|)`, positive when +y points below the horizon.
    pub second: f64,
}

/// An inclinometer sample as the window average takes it: the tilt and the unit
/// specific-force direction it implies (what is summed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensed {
    /// The tilt.
    pub tilt: Tilt,
    /// `A^b/|A|` of the tilt ([`Tilt::specific_force`]).
    pub force: Vector3<f64>,
}

impl Sensed {
    /// A tilt's sample. Errors as [`Tilt::validated`].
    pub fn of(tilt: Tilt) -> Result<Sensed, Error> {
        let tilt = tilt.validated()?;
        Ok(Sensed {
            tilt,
            force: tilt.specific_force(),
        })
    }
}

fn beyond(reason: String) -> Error {
    Error::InvalidInput {
        what: "tilt",
        reason,
    }
}

impl Tilt {
    /// From degrees.
    pub fn from_degrees(roll: f64, pitch: f64) -> Self {
        Self {
            roll: roll.to_radians(),
            pitch: pitch.to_radians(),
        }
    }

    /// Validates: finite, and both angles strictly inside ±90° (so the tilt is below 90°).
    pub fn validated(self) -> Result<Self, Error> {
        if !self.roll.is_finite() || !self.pitch.is_finite() {
            return Err(beyond(format!("non-finite angles {self:?}")));
        }
        let lim = std::f64::consts::FRAC_PI_2;
        if self.roll.abs() >= lim || self.pitch.abs() >= lim {
            return Err(beyond(format!(
                "roll {:.4}°, pitch {:.4}°: tilt at or beyond 90°",
                self.roll.to_degrees(),
                self.pitch.to_degrees()
            )));
        }
        Ok(self)
    }

    /// Angle between body +z and the plumb line, radians.
    pub fn magnitude(&self) -> f64 {
        (self.roll.cos() * self.pitch.cos()).clamp(-1.0, 1.0).acos()
    }

    /// The unit specific-force direction `A^b/|A|` this tilt implies (see the module doc).
    pub fn specific_force(&self) -> Vector3<f64> {
        let (sr, cr) = self.roll.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        Vector3::new(sp, -sr * cp, -cr * cp)
    }

    /// The tilt of a measured specific force (any scale): `θb = asin(Ax/|A|)`,
    /// `φb = atan2(−Ay, −Az)`. Errors on a zero, non-finite or ≥ 90° tilted vector.
    pub fn from_specific_force(a: &Vector3<f64>) -> Result<Self, Error> {
        let n = a.norm();
        if !n.is_finite() || n == 0.0 {
            return Err(beyond(format!("unusable specific force {a:?}")));
        }
        if a.z >= 0.0 {
            return Err(beyond(format!(
                "specific force {a:?} has no upward component: tilt at or beyond 90°"
            )));
        }
        Self {
            roll: (-a.y).atan2(-a.z),
            pitch: (a.x / n).clamp(-1.0, 1.0).asin(),
        }
        .validated()
    }

    /// The slopes of this tilt.
    pub fn to_slopes(&self) -> Result<Slopes, Error> {
        let t = self.validated()?;
        Ok(Slopes {
            first: t.pitch,
            second: (t.roll.sin() * t.pitch.cos()).clamp(-1.0, 1.0).asin(),
        })
    }
}

impl Slopes {
    /// From degrees.
    pub fn from_degrees(first: f64, second: f64) -> Self {
        Self {
            first: first.to_radians(),
            second: second.to_radians(),
        }
    }

    /// The exact Euler tilt of these slopes. Slopes whose directions cannot belong to one
    /// rig tilted below 90° (`sin²s₁ + sin²s₂ ≥ 1`) are an error.
    pub fn to_tilt(&self) -> Result<Tilt, Error> {
        self.to_sensed().map(|s| s.tilt)
    }

    /// [`Slopes::to_tilt`] with the specific force it passes through. Errors as `to_tilt`.
    pub fn to_sensed(&self) -> Result<Sensed, Error> {
        self.sensed_of(self.first.sin(), self.second.sin())
    }

    /// [`Slopes::to_sensed`] with the sines taken from (and kept in) `memo`: its value, or
    /// `None` for its error (whose message is not built).
    #[inline]
    pub fn sensed_memo(&self, memo: &mut SlopeSines) -> Option<Sensed> {
        self.sensed_if(memo.first.sin(self.first), memo.second.sin(self.second))
    }

    /// `to_sensed` of the slopes' sines `ax = sin s₁`, `my = sin s₂`.
    fn sensed_of(&self, ax: f64, my: f64) -> Result<Sensed, Error> {
        self.sensed_if(ax, my).ok_or_else(|| {
            if !self.first.is_finite() || !self.second.is_finite() {
                beyond(format!("non-finite slopes {self:?}"))
            } else {
                beyond(format!(
                    "slopes {:.4}°, {:.4}°: no tilt below 90° has them",
                    self.first.to_degrees(),
                    self.second.to_degrees()
                ))
            }
        })
    }

    /// [`Slopes::sensed_of`] without the error: `None` for slopes it refuses.
    #[inline]
    fn sensed_if(&self, ax: f64, my: f64) -> Option<Sensed> {
        if !self.first.is_finite() || !self.second.is_finite() {
            return None;
        }
        // my = −Ay/|A|.
        let z2 = 1.0 - ax * ax - my * my;
        if z2 <= 0.0 || self.first.abs() >= std::f64::consts::FRAC_PI_2 {
            return None;
        }
        // The unit specific force is (ax, −my, −√z2) for a tilt below 90°; of
        // `from_specific_force`, θb = asin(ax) is the first slope itself (|s₁| < 90°), and
        // φb = atan2(−Ay, −Az) = atan2(my, √z2), which is atan(my/√z2) as √z2 > 0 (a
        // rounding of the quotient apart; libm's atan takes 75 instructions fewer than its
        // atan2, 72 000 samples an hour). Per inclinometer sample, hence no detour, and the
        // force is the one derived here, not `specific_force` of the angles (two sincos more
        // per sample, and rounded twice more).
        let z = z2.sqrt();
        Some(Sensed {
            tilt: Tilt {
                roll: (my / z).atan(),
                pitch: self.first,
            },
            force: Vector3::new(ax, -my, -z),
        })
    }
}

/// Sines of recent arguments, by their exact bits: a direct-mapped table, so a repeated
/// argument's sine is the one `f64::sin` gave it, not a new evaluation. An inclinometer's
/// angles are a few thousand steps of its resolution apart over hours, most repeated.
#[derive(Debug, Clone)]
pub struct SineMemo {
    /// (argument bits, sine); every slot starts as (0.0, sin 0.0 = 0.0).
    /// An array, not a slice: the index (the hash's top bits) needs no bounds check.
    slots: Box<[(u64, f64); SineMemo::SLOTS]>,
}

impl SineMemo {
    /// Slots: 32 kB, eight pages (first touches of fresh memory at the start); an hour of a
    /// tilt axis has ~1 200 distinct angles (twice the slots saved 0.1 M instructions of the
    /// campaign hour's 193 M).
    const SLOTS: usize = 2048;

    /// An empty memo.
    pub fn new() -> Self {
        SineMemo {
            slots: Box::new([(0, 0.0); Self::SLOTS]),
        }
    }

    /// `x.sin()`.
    #[inline]
    pub fn sin(&mut self, x: f64) -> f64 {
        let bits = x.to_bits();
        // Fibonacci hashing: the top bits of the product mix every bit of the argument.
        let i = (bits.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> (64 - Self::SLOTS.trailing_zeros()))
            as usize;
        let slot = &mut self.slots[i];
        if slot.0 != bits {
            *slot = (bits, x.sin());
        }
        slot.1
    }
}

impl Default for SineMemo {
    fn default() -> Self {
        Self::new()
    }
}

/// The sines of an inclinometer's two slopes ([`Slopes::sensed_memo`]), one memo each.
#[derive(Debug, Clone, Default)]
pub struct SlopeSines {
    first: SineMemo,
    second: SineMemo,
}

/// [`to_sensed`] with the slopes' sines from `memo`: its value, or `None` for its error.
#[inline]
pub fn sensed_memo(
    convention: Convention,
    first: f64,
    second: f64,
    memo: &mut SlopeSines,
) -> Option<Sensed> {
    match convention {
        Convention::Slopes => Slopes { first, second }.sensed_memo(memo),
        Convention::Euler => to_sensed(convention, first, second).ok(),
    }
}

/// Converts an inclinometer pair `(first, second)`, radians, in `convention`, to the tilt.
pub fn to_tilt(convention: Convention, first: f64, second: f64) -> Result<Tilt, Error> {
    to_sensed(convention, first, second).map(|s| s.tilt)
}

/// [`to_tilt`] with the sample's specific force.
pub fn to_sensed(convention: Convention, first: f64, second: f64) -> Result<Sensed, Error> {
    match convention {
        Convention::Slopes => Slopes { first, second }.to_sensed(),
        Convention::Euler => Sensed::of(Tilt {
            roll: first,
            pitch: second,
        }),
    }
}

/// The average tilt of a window and its scatter.
#[derive(Debug, Clone, PartialEq)]
pub struct TiltMean {
    /// The mean tilt.
    pub tilt: Tilt,
    /// Samples averaged.
    pub samples: usize,
    /// Sample standard deviation of the specific-force direction about the mean, along
    /// body x and y (radians of tilt; `sqrt(Σr²/(n−1))`, 0 for one sample).
    pub scatter: [f64; 2],
    /// `Σ |r|²` of the horizontal residuals (radians²), for the consistency statistic.
    pub sum_sq: f64,
}

/// Averages tilt samples: the mean of their unit specific-force directions, renormalised
/// (exact for any spread; the angles themselves do not average linearly).
pub fn average(samples: &[Tilt]) -> Result<TiltMean, Error> {
    let mut sensed = Vec::with_capacity(samples.len());
    for s in samples {
        sensed.push(Sensed::of(*s)?);
    }
    average_sensed(&sensed)
}

/// [`average`] of samples whose forces are known ([`to_sensed`]).
pub fn average_sensed(samples: &[Sensed]) -> Result<TiltMean, Error> {
    if samples.is_empty() {
        return Err(Error::EmptyWindow("no tilt samples"));
    }
    // Each tilt validated, as `average` does: a caller's sample (a calibrated one, say) may
    // not come from `to_sensed`.
    let mut sum = Vector3::zeros();
    for s in samples {
        s.tilt.validated()?;
        sum += s.force;
    }
    let mean = Tilt::from_specific_force(&sum)?;
    let m = mean.specific_force();
    // Residuals in the body x-y plane of the mean direction (small-angle tilt errors).
    let (mut sx, mut sy) = (0.0, 0.0);
    for s in samples {
        let r = s.force - m;
        sx += r.x * r.x;
        sy += r.y * r.y;
    }
    let dof = samples.len().saturating_sub(1).max(1) as f64;
    let scatter = if samples.len() > 1 {
        [(sx / dof).sqrt(), (sy / dof).sqrt()]
    } else {
        [0.0, 0.0]
    };
    Ok(TiltMean {
        tilt: mean,
        samples: samples.len(),
        scatter,
        sum_sq: sx + sy,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slopes_and_euler_round_trip_exactly() {
        for (r, p) in [
            (0.0, 0.0),
            (10.0, 5.0),
            (-40.0, 30.0),
            (60.0, -29.0),
            (89.0, 0.5),
        ] {
            let t = Tilt::from_degrees(r, p);
            let s = t.to_slopes().unwrap();
            let back = s.to_tilt().unwrap();
            assert!((back.roll - t.roll).abs() < 1e-13, "{r} {p}");
            assert!((back.pitch - t.pitch).abs() < 1e-13, "{r} {p}");
        }
    }

    #[test]
    fn slope_signs_follow_contract() {
        // Pitch up: +x above the horizon → first slope positive (= θb).
        let s = Tilt::from_degrees(0.0, 3.0).to_slopes().unwrap();
        assert!((s.first - 3f64.to_radians()).abs() < 1e-15 && s.second.abs() < 1e-15);
        // Positive roll turns +y below the horizon (NED, z down) → second slope positive.
        let t = Tilt::from_degrees(2.0, 0.0);
        let y_down = crate::rotation::rx(t.roll) * Vector3::y();
        assert!(y_down.z > 0.0);
        assert!(t.to_slopes().unwrap().second > 0.0);
    }

    #[test]
    fn tilt_beyond_ninety_is_an_error() {
        assert!(Tilt::from_degrees(91.0, 0.0).validated().is_err());
        assert!(Tilt::from_degrees(0.0, -90.0).validated().is_err());
        assert!(Slopes::from_degrees(60.0, 40.0).to_tilt().is_err());
        assert!(Tilt::from_specific_force(&Vector3::new(0.0, 0.0, 1.0)).is_err());
        assert!(average(&[]).is_err());
    }

    mod props {
        use super::super::*;
        use proptest::prelude::*;

        proptest! {
            /// The memo's sines are `f64::sin`'s, bit for bit, through collisions (a few
            /// distinct arguments, repeated in any order, and ±0 apart) and on NaN.
            #[test]
            fn memo_sines_are_the_sines(
                xs in prop::collection::vec(
                    prop_oneof![-2.0f64..2.0, Just(0.0), Just(-0.0), Just(f64::NAN)],
                    1..20,
                ),
                order in prop::collection::vec(0usize..20, 0..200),
            ) {
                let mut memo = SineMemo::new();
                let mut pair = SlopeSines::default();
                for i in order.into_iter().chain(0..xs.len()) {
                    let x = xs[i % xs.len()];
                    prop_assert_eq!(memo.sin(x).to_bits(), x.sin().to_bits());
                    let y = xs[(i + 1) % xs.len()];
                    let a = to_sensed(Convention::Slopes, x, y);
                    let b = sensed_memo(Convention::Slopes, x, y, &mut pair);
                    prop_assert_eq!(format!("{:?}", a.ok()), format!("{b:?}"));
                }
            }

            /// The force a slopes sample carries is the specific force of its tilt, and a
            /// window of them averages as their tilts do, to rounding (the direct force is
            /// rounded fewer times than the one through the angles).
            #[test]
            fn slopes_force_is_the_tilts_force(
                run in prop::collection::vec((-1.2f64..1.2, -1.2f64..1.2), 1..50),
            ) {
                let sensed: Vec<Sensed> = run
                    .iter()
                    .filter_map(|&(a, b)| to_sensed(Convention::Slopes, a, b).ok())
                    .collect();
                prop_assume!(!sensed.is_empty());
                for s in &sensed {
                    prop_assert!((s.force - s.tilt.specific_force()).norm() < 4e-16);
                    prop_assert!((s.force.norm() - 1.0).abs() < 4e-16);
                }
                let tilts: Vec<Tilt> = sensed.iter().map(|s| s.tilt).collect();
                let (a, b) = (average_sensed(&sensed).unwrap(), average(&tilts).unwrap());
                prop_assert!((a.tilt.roll - b.tilt.roll).abs() < 1e-15);
                prop_assert!((a.tilt.pitch - b.tilt.pitch).abs() < 1e-15);
                for k in 0..2 {
                    prop_assert!((a.scatter[k] - b.scatter[k]).abs() < 1e-15);
                }
                prop_assert_eq!(a.samples, b.samples);
            }
        }
    }
}
