//! Running what a test recorded: the in-process solve, the pipeline with a hook, and the
//! errors of its output against the rig's truth.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use fusion::correct::Reducer;
use pipeline::config::Config;
use pipeline::session::{SessionSettings, SessionState, WindowRecord};

use crate::rig::Rig;

/// A fresh scratch directory under the target dir.
pub fn scratch(name: &str) -> PathBuf {
    // Beside the running test binary (target/<profile>/deps/..): each checkout and target
    // directory has its own, so two checkouts testing at once never share a scratch file.
    let base = std::env::current_exe()
        .ok()
        .and_then(|exe| exe.parent()?.parent().map(|d| d.join("scratch")))
        .unwrap_or_else(std::env::temp_dir)
        .join(name);
    let _ = std::fs::remove_dir_all(&base);
    std::fs::create_dir_all(&base).expect("mkdir");
    base
}

/// Runs the in-process solve (config → recordings → pipeline) and returns the outputs.
pub fn solve(config: &Path) -> Vec<serde_json::Value> {
    let cfg = Config::load(config).expect("config");
    cfg.for_solve().expect("for solve");
    let reducer = pipeline::eop::reducer_from_config(&cfg).expect("reducer");
    run_pipeline(config, Arc::new(reducer), |_, _| {})
}

/// The configuration's recordings through a pipeline over `reducer`; `at(k, pipeline)` is
/// called before the k-th tracker observation (from 0). The outputs, in order.
pub fn run_pipeline(
    config: &Path,
    reducer: Arc<Reducer>,
    mut at: impl FnMut(usize, &mut pipeline::Pipeline),
) -> Vec<serde_json::Value> {
    let cfg = Config::load(config).expect("config");
    let events = pipeline::recording::open_sources(&cfg, reducer.earth().leaps()).expect("open");
    let mut p = pipeline::Pipeline::new(reducer, pipeline::Settings::from_config(&cfg));
    let mut out = Vec::new();
    let mut k = 0;
    for e in events {
        let e = e.expect("read");
        if matches!(e.obs, protocols::Observation::Attitude(_)) {
            at(k, &mut p);
            k += 1;
        }
        p.handle_observation(e.source, e.receive_us, e.obs);
        while let Some(o) = p.poll_output() {
            out.push(serde_json::from_str(&o.to_json()).expect("json"));
        }
    }
    p.finish();
    while let Some(o) = p.poll_output() {
        out.push(serde_json::from_str(&o.to_json()).expect("json"));
    }
    out
}

/// The FIX objects of a solve's output.
pub fn fixes(out: &[serde_json::Value]) -> Vec<&serde_json::Value> {
    out.iter().filter(|o| o["class"] == "FIX").collect()
}

/// Angular differences of a fix from the truth, arcsec: (north, east on the sphere,
/// azimuth).
pub fn errors_arcsec(fix: &serde_json::Value, rig: &Rig) -> [f64; 3] {
    let lat = fix["lat"].as_f64().expect("lat");
    let lon = fix["lon"].as_f64().expect("lon");
    let az = fix["azimuth"].as_f64().expect("azimuth");
    let mut daz = az - rig.azimuth_deg;
    daz -= 360.0 * (daz / 360.0).round();
    [
        (lat - rig.lat_deg) * 3600.0,
        (lon - rig.lon_deg) * 3600.0 * rig.lat_deg.to_radians().cos(),
        daz * 3600.0,
    ]
}

/// Angular error of an object's `lat`/`lon` from the rig's truth, arcsec (north, east).
pub fn position_error_arcsec(o: &serde_json::Value, rig: &Rig) -> [f64; 2] {
    let lat = o["lat"].as_f64().expect("lat");
    let lon = o["lon"].as_f64().expect("lon");
    [
        (lat - rig.lat_deg) * 3600.0,
        (lon - rig.lon_deg) * 3600.0 * rig.lat_deg.to_radians().cos(),
    ]
}

/// The in-process solve of `config` and the session its FIX objects make, as `starfix session`
/// rebuilds it from a fix log (every FIX through `WindowRecord::from_json`).
pub fn solve_session(config: &Path) -> (Vec<serde_json::Value>, Option<serde_json::Value>) {
    let out = solve(config);
    let cfg = Config::load(config).expect("config");
    let mut s = SessionState::new(SessionSettings::from_config(&cfg));
    for o in &out {
        if let Some(w) = WindowRecord::from_json(o) {
            s.handle_fix(w);
        }
    }
    let session = s
        .current()
        .map(|x| serde_json::from_str(&x.to_json()).expect("json"));
    (out, session)
}
