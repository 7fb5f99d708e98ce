//! Tracker corrections: annual aberration, diurnal aberration and refraction, removed from a
//! reported attitude the way a tracker sees them.
//!
//! A tracker fits the catalogue (ICRS) directions of the stars it identifies to where it sees
//! them (docs/interface.md): the apparent directions, displaced by aberration (observer velocity) and
//! refraction. The reported `C_s^i` is therefore the true attitude turned by the best-fit
//! rotation of that displacement field over the field of view. [`Reducer`] rebuilds that
//! rotation: it pushes a uniform virtual star field (equal-area rings across the field of
//! view, [`ring_field`]) through the forward model of aberration and refraction
//! ([`Sky::apparent`]) and refits it with [`wahba`], then applies its inverse.
//!
//! The correction changes slowly (the annual aberration turns with the Earth, ~0.0015″/s), so
//! it is computed at knots every [`Reducer::knot_seconds`] and linearly interpolated. A knot
//! holds the correction for one uncorrected Earth-fixed attitude and its first-order change
//! with the attitude (refraction's gradient is ~1.3″ per degree at 30° from the zenith); it
//! serves frames within [`Reducer::reuse_tolerance_arcsec`] of that attitude, where the
//! neglected second order is below 0.001″.

mod knots;

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use nalgebra::{Rotation3, UnitQuaternion, Vector3};

use crate::earth::Earth;
use crate::knot::{Stars, PER_RING, RINGS};
use crate::rotation;
use crate::sky::{ephemeris, Effects, Refraction, Site, Sky};
use crate::time::Utc;
use crate::units::ARCSEC;
use crate::wahba::{ring_field, wahba};
use crate::Error;
use knots::Knot;

/// How a star-field fit iterates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum FitMode {
    /// Until converged; each star's refraction solved (and stored in its `StarRefraction`).
    Converge,
    /// One iteration from a converged neighbouring fit, the stars' refraction taken to first
    /// order about it: what a knot's `jac` differentiates, by differences in its test.
    #[cfg(test)]
    Perturbed,
}

/// Magnitudes of the corrections applied to a frame, arcseconds (rotation angles of the
/// fitted corrections).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Applied {
    /// Annual aberration.
    pub annual_arcsec: f64,
    /// Diurnal aberration (zero without a site).
    pub diurnal_arcsec: f64,
    /// Refraction (zero without a site or with `Refraction::None`).
    pub refraction_arcsec: f64,
    /// All of them together.
    pub total_arcsec: f64,
}

/// A reduced frame: the corrected attitude and what was applied.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reduction {
    /// Corrected sensor → ITRS rotation `C_s^e`, as a unit quaternion (what the Karcher
    /// mean takes).
    pub q_s_e: UnitQuaternion<f64>,
    /// The corrections removed.
    pub applied: Applied,
}

/// A frame rotated into the Earth frame, not yet corrected ([`Reducer::prepare`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prepared {
    t: Utc,
    /// `C_e^i(t)ᵀ C_s^i(reported)`.
    q_raw_e: UnitQuaternion<f64>,
    /// TAI seconds since MJD 0 (the knot clock).
    tai_s: f64,
}

impl Prepared {
    /// The frame's UTC.
    pub fn time(&self) -> Utc {
        self.t
    }

    /// The frame in the Earth frame, uncorrected: `C_e^i(t)ᵀ C_s^i(reported)`.
    pub fn raw_earth(&self) -> UnitQuaternion<f64> {
        self.q_raw_e
    }

    /// A frame at the same instant with the uncorrected Earth-frame attitude `q_raw_e`.
    pub fn at_attitude(&self, q_raw_e: UnitQuaternion<f64>) -> Prepared {
        Prepared { q_raw_e, ..*self }
    }
}

/// Knots kept: a 60 s window has 16; a fix makes three passes over it (no site, two sites).
const CACHE_KNOTS: usize = 64;
/// Geocentric skies (and ephemeris nodes) kept: the knots of a window and its neighbours.
const CACHE_SKIES: usize = 8;
/// A fit has converged when an iteration moves it by less than this (1e-7″).
const FIT_CONVERGED_RAD: f64 = 5e-13;
/// The least a fit's error is taken to shrink by per iteration when judging what is left
/// (the displacement field's gradient: ~1e-4 for aberration, up to ~1e-3 for refraction
/// 60° from the zenith; see `fit`). Only ever a bound from above on the shrinking: the
/// observed ratio of two updates is used where it is larger.
const FIT_CONTRACTION: f64 = 1e-3;
/// Iterations a fit from the identity may take (it needs three or four; see `fit`).
const FIT_MAX_ITERATIONS: usize = 8;
/// Spacing of the `epv00` grid the knots interpolate, days (30 min).
const EPHEMERIS_STEP_DAYS: f64 = 1.0 / 48.0;
const J2000_JD: f64 = 2_451_545.0;

/// The knot clock of an instant: TAI seconds since MJD 0, from TT (continuous across leap
/// seconds).
fn tai_seconds(tt: crate::time::Tt) -> f64 {
    (tt.0.hi - 2_400_000.5) * 86_400.0 + tt.0.lo * 86_400.0 - crate::time::TT_MINUS_TAI_S
}

/// An Earth-frame correction's rotation vector (`Knot::q_e`) as the inertial rotation a fit
/// in `sky` iterates.
fn to_inertial(sky: &Sky, q_e: &Vector3<f64>) -> Rotation3<f64> {
    sky.c_e_i * rotation::exp(q_e) * sky.c_e_i.inverse()
}

/// Turns reported tracker attitudes into corrected Earth-fixed attitudes `C_s^e`.
///
/// `Send + Sync`: the knot cache sits behind a `Mutex`; use through `&self`.
#[derive(Debug)]
pub struct Reducer {
    /// Shared by the reducers of one table with another air ([`Reducer::with_refraction`]).
    earth: Arc<Earth>,
    refraction: Refraction,
    fov_rad: f64,
    knot_s: f64,
    reuse_tol_rad: f64,
    field: Vec<Vector3<f64>>,
    cache: Mutex<Vec<Knot>>,
    /// Geocentric skies of recent knot indices.
    skies: Mutex<Vec<(u64, Sky)>>,
    /// `epv00` at recent grid nodes: (node, Earth velocity / c, Sun distance au).
    ephemeris: Mutex<Vec<(i64, Vector3<f64>, f64)>>,
    knots_computed: AtomicU64,
}

impl Reducer {
    /// A reducer with a 20° field of view, knots every 4 s, reuse within 600″.
    /// Errors: a refraction model with out-of-range pressure or temperature.
    pub fn new(earth: Earth, refraction: Refraction) -> Result<Reducer, Error> {
        refraction.check()?;
        let fov_rad = 20f64.to_radians();
        Ok(Reducer {
            earth: Arc::new(earth),
            refraction,
            fov_rad,
            knot_s: 4.0,
            reuse_tol_rad: 600.0 * ARCSEC,
            field: ring_field(fov_rad / 2.0, RINGS, PER_RING, 0.0),
            cache: Mutex::new(Vec::with_capacity(CACHE_KNOTS)),
            skies: Mutex::new(Vec::with_capacity(CACHE_SKIES)),
            ephemeris: Mutex::new(Vec::with_capacity(CACHE_SKIES)),
            knots_computed: AtomicU64::new(0),
        })
    }

    /// Sets the full field of view of the tracker (degrees, 1–90).
    pub fn with_fov_deg(mut self, fov_deg: f64) -> Result<Reducer, Error> {
        if !(fov_deg.is_finite() && (1.0..=90.0).contains(&fov_deg)) {
            return Err(Error::InvalidInput {
                what: "field of view",
                reason: format!("{fov_deg}° is not in [1, 90]"),
            });
        }
        self.fov_rad = fov_deg.to_radians();
        self.field = ring_field(self.fov_rad / 2.0, RINGS, PER_RING, 0.0);
        self.clear_cache();
        Ok(self)
    }

    /// Sets the knot spacing (s, 0.1–60) and the reuse tolerance (arcsec, 0.1–3600).
    pub fn with_knots(mut self, knot_s: f64, reuse_tol_arcsec: f64) -> Result<Reducer, Error> {
        // `contains` is false for NaN, so this also rejects non-finite values.
        let ok = (0.1..=60.0).contains(&knot_s) && (0.1..=3600.0).contains(&reuse_tol_arcsec);
        if !ok {
            return Err(Error::InvalidInput {
                what: "knot settings",
                reason: format!("{knot_s} s / {reuse_tol_arcsec}″ out of range"),
            });
        }
        self.knot_s = knot_s;
        self.reuse_tol_rad = reuse_tol_arcsec * ARCSEC;
        self.clear_cache();
        Ok(self)
    }

    /// This reducer (same Earth orientation table, field of view and knots) with another
    /// refraction model: a window solved with the air measured during it. Its knot cache
    /// starts empty (knots of one air do not serve another).
    /// Errors: a refraction model out of range.
    pub fn with_refraction(&self, refraction: Refraction) -> Result<Reducer, Error> {
        refraction.check()?;
        Ok(Reducer {
            earth: Arc::clone(&self.earth),
            refraction,
            fov_rad: self.fov_rad,
            knot_s: self.knot_s,
            reuse_tol_rad: self.reuse_tol_rad,
            field: self.field.clone(),
            cache: Mutex::new(Vec::with_capacity(CACHE_KNOTS)),
            skies: Mutex::new(Vec::with_capacity(CACHE_SKIES)),
            ephemeris: Mutex::new(
                self.ephemeris
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .clone(),
            ),
            knots_computed: AtomicU64::new(0),
        })
    }

    fn clear_cache(&self) {
        self.cache.lock().unwrap_or_else(|e| e.into_inner()).clear();
        self.skies.lock().unwrap_or_else(|e| e.into_inner()).clear();
    }

    /// The Earth orientation model.
    pub fn earth(&self) -> &Earth {
        &self.earth
    }
    /// The refraction model.
    pub fn refraction(&self) -> Refraction {
        self.refraction
    }
    /// Full field of view, radians.
    pub fn fov_rad(&self) -> f64 {
        self.fov_rad
    }
    /// Knot spacing, seconds.
    pub fn knot_seconds(&self) -> f64 {
        self.knot_s
    }
    /// Star-field fits made for knots so far (a diagnostic: frames served from the cache
    /// cost none).
    pub fn knots_computed(&self) -> u64 {
        self.knots_computed.load(Ordering::Relaxed)
    }
    /// Reuse tolerance of a knot, arcseconds.
    pub fn reuse_tolerance_arcsec(&self) -> f64 {
        self.reuse_tol_rad / ARCSEC
    }

    /// The sky at `t` seen from `site` (geocentric without one): `C_e^i`, velocities,
    /// vertical. Errors: `t` outside the EOP table, invalid time or site.
    pub fn sky(&self, t: Utc, site: Option<&Site>) -> Result<Sky, Error> {
        self.geocentric_sky(t)?.at(site)
    }

    /// The geocentric sky of the knot at `tai_k` (TAI seconds, the knot clock), `t_k`: knots
    /// of every site share it (`epv00` is the costliest part of a knot after the fits).
    fn knot_sky(&self, tai_k: f64, t_k: Utc) -> Result<Sky, Error> {
        let key = tai_k.to_bits();
        let hit = {
            let skies = self.skies.lock().unwrap_or_else(|e| e.into_inner());
            skies.iter().find(|(kk, _)| *kk == key).map(|(_, s)| *s)
        };
        if let Some(sky) = hit {
            return Ok(sky);
        }
        let sky = self.interpolated_sky(t_k)?;
        let mut skies = self.skies.lock().unwrap_or_else(|e| e.into_inner());
        skies.insert(0, (key, sky));
        skies.truncate(CACHE_SKIES);
        Ok(sky)
    }

    /// The geocentric sky at `t` with `epv00` evaluated at `t` itself (what [`Reducer::sky`]
    /// and the forward model use).
    fn geocentric_sky(&self, t: Utc) -> Result<Sky, Error> {
        let st = self.earth.state(t)?;
        let (v_earth, sun_au) = ephemeris(st.tt.0.hi, st.tt.0.lo)?;
        Ok(Sky {
            c_e_i: st.c_e_i,
            v_earth,
            v_site: Vector3::zeros(),
            sun_au,
            up: None,
            refraction: self.refraction,
        })
    }

    /// The geocentric sky at `t` with the Earth's velocity and Sun distance interpolated
    /// linearly between `epv00` evaluations on a grid [`EPHEMERIS_STEP_DAYS`] apart (cached):
    /// what the reduction's knots use. The velocity's curvature (v ω² h²/8 with the annual ω;
    /// the Moon's monthly 12.5 m/s term contributes less) leaves < 1e-3 m/s over 30 min,
    /// i.e. < 4e-12 rad of aberration, where `epv00` itself costs as much as a knot's fits.
    fn interpolated_sky(&self, t: Utc) -> Result<Sky, Error> {
        let st = self.earth.state(t)?;
        let days = (st.tt.0.hi - J2000_JD) + st.tt.0.lo;
        let x = days / EPHEMERIS_STEP_DAYS;
        let n = x.floor();
        let f = x - n;
        let (v0, s0) = self.grid_ephemeris(n as i64)?;
        let (v1, s1) = self.grid_ephemeris(n as i64 + 1)?;
        Ok(Sky {
            c_e_i: st.c_e_i,
            v_earth: v0 * (1.0 - f) + v1 * f,
            v_site: Vector3::zeros(),
            sun_au: s0 * (1.0 - f) + s1 * f,
            up: None,
            refraction: self.refraction,
        })
    }

    /// `epv00` at grid node `n` (TT = J2000 + n · step), cached.
    fn grid_ephemeris(&self, n: i64) -> Result<(Vector3<f64>, f64), Error> {
        {
            let grid = self.ephemeris.lock().unwrap_or_else(|e| e.into_inner());
            if let Some((_, v, s)) = grid.iter().find(|(m, _, _)| *m == n) {
                return Ok((*v, *s));
            }
        }
        let (v, s) = ephemeris(J2000_JD, n as f64 * EPHEMERIS_STEP_DAYS)?;
        let mut grid = self.ephemeris.lock().unwrap_or_else(|e| e.into_inner());
        grid.insert(0, (n, v, s));
        grid.truncate(CACHE_SKIES);
        Ok((v, s))
    }

    /// The inertial correction `Q` with `C_s^i(true) = Q C_s^i(reported)`: the virtual field
    /// placed at the estimate `q · c_rep` and refitted from `q`, until an update moves `Q` by
    /// less than [`FIT_CONVERGED_RAD`], or leaves less than that to move by the geometric
    /// bound ([`FIT_CONTRACTION`]; [`FitMode`]). Each iteration shrinks the error by the
    /// displacement field's gradient (~1e-4 for aberration, up to ~1e-3 for refraction 60°
    /// from the zenith), so a fit from the identity takes three, one seeded by a knot two. `stars` holds each
    /// virtual star's refraction from the previous fit ([`StarRefraction`]; default: none
    /// known) and is left holding the last iteration's (direction, apparent) pairs.
    fn fit(
        &self,
        sky: &Sky,
        c_rep: &Rotation3<f64>,
        effects: Effects,
        mut q: Rotation3<f64>,
        stars: &mut Stars,
        mode: FitMode,
    ) -> Result<Rotation3<f64>, Error> {
        let max_iterations = match mode {
            FitMode::Converge => FIT_MAX_ITERATIONS,
            #[cfg(test)]
            FitMode::Perturbed => 1,
        };
        // The field is `ring_field(_, RINGS, PER_RING, _)`: RINGS · PER_RING stars, the
        // length of every `stars` array here.
        debug_assert_eq!(self.field.len(), stars.refraction.len());
        let Stars { refraction, pairs } = stars;
        let ob = sky.observer(effects);
        let mut previous = None;
        for i in 0..max_iterations {
            // Converging, the stars move by the whole correction (≲ 5e-4 rad) from the first
            // iteration to the second, so both solve eq. (2); from the third on they move by
            // ≲ 1e-3 of that, and first order about the second leaves R″Δ²/2 < 1e-15 rad.
            let linear = match mode {
                FitMode::Converge => i >= 2,
                #[cfg(test)]
                FitMode::Perturbed => true,
            };
            let c_est = q * c_rep;
            pairs.clear();
            for (d, star) in self.field.iter().zip(refraction.iter_mut()) {
                let u = c_est * d;
                pairs.push((u, sky.apparent_from(&u, &ob, effects, star, linear)?));
            }
            let next = wahba(pairs)?;
            // The update's angle, from the skew part (exact to its cube at these sizes).
            let m = (next * q.inverse()).into_inner();
            let moved = Vector3::new(
                m[(2, 1)] - m[(1, 2)],
                m[(0, 2)] - m[(2, 0)],
                m[(1, 0)] - m[(0, 1)],
            )
            .norm()
                * 0.5;
            q = next;
            // Converged: this update was below the tolerance, or what is left after it is.
            // The error shrinks geometrically, by r per iteration (the field's gradient,
            // taken as at least 1e-3: module doc), so what is left is ≤ moved·r/(1 − r).
            let left = previous.map(|p: f64| {
                let r = (moved / p).max(FIT_CONTRACTION);
                if r < 0.5 {
                    moved * r / (1.0 - r)
                } else {
                    f64::INFINITY
                }
            });
            if moved < FIT_CONVERGED_RAD || left.is_some_and(|l| l < FIT_CONVERGED_RAD) {
                break;
            }
            previous = Some(moved);
        }
        Ok(q)
    }

    /// Corrected sensor → ITRS attitude `C_s^e` from the reported `C_s^i` at `t`. With
    /// `site: None` only annual aberration is removed (the first pass, before the position is
    /// known); with a site, diurnal aberration and refraction too.
    ///
    /// Errors: a non-finite or non-orthonormal matrix, `t` outside the EOP table, a site off
    /// the Earth, a field of view reaching below the horizon (with refraction).
    pub fn reduce(
        &self,
        t: Utc,
        c_s_i_reported: &Rotation3<f64>,
        site: Option<&Site>,
    ) -> Result<Rotation3<f64>, Error> {
        let p = self.prepare(t, c_s_i_reported)?;
        Ok(self.reduce_prepared(&p, site)?.to_rotation_matrix())
    }

    /// As [`Reducer::reduce`], also reporting the magnitudes of the corrections applied
    /// ([`Reducer::applied`]: star-field fits of their own, so meant for one frame of a
    /// window, not every frame).
    pub fn reduce_detailed(
        &self,
        t: Utc,
        c_s_i_reported: &Rotation3<f64>,
        site: Option<&Site>,
    ) -> Result<Reduction, Error> {
        let p = self.prepare(t, c_s_i_reported)?;
        Ok(Reduction {
            q_s_e: self.reduce_prepared(&p, site)?,
            applied: self.applied(&p, site)?,
        })
    }

    /// The magnitudes of the corrections a reduction of `p` at `site` removes: annual
    /// aberration alone and with diurnal, fitted directly at the frame's time; all of them,
    /// as the reduction applies them (its knots); and the increments between them.
    ///
    /// Errors: as [`Reducer::reduce_prepared`].
    pub fn applied(&self, p: &Prepared, site: Option<&Site>) -> Result<Applied, Error> {
        self.applied_on(p, site, 0.0)
    }

    /// [`Reducer::applied`] of frame `i` of a window reduced by [`Reducer::reduce_many`]:
    /// the reduction's correction taken from that window's knots.
    ///
    /// Errors: as [`Reducer::reduce_prepared`], and `i` outside `frames`.
    pub fn applied_in(
        &self,
        frames: &[Prepared],
        i: usize,
        site: Option<&Site>,
    ) -> Result<Applied, Error> {
        let p = frames.get(i).ok_or(Error::InvalidInput {
            what: "frame index",
            reason: format!("{i} is not below {}", frames.len()),
        })?;
        self.applied_on(p, site, Self::grid_of(frames, site))
    }

    /// [`Reducer::applied`] with the reduction's knots on the grid from `origin`.
    fn applied_on(&self, p: &Prepared, site: Option<&Site>, origin: f64) -> Result<Applied, Error> {
        let sky = self.interpolated_sky(p.t)?.at(site)?;
        let c_rep = sky.c_e_i * p.q_raw_e.to_rotation_matrix();
        let fit = |effects, start| {
            let mut stars = Stars::new();
            self.fit(&sky, &c_rep, effects, start, &mut stars, FitMode::Converge)
        };
        let angle = |r: &Rotation3<f64>| rotation::log(r).norm() / ARCSEC;
        // From the first pass's knots around the frame (see `seed`), when still cached.
        let kf = (p.tai_s / self.knot_s).floor();
        let (k0, alpha) = (kf as i64, p.tai_s / self.knot_s - kf);
        let ann_start = match (
            self.seed(k0 as f64 * self.knot_s, None, 0, &p.q_raw_e),
            self.seed((k0 + 1) as f64 * self.knot_s, None, 0, &p.q_raw_e),
        ) {
            (Some(a), Some(b)) => to_inertial(&sky, &(a * (1.0 - alpha) + b * alpha)),
            _ => Rotation3::identity(),
        };
        let ann = fit(Effects::Annual, ann_start)?;
        if site.is_none() {
            let a = angle(&ann);
            return Ok(Applied {
                annual_arcsec: a,
                total_arcsec: a,
                ..Applied::default()
            });
        }
        let ab = fit(Effects::Aberration, ann)?;
        // The reduction's correction, C_s^e C_raw^e⁻¹, taken to the inertial frame.
        let all_e = (self.reduce_on(p, site, origin)? * p.q_raw_e.inverse()).to_rotation_matrix();
        let all = sky.c_e_i * all_e * sky.c_e_i.inverse();
        Ok(Applied {
            annual_arcsec: angle(&ann),
            diurnal_arcsec: angle(&(ab * ann.inverse())),
            refraction_arcsec: angle(&(all * ab.inverse())),
            total_arcsec: angle(&all),
        })
    }

    /// The Earth-frame correction `Q_e` (`C_s^e = Q_e C_raw^e`) that removes annual
    /// aberration alone from `p`, fitted at its own time (no knots): what a window's mean
    /// of uncorrected frames is corrected by for its first, site-less solution.
    ///
    /// Errors: `p`'s time outside the EOP table.
    pub fn annual_correction(&self, p: &Prepared) -> Result<UnitQuaternion<f64>, Error> {
        let sky = self.interpolated_sky(p.t)?;
        let raw = p.q_raw_e.to_rotation_matrix();
        let c_rep = sky.c_e_i * raw;
        let mut stars = Stars::new();
        let q = self.fit(
            &sky,
            &c_rep,
            Effects::Annual,
            Rotation3::identity(),
            &mut stars,
            FitMode::Converge,
        )?;
        Ok(UnitQuaternion::from_rotation_matrix(
            &(sky.c_e_i.inverse() * q * sky.c_e_i),
        ))
    }

    /// The site-independent half of a reduction: the frame rotated into the Earth frame
    /// (`C_e^i` at `t`, the costly part). A window reduced at several sites (the passes of
    /// `fix::solve_window`) prepares each frame once.
    ///
    /// Errors: a non-finite or non-orthonormal matrix, `t` outside the EOP table.
    pub fn prepare(&self, t: Utc, c_s_i_reported: &Rotation3<f64>) -> Result<Prepared, Error> {
        rotation::validate("reported attitude C_s^i", c_s_i_reported.matrix())?;
        self.prepare_valid(t, c_s_i_reported)
    }

    /// [`Reducer::prepare`] of a unit quaternion `C_s^i` (as `rotation::unit_quaternion`
    /// makes from a tracker's frame): the same result to rounding, without testing the
    /// orthonormality its matrix has by construction, the Earth's rotation composed as
    /// quaternions ([`Earth::c2t_quaternion`]).
    ///
    /// Errors: a quaternion with a non-finite component or off the unit norm by more than
    /// 1e-9, `t` outside the EOP table.
    pub fn prepare_unit(&self, t: Utc, q_s_i: &UnitQuaternion<f64>) -> Result<Prepared, Error> {
        self.prepare_unit_near(t, q_s_i, &mut crate::earth::Cursor::default())
    }

    /// [`Reducer::prepare_unit`] of consecutive frames, sharing their Earth lookups
    /// ([`Earth::c2t_quaternion_near`]): the same results.
    pub fn prepare_unit_near(
        &self,
        t: Utc,
        q_s_i: &UnitQuaternion<f64>,
        cursor: &mut crate::earth::Cursor,
    ) -> Result<Prepared, Error> {
        let n = q_s_i.coords.norm();
        // Written so that NaN also fails.
        if (n - 1.0).abs().partial_cmp(&1e-9) != Some(std::cmp::Ordering::Less) {
            return Err(Error::InvalidInput {
                what: "reported attitude C_s^i",
                reason: format!("quaternion norm {n} is not 1"),
            });
        }
        let (c2t, tt) = self.earth.c2t_quaternion_near(t, cursor)?;
        Ok(Prepared {
            t,
            q_raw_e: UnitQuaternion::new_normalize(c2t.into_inner() * q_s_i.into_inner()),
            tai_s: tai_seconds(tt),
        })
    }

    /// [`Reducer::prepare`] after its check.
    fn prepare_valid(&self, t: Utc, c_s_i_reported: &Rotation3<f64>) -> Result<Prepared, Error> {
        let st = self.earth.state(t)?;
        Ok(Prepared {
            t,
            q_raw_e: UnitQuaternion::from_rotation_matrix(&(st.c_e_i.inverse() * c_s_i_reported)),
            tai_s: tai_seconds(st.tt),
        })
    }

    /// The same correction without knots or cache (slow: a star-field fit per call). For
    /// tests of the cached path.
    pub fn reduce_direct(
        &self,
        t: Utc,
        c_s_i_reported: &Rotation3<f64>,
        site: Option<&Site>,
    ) -> Result<Rotation3<f64>, Error> {
        rotation::validate("reported attitude C_s^i", c_s_i_reported.matrix())?;
        let sky = self.sky(t, site)?;
        let effects = if site.is_some() {
            Effects::All
        } else {
            Effects::Annual
        };
        let mut stars = Stars::new();
        let q = self.fit(
            &sky,
            c_s_i_reported,
            effects,
            Rotation3::identity(),
            &mut stars,
            FitMode::Converge,
        )?;
        Ok(sky.c_e_i.inverse() * q * c_s_i_reported)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures;
    use nalgebra::Matrix3;
    use proptest::prelude::*;

    fn reducer() -> Reducer {
        fixtures::reducer(Refraction::None)
    }

    #[test]
    fn prepare_unit_is_prepare_of_the_quaternions_matrix() {
        let r = reducer();
        let t = Utc {
            mjd: 60000,
            sod: 4321.5,
        };
        for q in [
            [1.0, 0.0, 0.0, 0.0],
            [0.5, -0.5, 0.5, 0.5],
            [0.1, 0.7, -0.7, 0.1],
        ] {
            let q = crate::rotation::unit_quaternion(q).unwrap();
            // The same frame to rounding: the quaternion chain and the matrices' agree to
            // `era00`'s rounding, 1.1e-13 (`earth`), the matrix of `q` is `q` to a few ulps.
            let unit = r.prepare_unit(t, &q).unwrap();
            let full = r.prepare(t, &q.to_rotation_matrix()).unwrap();
            assert_eq!((unit.t, unit.tai_s), (full.t, full.tai_s));
            let d = unit.q_raw_e.angle_to(&full.q_raw_e);
            assert!(d < 1.1e-13 + 2e-15, "{d:e}");
        }
        let bad = |c: [f64; 4]| {
            UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(c[0], c[1], c[2], c[3]))
        };
        for c in [[f64::NAN, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.001], [0.0; 4]] {
            assert!(r.prepare_unit(t, &bad(c)).is_err(), "{c:?}");
        }
    }

    /// A window of `n` frames 0.2 s apart from `t0`: a fixed Earth-frame attitude turned by
    /// a deterministic scatter of ~20″ per axis, the frames from `jump` on (if any) 900″
    /// further (beyond the 600″ reuse tolerance: knots of their own), as `prepare` makes them.
    fn window(
        red: &Reducer,
        t0: Utc,
        n: usize,
        jump: Option<std::ops::Range<usize>>,
    ) -> Vec<Prepared> {
        window_at(
            red,
            t0,
            n,
            jump,
            Rotation3::from_euler_angles(0.3, -1.1, 2.0),
        )
    }

    /// [`window`] about the Earth-frame attitude `a_e`.
    fn window_at(
        red: &Reducer,
        t0: Utc,
        n: usize,
        jump: Option<std::ops::Range<usize>>,
        a_e: Rotation3<f64>,
    ) -> Vec<Prepared> {
        (0..n)
            .map(|i| {
                let x = i as f64;
                let mut off =
                    Vector3::new((x * 1.3).sin(), (x * 2.9).cos(), (x * 0.7).sin()) * 20.0;
                if jump.as_ref().is_some_and(|j| j.contains(&i)) {
                    off.x += 900.0;
                }
                let t = Utc {
                    sod: t0.sod + 0.2 * x,
                    ..t0
                };
                let c_e_i = red.sky(t, None).unwrap().c_e_i;
                red.prepare(t, &(c_e_i * a_e * Rotation3::new(off * ARCSEC)))
                    .unwrap()
            })
            .collect()
    }

    /// The knot tests' reducer (Bennett refraction, knots 60 s apart, reuse within 600″), a
    /// site at 35° N 50° E and an instant 30 s after a knot of the shared grid.
    fn knots_setup() -> (Reducer, Site, Utc) {
        let air = Refraction::Bennett {
            pressure_kpa: 101.0,
            temperature_c: 10.0,
        };
        let site = Site {
            lat_rad: 35f64.to_radians(),
            lon_rad: 50f64.to_radians(),
            height_m: 0.0,
        };
        let t0 = Utc {
            mjd: 60_477,
            sod: 72_030.0,
        };
        let red = fixtures::reducer(air).with_knots(60.0, 600.0).unwrap();
        (red, site, t0)
    }

    #[test]
    fn reduce_many_is_reduce_prepared_frame_by_frame() {
        let new = || knots_setup().0;
        let (_, site, t0) = knots_setup();
        // 60 s across a knot, with frames that need knots of their own and then do not.
        let frames = window(&new(), t0, 300, Some(100..120));
        for site in [None, Some(&site)] {
            let (many, one) = (new(), new());
            let mut got = Vec::new();
            many.reduce_many(&frames, site, &mut got).unwrap();
            let grid = Reducer::grid_of(&frames, site);
            let want: Vec<_> = frames
                .iter()
                .map(|p| one.reduce_on(p, site, grid).unwrap())
                .collect();
            assert_eq!(got, want, "site {site:?}");
            assert_eq!(many.knots_computed(), one.knots_computed());
        }
    }

    #[test]
    fn windows_at_their_sites_reduce_to_the_same_bits_in_either_order() {
        // Two consecutive windows, the second's first knot at the first's last instant, their
        // sites 1e-6 rad apart (a window's own solution each): whichever is reduced first, on
        // one reducer, each gives the same bits (what lets windows be solved on any thread).
        let (_, site_a, t0) = knots_setup();
        let site_b = Site {
            lat_rad: site_a.lat_rad + 1e-6,
            ..site_a
        };
        let a = window(&knots_setup().0, t0, 300, None);
        let b = window(
            &knots_setup().0,
            Utc {
                sod: t0.sod + 60.0,
                ..t0
            },
            300,
            None,
        );
        let reduce = |red: &Reducer, frames: &[Prepared], site: &Site| {
            let mut out = Vec::new();
            red.reduce_many(frames, Some(site), &mut out).unwrap();
            out
        };
        let (first, second) = (knots_setup().0, knots_setup().0);
        let (a1, b1) = (reduce(&first, &a, &site_a), reduce(&first, &b, &site_b));
        let (b2, a2) = (reduce(&second, &b, &site_b), reduce(&second, &a, &site_a));
        assert_eq!(a1, a2);
        assert_eq!(b1, b2);
    }

    #[test]
    fn a_window_at_a_site_takes_two_knots_on_its_own_grid_within_the_interpolation_bound() {
        // 300 frames, 59.8 s from 30 s after a shared knot: three knots on the shared grid.
        let (red, site, t0) = knots_setup();
        // The boresight (sensor +z) at the site's zenith.
        let (lat, lon) = (site.lat_rad, site.lon_rad);
        let up = Vector3::new(lat.cos() * lon.cos(), lat.cos() * lon.sin(), lat.sin());
        let a_e = Rotation3::rotation_between(&Vector3::z(), &up).unwrap();
        let frames = window_at(&red, t0, 300, None, a_e);
        let mut got = Vec::new();
        red.reduce_many(&frames, Some(&site), &mut got).unwrap();
        assert_eq!(red.knots_computed(), 2);
        // Against a knot-free fit per frame, as the shared grid's knots: linear interpolation
        // between knots 60 s apart errs by about A (ωe h)²/8 = 20.5″ (7.29e-5 · 60)²/8 =
        // 4.9e-5″ (`pipeline::eop`), whichever instants the knots are at; the Jacobian's
        // second order at 20″ of scatter comes on top (10 % allowed).
        let (mut worst, mut shared): (f64, f64) = (0.0, 0.0);
        for (p, q) in frames.iter().zip(&got) {
            let c_s_i = red.sky(p.t, None).unwrap().c_e_i * p.q_raw_e.to_rotation_matrix();
            let direct = red.reduce_direct(p.t, &c_s_i, Some(&site)).unwrap();
            let off = |q: &UnitQuaternion<f64>| {
                rotation::log(&(q.to_rotation_matrix() * direct.inverse())).norm() / ARCSEC
            };
            worst = worst.max(off(q));
            shared = shared.max(off(&red.reduce_prepared(p, Some(&site)).unwrap()));
        }
        assert!(worst < 1.1 * 4.9e-5, "{worst}″");
        assert!(
            worst < 1.05 * shared,
            "{worst}″ against {shared}″ on the shared grid"
        );
        assert!(worst > 1e-6, "{worst}″: no interpolation error at all");
    }

    #[test]
    fn the_annual_correction_of_the_raw_mean_is_the_mean_of_the_corrected_frames() {
        // What the first, site-less solution of `fix` relies on.
        let red = fixtures::reducer(Refraction::None)
            .with_knots(60.0, 600.0)
            .unwrap();
        let t0 = Utc {
            mjd: 60_477,
            sod: 72_030.0,
        };
        let frames = window(&red, t0, 300, None);
        let cfg = crate::karcher::Config::default();
        let raw: Vec<_> = frames.iter().map(Prepared::raw_earth).collect();
        let mut corrected = Vec::new();
        red.reduce_many(&frames, None, &mut corrected).unwrap();
        let raw_mean = crate::karcher::mean(&raw, &cfg).unwrap().mean;
        let of_raw = red
            .annual_correction(&frames[150].at_attitude(raw_mean))
            .unwrap()
            * raw_mean;
        let of_corrected = crate::karcher::mean(&corrected, &cfg).unwrap().mean;
        // The Earth turns the correction by 4.2e-7 rad a minute, and frame 150 is 0.1 s
        // after the frames' mean time: 7e-10 rad, the rest second order.
        let d = of_raw.angle_to(&of_corrected);
        assert!(d < 1e-9, "{d:e} rad");
        // Not a vacuous agreement: the correction itself is annual aberration's ~20″.
        let applied = of_raw.angle_to(&crate::karcher::mean(&raw, &cfg).unwrap().mean) / ARCSEC;
        assert!((5.0..21.0).contains(&applied), "{applied}″");
    }

    #[test]
    fn reducer_is_send_sync() {
        fn assert_send_sync<T: Send + Sync>() {}
        assert_send_sync::<Reducer>();
    }

    #[test]
    fn knots_with_their_jacobian_match_the_direct_fit_low_in_the_sky() {
        // Boresight 60° from the zenith (stars 20–40° up, refraction 1.3′–2.6′, gradient
        // ~5″/°), frames up to 550″ from the attitude a knot was fitted for: the knot's
        // correction carried by its Jacobian must agree with a knot-free fit within 0.001″
        // (the reuse tolerance's promise, module doc).
        let (red, site, t0) = knots_setup();
        let t0 = Utc {
            sod: t0.sod - 20.0,
            ..t0
        };
        let sky = red.sky(t0, Some(&site)).unwrap();
        // Sensor +z toward azimuth ~0 at 30° elevation: turn the local vertical by 60°.
        let up = sky.up.unwrap();
        let east = Vector3::z().cross(&up).normalize();
        let tilt = Rotation3::new(east * 60f64.to_radians());
        let look = Rotation3::rotation_between(&Vector3::z(), &(tilt * up)).unwrap();
        let base = look;
        // Offsets in the sensor frame: (x, y, boresight z), arcsec.
        let err = |off: Vector3<f64>, i: f64| {
            let c = base * Rotation3::new(off * ARCSEC);
            let t = Utc {
                sod: t0.sod + i,
                ..t0
            };
            let cached = red.reduce(t, &c, Some(&site)).unwrap();
            let direct = red.reduce_direct(t, &c, Some(&site)).unwrap();
            rotation::log(&(cached * direct.inverse())).norm() / ARCSEC
        };
        let e0 = err(Vector3::zeros(), 0.0);
        let roll = err(Vector3::new(0.0, 0.0, 550.0), 1.0);
        let cross = [
            err(Vector3::new(150.0, 0.0, 0.0), 2.0),
            err(Vector3::new(0.0, -150.0, 0.0), 3.0),
            err(Vector3::new(100.0, 100.0, 400.0), 4.0),
        ];
        let worst = cross.iter().fold(e0.max(roll), |a, b| a.max(*b));
        assert_eq!(
            red.knots_computed(),
            2,
            "one pair of knots served every frame"
        );
        assert!(
            worst < 0.001,
            "at the knot {e0}″, roll 550″: {roll}″, cross 150″: {cross:?}″"
        );
    }

    /// A knot's `jac` against forward differences of what it differentiates (one fit
    /// iteration from the converged fit at the turned attitude, the stars' refraction to
    /// first order): geocentric, a site with Bennett's refraction 60° from the zenith, and
    /// ERFA's at 20°. The two differ by the differences' truncation, ε/2 times the second
    /// derivative: refraction's `A tan z` has 2A tan z sec² z, taken at the field's edge
    /// (z + 10°, A = 60″), aberration's is ≲ |v| = 1e-4; by the logarithm's curvature, which
    /// the differences include and `jac` leaves out, |q_e|/2 ≈ 5e-5 of |jac|; and by
    /// rounding over ε, 1e-16/1e-4.
    #[test]
    fn knot_jacobian_matches_forward_differences() {
        let t = Utc {
            mjd: 60_477,
            sod: 72_010.0,
        };
        let site = Site {
            lat_rad: 35f64.to_radians(),
            lon_rad: 50f64.to_radians(),
            height_m: 0.0,
        };
        let bennett = Refraction::Bennett {
            pressure_kpa: 101.0,
            temperature_c: 10.0,
        };
        let erfa = Refraction::erfa(crate::sky::Air {
            pressure_hpa: 1013.0,
            temperature_c: 10.0,
            humidity_pct: 50.0,
            wavelength_um: 0.6,
        })
        .unwrap();
        for (refraction, site, zenith_deg) in [
            (Refraction::None, None, 30.0f64),
            (bennett, Some(&site), 60.0),
            (erfa, Some(&site), 20.0),
        ] {
            let red = fixtures::reducer(refraction);
            let sky = red.interpolated_sky(t).unwrap().at(site).unwrap();
            // The local vertical in ITRS (geocentric: any direction).
            let up = match sky.up {
                Some(up) => sky.c_e_i.inverse() * up,
                None => Vector3::new(0.6, 0.7, 0.4).normalize(),
            };
            let east = Vector3::z().cross(&up).normalize();
            let look = Rotation3::new(east * zenith_deg.to_radians()) * up;
            let c_raw_e = Rotation3::rotation_between(&Vector3::z(), &look).unwrap();
            let knot = red.knot(0.0, 0, t, 0.0, &c_raw_e, site, true).unwrap();
            let main = if site.is_some() {
                Effects::All
            } else {
                Effects::Annual
            };
            let fit = |c_raw: &Rotation3<f64>, start, stars: &mut Stars, mode| {
                let c_rep = sky.c_e_i * c_raw;
                let q = red.fit(&sky, &c_rep, main, start, stars, mode).unwrap();
                (q, rotation::log(&(sky.c_e_i.inverse() * q * sky.c_e_i)))
            };
            let mut stars = Stars::new();
            let (q, q_e) = fit(
                &c_raw_e,
                Rotation3::identity(),
                &mut stars,
                FitMode::Converge,
            );
            assert_eq!(q_e, knot.q_e);
            const EPS: f64 = 1e-4;
            let mut fd = Matrix3::zeros();
            for i in 0..3 {
                let d = Rotation3::new(Vector3::ith(i, EPS));
                let (_, q_d) = fit(&(d * c_raw_e), q, &mut stars.clone(), FitMode::Perturbed);
                fd.set_column(i, &((q_d - q_e) / EPS));
            }
            let z = (zenith_deg + 10.0).to_radians();
            let a = if site.is_some() { 60.0 * ARCSEC } else { 0.0 };
            let second = 2.0 * a * z.tan() / z.cos().powi(2) + 1e-4;
            let bound = 0.5 * EPS * second + 5e-5 * knot.jac.amax() + 1e-12;
            let err = (knot.jac - fd).amax();
            assert!(
                err < bound,
                "{refraction:?}: {err:e} > {bound:e}, jac {}",
                knot.jac
            );
            assert!(
                knot.jac.amax() < 2e-3 && knot.jac.amax() > 1e-5,
                "{}",
                knot.jac
            );
        }
    }

    #[test]
    fn interpolated_ephemeris_matches_epv00() {
        // The bound of `interpolated_sky`: 4e-12 rad of aberration (|Δv|/c), over a day of
        // instants between grid nodes, at perihelion (2024-01-03) and aphelion (2024-07-05).
        let red = reducer();
        for mjd in [60312, 60496] {
            for i in 0..97 {
                let t = Utc {
                    mjd,
                    sod: i as f64 * 893.7,
                };
                let exact = red.geocentric_sky(t).unwrap();
                let interp = red.interpolated_sky(t).unwrap();
                let dv = (exact.v_earth - interp.v_earth).norm();
                assert!(dv < 4e-12, "{mjd} {}: {dv:e}", t.sod);
                // The Sun distance's curvature over h = 30 min, (e a ω² + d ω_m²) h²/8: the
                // orbit's e = 0.0167 at a = 1 au with the annual ω (2.7e-10 au), plus the
                // Earth's monthly d = 4670 km (3.1e-5 au) about the Earth–Moon barycentre
                // (0.9e-10 au): 3.6e-10 au. It enters `ab` only through 2e-8 × 1/r.
                let ds = (exact.sun_au - interp.sun_au).abs();
                assert!(ds < 3.6e-10, "{mjd} {}: {ds:e} au", t.sod);
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]

        #[test]
        fn output_is_a_rotation(q in prop::array::uniform4(-1.0f64..1.0), sod in 0.0f64..86400.0) {
            let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            prop_assume!(n > 0.1);
            let r = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]))
                .to_rotation_matrix();
            let t = Utc { mjd: 60000, sod };
            let c = reducer().reduce(t, &r, None).unwrap();
            let m = c.matrix();
            prop_assert!((m.transpose() * m - nalgebra::Matrix3::identity()).amax() < 1e-12);
            prop_assert!((m.determinant() - 1.0).abs() < 1e-12);
        }

        #[test]
        fn any_matrix_is_a_result_not_a_panic(v in prop::array::uniform9(prop_oneof![any::<f64>(), -1.0f64..1.0])) {
            let r = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_row_slice(&v));
            let t = Utc { mjd: 60000, sod: 100.0 };
            let site = Site { lat_rad: 0.5, lon_rad: 1.0, height_m: 10.0 };
            let red = reducer();
            let _ = red.reduce(t, &r, None);
            let _ = red.reduce(t, &r, Some(&site));
        }
    }
}
