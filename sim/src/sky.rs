//! The real sky for the simulated tracker: fusion's star-field forward model (annual and
//! diurnal aberration, refraction, Wahba fit) over IERS Earth orientation.

use std::path::{Path, PathBuf};

use anyhow::Context;
use fusion::correct::Reducer;
use fusion::earth::Earth;
use fusion::eop::EopTable;
use fusion::sky::{Refraction, Site};
use fusion::Utc;
use nalgebra::{Matrix3, Rotation3};

use crate::scenario::Scenario;
use crate::Sky;

/// The repository's bundled EOP file (`data/eop/finals2000A.all`).
pub fn repo_eop_file() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/eop/finals2000A.all")
}

/// The star-level sky of a scenario.
#[derive(Debug)]
pub struct StarSky {
    reducer: Reducer,
    site: Site,
}

impl StarSky {
    /// The sky from an EOP file (with `Leap_Second.dat` beside it when present).
    pub fn from_eop_file(sc: &Scenario, eop_file: &Path) -> anyhow::Result<StarSky> {
        let finals = std::fs::read_to_string(eop_file)
            .with_context(|| format!("cannot read EOP file {}", eop_file.display()))?;
        let leap = eop_file
            .parent()
            .map(|d| d.join("Leap_Second.dat"))
            .and_then(|p| std::fs::read_to_string(p).ok());
        StarSky::from_text(sc, &finals, leap.as_deref())
            .with_context(|| format!("EOP file {}", eop_file.display()))
    }

    /// The sky from EOP text.
    pub fn from_text(sc: &Scenario, finals: &str, leap: Option<&str>) -> anyhow::Result<StarSky> {
        let table = EopTable::from_files(finals, leap)?;
        let refraction = match sc.atmosphere.refraction.as_str() {
            "none" => Refraction::None,
            _ => Refraction::Bennett {
                pressure_kpa: sc.atmosphere.pressure_kpa,
                temperature_c: sc.atmosphere.temperature_c,
            },
        };
        let reducer = Reducer::new(Earth::new(table), refraction)?;
        let d = std::f64::consts::PI / 180.0;
        Ok(StarSky {
            reducer,
            site: Site {
                lat_rad: sc.site.latitude_deg * d,
                lon_rad: sc.site.longitude_deg * d,
                height_m: sc.site.height_m,
            },
        })
    }

    /// The reducer (its Earth and refraction model).
    pub fn reducer(&self) -> &Reducer {
        &self.reducer
    }
}

impl Sky for StarSky {
    fn tracker_report(&self, t_us: i64, c_s_e: &Matrix3<f64>) -> anyhow::Result<Matrix3<f64>> {
        let t = Utc::from_posix_micros(t_us, false)?;
        let r = fusion::starfield::tracker_report(
            &self.reducer,
            t,
            &Rotation3::from_matrix_unchecked(*c_s_e),
            &self.site,
        )?;
        Ok(*r.matrix())
    }
}
