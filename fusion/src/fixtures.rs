//! What the unit tests share: the bundled IERS files and what is built from them.

use crate::correct::Reducer;
use crate::earth::Earth;
use crate::eop::EopTable;
use crate::sky::Refraction;

/// The bundled `finals2000A.all`.
pub(crate) const FINALS: &str = include_str!("../../data/eop/finals2000A.all");

/// The bundled `Leap_Second.dat`.
pub(crate) const LEAP_SECONDS: &str = include_str!("../../data/eop/Leap_Second.dat");

/// The bundled EOP table, read with the bundled leap-second file.
pub(crate) fn eop() -> EopTable {
    EopTable::from_files(FINALS, Some(LEAP_SECONDS)).unwrap()
}

/// A reducer on [`eop`] (default field of view and knots).
pub(crate) fn reducer(refraction: Refraction) -> Reducer {
    Reducer::new(Earth::new(eop()), refraction).unwrap()
}
