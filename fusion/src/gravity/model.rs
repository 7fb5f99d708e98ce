//! Reading GeographicLib's gravity-model files (C. Karney's `GravityModel` format):
//! `NAME.egm`, text metadata headed `EGMF-1`, and `NAME.egm.cof`, the binary coefficients.

use super::harmonic::{c_len, Coefficients, Normalization};

/// Why a gravity model could not be read. Each names the file (`NAME.egm` or `NAME.egm.cof`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GravityError {
    /// The metadata file is not usable.
    #[error("{file}: {reason}")]
    Metadata {
        /// `NAME.egm`.
        file: String,
        /// What is wrong (with the line number, from 1, where there is one).
        reason: String,
    },
    /// The coefficient file is not usable.
    #[error("{file}: {reason}")]
    Coefficients {
        /// `NAME.egm.cof`.
        file: String,
        /// What is wrong.
        reason: String,
    },
}

/// The `.egm` keys that matter here (GeographicLib's `ReadMetadata`).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Metadata {
    pub description: Option<String>,
    pub model_radius: f64,
    pub model_mass: f64,
    pub angular_velocity: f64,
    pub reference_radius: f64,
    pub reference_mass: f64,
    /// The flattening, or else the dynamical form factor J₂.
    pub shape: Shape,
    pub height_offset: f64,
    pub correction_multiplier: f64,
    pub normalization: Normalization,
    pub id: [u8; 8],
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Shape {
    Flattening(f64),
    J2(f64),
}

/// A number, or a fraction `p/q` (as `Flattening 1/298.257223563`); finite only.
fn number(s: &str) -> Option<f64> {
    let v = match s.split_once('/') {
        Some((p, q)) => p.trim().parse::<f64>().ok()? / q.trim().parse::<f64>().ok()?,
        None => s.parse::<f64>().ok()?,
    };
    v.is_finite().then_some(v)
}

pub(crate) fn parse_metadata(file: &str, text: &str) -> Result<Metadata, GravityError> {
    let err = |reason: String| GravityError::Metadata {
        file: file.to_string(),
        reason,
    };
    let mut lines = text.lines();
    let first = lines.next().unwrap_or("").trim_end();
    // "EGMF-" then the version, optionally followed by blanks and anything.
    let version = first.strip_prefix("EGMF-").ok_or_else(|| {
        err(format!(
            "line 1: not a gravity model (no EGMF-1 signature): {first:?}"
        ))
    })?;
    let version = version.split_whitespace().next().unwrap_or("");
    if version != "1" {
        return Err(err(format!("line 1: unknown version EGMF-{version}")));
    }
    let nan = f64::NAN;
    let (mut model_radius, mut model_mass, mut angular_velocity) = (nan, nan, nan);
    let (mut reference_radius, mut reference_mass) = (nan, nan);
    let (mut flattening, mut j2) = (None, None);
    let (mut height_offset, mut correction_multiplier) = (0.0, 1.0);
    let mut normalization = Normalization::Full;
    let mut id = None;
    let mut description = None;
    for (i, raw) in lines.enumerate() {
        let line_no = i + 2;
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let (key, val) = match line.split_once(char::is_whitespace) {
            Some((k, v)) => (k, v.trim()),
            None => (line, ""),
        };
        let num = || {
            number(val).ok_or_else(|| {
                err(format!(
                    "line {line_no}: {key} {val:?} is not a finite number"
                ))
            })
        };
        match key {
            "Description" => description = Some(val.to_string()),
            "ModelRadius" => model_radius = num()?,
            "ModelMass" => model_mass = num()?,
            "AngularVelocity" => angular_velocity = num()?,
            "ReferenceRadius" => reference_radius = num()?,
            "ReferenceMass" => reference_mass = num()?,
            "Flattening" => flattening = Some(num()?),
            "DynamicalFormFactor" => j2 = Some(num()?),
            "HeightOffset" => height_offset = num()?,
            "CorrectionMultiplier" => correction_multiplier = num()?,
            "Normalization" => {
                normalization = match val {
                    "Full" | "FULL" => Normalization::Full,
                    "Schmidt" | "SCHMIDT" => Normalization::Schmidt,
                    _ => {
                        return Err(err(format!(
                            "line {line_no}: unknown Normalization {val:?} (Full or Schmidt)"
                        )))
                    }
                }
            }
            "ByteOrder" if !matches!(val, "Little" | "LITTLE") => {
                return Err(err(format!(
                    "line {line_no}: ByteOrder {val:?} is not supported (only Little)"
                )));
            }
            "ID" => {
                let b: [u8; 8] = val
                    .as_bytes()
                    .try_into()
                    .map_err(|_| err(format!("line {line_no}: ID {val:?} is not 8 characters")))?;
                id = Some(b);
            }
            // Name, Publisher, ReleaseDate, … : informational, and unknown keys are skipped.
            _ => {}
        }
    }
    let positive = |v: f64, key: &str| {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else if v.is_nan() {
            Err(err(format!("{key} is missing")))
        } else {
            Err(err(format!("{key} {v} is not positive")))
        }
    };
    let model_radius = positive(model_radius, "ModelRadius")?;
    let model_mass = positive(model_mass, "ModelMass")?;
    let reference_radius = positive(reference_radius, "ReferenceRadius")?;
    let reference_mass = positive(reference_mass, "ReferenceMass")?;
    let correction_multiplier = positive(correction_multiplier, "CorrectionMultiplier")?;
    if angular_velocity.is_nan() {
        return Err(err("AngularVelocity is missing".into()));
    }
    // As GeographicLib, the flattening wins when both are given.
    let shape = match (flattening, j2) {
        (Some(f), _) => Shape::Flattening(f),
        (None, Some(j)) => Shape::J2(j),
        (None, None) => {
            return Err(err(
                "neither Flattening nor DynamicalFormFactor is given".into()
            ))
        }
    };
    let id = id.ok_or_else(|| err("ID is missing".into()))?;
    Ok(Metadata {
        description,
        model_radius,
        model_mass,
        angular_velocity,
        reference_radius,
        reference_mass,
        shape,
        height_offset,
        correction_multiplier,
        normalization,
        id,
    })
}

/// The two coefficient sets of a `.egm.cof`: the potential, and the geoid correction (None
/// when the file's second set is N = M = −1 or empty).
pub(crate) fn parse_coefficients(
    file: &str,
    id: &[u8; 8],
    bytes: &[u8],
) -> Result<(Coefficients, Option<Coefficients>), GravityError> {
    let err = |reason: String| GravityError::Coefficients {
        file: file.to_string(),
        reason,
    };
    let (head, mut rest) = bytes.split_at_checked(8).ok_or_else(|| {
        err(format!(
            "{} bytes: too short for the 8-byte ID",
            bytes.len()
        ))
    })?;
    if head != id {
        return Err(err(format!(
            "ID {:?} does not match the metadata's {:?}",
            String::from_utf8_lossy(head),
            String::from_utf8_lossy(id)
        )));
    }
    let main = read_set(&mut rest, "the potential").map_err(&err)?;
    let main = main.ok_or_else(|| err("the potential's coefficient set is empty".into()))?;
    if main.c(0, 0) != 0.0 {
        return Err(err(format!("C(0,0) is {} (must be 0)", main.c(0, 0))));
    }
    let correction = read_set(&mut rest, "the correction").map_err(&err)?;
    if !rest.is_empty() {
        return Err(err(format!(
            "{} bytes follow the correction set",
            rest.len()
        )));
    }
    Ok((main, correction))
}

fn take<'a>(rest: &mut &'a [u8], n: usize) -> Option<&'a [u8]> {
    let (a, b) = rest.split_at_checked(n)?;
    *rest = b;
    Some(a)
}

fn read_i32(rest: &mut &[u8]) -> Option<i32> {
    let b: [u8; 4] = take(rest, 4)?.try_into().ok()?;
    Some(i32::from_le_bytes(b))
}

fn read_f64s(rest: &mut &[u8], n: usize) -> Option<Vec<f64>> {
    let bytes = take(rest, n.checked_mul(8)?)?;
    Some(
        bytes
            .chunks_exact(8)
            .map(|c| {
                let mut b = [0u8; 8];
                b.copy_from_slice(c);
                f64::from_le_bytes(b)
            })
            .collect(),
    )
}

/// One set: int32 N, int32 M (N ≥ M ≥ −1), then C and S; lengths are checked against the
/// bytes left before anything is allocated.
fn read_set(rest: &mut &[u8], what: &str) -> Result<Option<Coefficients>, String> {
    let (n, m) = match (read_i32(rest), read_i32(rest)) {
        (Some(n), Some(m)) => (n, m),
        _ => return Err(format!("truncated: {what}'s N and M are missing")),
    };
    if !(n >= m && m >= -1) {
        return Err(format!("{what}: bad degree and order N = {n}, M = {m}"));
    }
    if m < 0 {
        return Ok(None);
    }
    let (n, m) = (n as usize, m as usize);
    let len = c_len(n, m).ok_or_else(|| format!("{what}: N = {n}, M = {m} is too large"))?;
    let slen = len - (n + 1);
    if (len + slen).saturating_mul(8) > rest.len() {
        return Err(format!(
            "truncated: {what} (N = {n}, M = {m}) needs {} bytes, {} are left",
            (len + slen).saturating_mul(8),
            rest.len()
        ));
    }
    let c = read_f64s(rest, len).ok_or_else(|| format!("truncated: {what}'s C"))?;
    let s = read_f64s(rest, slen).ok_or_else(|| format!("truncated: {what}'s S"))?;
    if let Some(i) = c.iter().chain(&s).position(|v| !v.is_finite()) {
        return Err(format!("{what}: coefficient {i} is not finite"));
    }
    Coefficients::new(n, m, c, s)
        .map(Some)
        .ok_or_else(|| format!("{what}: inconsistent sizes"))
}

/// A `.egm.cof` file's bytes: `id`, the potential's set, the correction set (N = M = −1 when
/// None), little-endian, as [`GravityModel::parse`](super::GravityModel::parse) (and
/// GeographicLib) read them.
pub fn to_cof(id: &[u8; 8], main: &Coefficients, correction: Option<&Coefficients>) -> Vec<u8> {
    let mut out = id.to_vec();
    for set in [Some(main), correction] {
        match set {
            Some(s) => {
                // Degrees come from an i32 in a parsed file; a larger set cannot be written.
                let n = i32::try_from(s.max_degree()).unwrap_or(i32::MAX);
                let m = i32::try_from(s.max_order()).unwrap_or(i32::MAX);
                out.extend_from_slice(&n.to_le_bytes());
                out.extend_from_slice(&m.to_le_bytes());
                let (c, sv) = s.columns();
                for v in c.iter().chain(sv) {
                    out.extend_from_slice(&v.to_le_bytes());
                }
            }
            None => {
                out.extend_from_slice(&(-1i32).to_le_bytes());
                out.extend_from_slice(&(-1i32).to_le_bytes());
            }
        }
    }
    out
}
