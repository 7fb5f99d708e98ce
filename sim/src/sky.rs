//! The sky a simulated tracker sees: the [`Sky`] trait, and [`StarSky`], fusion's star-field
//! forward model (annual and diurnal aberration, refraction, Wahba fit) over IERS Earth
//! orientation.

use std::path::{Path, PathBuf};

use anyhow::Context;
use fusion::correct::Reducer;
use fusion::earth::Earth;
use fusion::eop::EopTable;
use fusion::sky::{Refraction, Site};
use fusion::units::DEG;
use fusion::Utc;
use nalgebra::Rotation3;

use crate::scenario::Scenario;

/// The sky as a star tracker sees it: the star-level forward model.
pub trait Sky: Send + Sync {
    /// The attitude C_s^i a tracker reports at UTC `t_us` (POSIX µs) for a true sensor
    /// attitude C_s^e: stars in the field of view, aberration and refraction forward, Wahba
    /// fit against catalogue directions (docs/interface.md: the report is uncorrected).
    fn tracker_report(&self, t_us: i64, c_s_e: &Rotation3<f64>) -> anyhow::Result<Rotation3<f64>>;
}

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
        Ok(StarSky {
            reducer,
            site: Site {
                lat_rad: sc.site.latitude_deg * DEG,
                lon_rad: sc.site.longitude_deg * DEG,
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
    fn tracker_report(&self, t_us: i64, c_s_e: &Rotation3<f64>) -> anyhow::Result<Rotation3<f64>> {
        let t = Utc::from_posix_micros(t_us, false)?;
        Ok(fusion::starfield::tracker_report(
            &self.reducer,
            t,
            c_s_e,
            &self.site,
        )?)
    }
}
