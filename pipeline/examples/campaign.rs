//! Writes a campaign recording for the whole-process benchmark (`scripts/bench_solve.sh`):
//! the pipeline bench's rig (5 Hz Sagitta tracker, 20 Hz J1939 SSI2 inclinometer, 1 Hz
//! stamped NMEA, the paper's noise, Bennett refraction, 300-frame windows) for N hours.
//!
//!     cargo run --release -p starfix-pipeline --example campaign -- HOURS DIR
//!
//! DIR gets `rig.toml` and `rec/` (as the solve tests write them); `starfix solve --config
//! DIR/rig.toml` then gives 60 windows per hour.

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(hours), Some(dir)) = (
        args.first().and_then(|h| h.parse::<usize>().ok()),
        args.get(1),
    ) else {
        eprintln!("usage: campaign HOURS DIR");
        std::process::exit(2);
    };
    let cfg = starfix_testkit::campaign(hours, std::path::Path::new(dir));
    println!("{}", cfg.display());
}
