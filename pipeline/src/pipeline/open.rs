//! The open window's running state: its swing test ([`Swing`]) and its GGA mean
//! ([`GgaMean`]).

use crate::window::TURN_REF_SAMPLES;

/// The swing test's state for the open window.
#[derive(Debug, Clone, Default)]
pub(super) struct Swing {
    /// The window's first samples, until there are [`TURN_REF_SAMPLES`].
    pub(super) first: Vec<fusion::tilt::Tilt>,
    /// Their per-axis median, once there are enough.
    pub(super) reference: Option<fusion::tilt::Tilt>,
    /// Consecutive samples beyond the limit so far, and the time of the first.
    pub(super) run: usize,
    pub(super) since: Option<f64>,
}

impl Swing {
    /// The reference to test `tilt` against; `None` while it is still being formed (the
    /// sample is taken into it).
    pub(super) fn reference(&mut self, tilt: &fusion::tilt::Tilt) -> Option<fusion::tilt::Tilt> {
        if self.reference.is_none() {
            self.first.push(*tilt);
            if self.first.len() >= TURN_REF_SAMPLES {
                let mut roll: Vec<f64> = self.first.iter().map(|t| t.roll).collect();
                let mut pitch: Vec<f64> = self.first.iter().map(|t| t.pitch).collect();
                self.reference = Some(fusion::tilt::Tilt {
                    roll: crate::window::median(&mut roll),
                    pitch: crate::window::median(&mut pitch),
                });
            }
            return None;
        }
        self.reference
    }
}

/// The GGA positions received while the open window was open (`[site] gga_reference`).
#[derive(Debug, Default)]
pub(super) struct GgaMean {
    /// The first position of the window, the sum of the offsets from it (degrees, so the
    /// antimeridian does not split a mean) and of the σ, and the count.
    pub(super) first: Option<[f64; 2]>,
    pub(super) sum: [f64; 3],
    pub(super) n: u32,
    /// The last window's reference, for a window without a GGA of its own.
    pub(super) last: Option<crate::gravity::Reference>,
}

impl GgaMean {
    pub(super) fn add(&mut self, r: crate::gravity::Reference) {
        let f = *self.first.get_or_insert([r.lat_deg, r.lon_deg]);
        self.sum[0] += r.lat_deg - f[0];
        self.sum[1] += crate::gravity::wrap180(r.lon_deg - f[1]);
        self.sum[2] += r.sigma_m;
        self.n += 1;
    }

    /// The reference of a window that closes now: the mean of its GGAs, each of whose σ it
    /// keeps (a receiver's errors are correlated over minutes: averaging a window's fixes is
    /// no √n gain), else the previous window's.
    pub(super) fn take(&mut self) -> Option<crate::gravity::Reference> {
        if let (Some(f), true) = (self.first, self.n > 0) {
            let n = f64::from(self.n);
            self.last = Some(crate::gravity::Reference {
                kind: "gga",
                lat_deg: f[0] + self.sum[0] / n,
                lon_deg: crate::gravity::wrap180(f[1] + self.sum[1] / n),
                sigma_m: self.sum[2] / n,
            });
        }
        self.first = None;
        self.sum = [0.0; 3];
        self.n = 0;
        self.last
    }
}
