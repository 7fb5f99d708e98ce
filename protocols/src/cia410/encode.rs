//! CiA 410 TPDO encoder (simulator, tests).

use embedded_can::{Id, StandardId};

use super::frame::{Cia410Config, SlopeWidth};
use crate::Error;

/// The TPDO carrying `raw` counts at `width` (`Auto` means 32-bit when a value does not fit
/// 16 bits, else 16-bit).
pub fn encode_slopes(
    config: &Cia410Config,
    width: SlopeWidth,
    raw: [i32; 2],
) -> Result<(Id, Vec<u8>), Error> {
    let fits16 = raw.iter().all(|&v| i16::try_from(v).is_ok());
    let width = match width {
        SlopeWidth::Auto if fits16 => SlopeWidth::Bits16,
        SlopeWidth::Auto => SlopeWidth::Bits32,
        w => w,
    };
    let mut d = Vec::with_capacity(8);
    match width {
        SlopeWidth::Bits16 => {
            for v in raw {
                let v = i16::try_from(v).map_err(|_| Error::Unencodable {
                    field: "slope",
                    reason: format!("{v} counts do not fit 16 bits"),
                })?;
                d.extend_from_slice(&v.to_le_bytes());
            }
        }
        SlopeWidth::Bits32 | SlopeWidth::Auto => {
            for v in raw {
                d.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    // Invariant: node id ≤ 127 (checked by `Cia410Config::new`), so the COB-ID ≤ 0x1FF.
    let id = StandardId::new(config.cob_id()).unwrap_or(StandardId::ZERO);
    Ok((Id::Standard(id), d))
}

/// The TPDO for angles in degrees, rounded to the nearest count of the resolution.
pub fn encode_slopes_deg(
    config: &Cia410Config,
    width: SlopeWidth,
    angles_deg: [f64; 2],
) -> Result<(Id, Vec<u8>), Error> {
    let mut raw = [0i32; 2];
    for (r, a) in raw.iter_mut().zip(angles_deg) {
        let c = (a / config.resolution_deg()).round();
        if !(c.is_finite() && c >= f64::from(i32::MIN) && c <= f64::from(i32::MAX)) {
            return Err(Error::Unencodable {
                field: "angles_deg",
                reason: format!("{a}° is out of range at this resolution"),
            });
        }
        *r = c as i32;
    }
    encode_slopes(config, width, raw)
}
