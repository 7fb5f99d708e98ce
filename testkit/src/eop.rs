//! The bundled IERS files (data/eop) and what tests build from them: THE reducer, a table
//! cut short, the leap-second table.

use std::path::PathBuf;

use fusion::correct::Reducer;
use fusion::earth::Earth;
use fusion::eop::EopTable;
use fusion::sky::Refraction;
use fusion::time::LeapTable;

/// The repository's bundled IERS files (data/eop), so the tests need nothing outside the checkout.
pub const EOP_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/eop");

/// The bundled `finals2000A.all`.
pub fn eop_file() -> PathBuf {
    PathBuf::from(EOP_DIR).join("finals2000A.all")
}

/// The reducer over the bundled EOP files with `refraction`: the one way tests build one.
pub fn reducer(refraction: Refraction) -> Reducer {
    let finals = std::fs::read_to_string(eop_file()).expect("finals2000A.all");
    reducer_from(&finals, refraction)
}

/// The reducer over `finals` (finals2000A text, e.g. [`trimmed_finals`]) with the bundled
/// leap-second file beside it.
pub fn reducer_from(finals: &str, refraction: Refraction) -> Reducer {
    let leap = std::fs::read_to_string(eop_file().with_file_name("Leap_Second.dat")).ok();
    let table = EopTable::from_files(finals, leap.as_deref()).expect("eop table");
    Reducer::new(Earth::new(table), refraction).expect("reducer")
}

/// The bundled finals2000A.all with every row after MJD `last` removed (MJD in columns
/// 8–15, the IERS ReadMe's layout): a table that ends when a test needs it to.
pub fn trimmed_finals(last: i64) -> String {
    let finals = std::fs::read_to_string(eop_file()).expect("finals");
    finals
        .lines()
        .filter(|l| {
            l.get(7..15)
                .and_then(|m| m.trim().parse::<f64>().ok())
                .is_some_and(|m| (m as i64) <= last)
        })
        .map(|l| format!("{l}\n"))
        .collect()
}

/// The leap-second table beside the EOP file (IERS `Leap_Second.dat`).
pub fn leap_table() -> LeapTable {
    let text = std::fs::read_to_string(eop_file().with_file_name("Leap_Second.dat"))
        .expect("Leap_Second.dat");
    LeapTable::parse(&text).expect("leap table")
}
