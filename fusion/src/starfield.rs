//! The forward model of a star tracker, for simulators and tests.
//!
//! [`tracker_report`] is what a tracker on the ground reports: from the true attitude it
//! places a uniform star field in the field of view, moves every star to where it is seen
//! (annual and diurnal aberration, refraction: [`crate::sky::Sky::apparent`]), measures
//! the apparent directions in the sensor frame and fits them to the catalogue directions
//! with [`wahba`] — as the tracker does. Nothing in it adds a correction back: the reported
//! attitude comes out of the fit.

use nalgebra::Rotation3;

use crate::correct::Reducer;
use crate::rotation;
use crate::sky::{Effects, Site};
use crate::time::Utc;
use crate::wahba::{ring_field, wahba};
use crate::Error;

/// Stars of the simulated tracker: denser than the reducer's virtual field and turned
/// differently, so the test does not see the reducer's own field.
const SIM_RINGS: usize = 15;
const SIM_PER_RING: usize = 13;

/// What a tracker reports (`C_s^i` against catalogue directions) at `t` when its true
/// sensor → ITRS attitude is `c_s_e_true` at `site`: true attitude → uniform star field in the
/// field of view → aberration (annual + diurnal) and refraction forward → apparent directions
/// in the sensor frame → Wahba fit to the catalogue directions.
///
/// Errors: `t` outside the EOP table, bad matrix or site, a field of view below the horizon.
pub fn tracker_report(
    reducer: &Reducer,
    t: Utc,
    c_s_e_true: &Rotation3<f64>,
    site: &Site,
) -> Result<Rotation3<f64>, Error> {
    rotation::validate("true attitude C_s^e", c_s_e_true.matrix())?;
    let sky = reducer.sky(t, Some(site))?;
    let c_s_i = sky.c_e_i * c_s_e_true;
    let field = ring_field(reducer.fov_rad() / 2.0, SIM_RINGS, SIM_PER_RING, 0.3);
    let mut pairs = Vec::with_capacity(field.len());
    for d in &field {
        let u = c_s_i * d; // the star's catalogue direction
        let a = sky.apparent(&u, Effects::All)?; // where it is seen
        let measured = c_s_i.inverse() * a; // on the detector
        pairs.push((measured, u));
    }
    // The tracker's attitude: the rotation taking measured (sensor) to catalogue directions.
    wahba(&pairs)
}
