//! [`WindowJob`]: a closed window with everything its solve needs, and its solve: the checks
//! that discard it (too few frames or samples, an expired table, motion) or the FIX it gives.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::sync::Arc;

use fusion::correct::Reducer;
use fusion::covariance::{ErrorSpec, Inconsistency, Sigmas, Source};
use fusion::fix::FixConfig;
use fusion::solver::{Deflection, Mount};
use fusion::units::ARCSEC;

use crate::clock::Clock;
use crate::config::{self, Role};
use crate::fixout::{
    ClockInfo, Corrections, Discarded, EopInfo, Fix, Output, Scatter, SourceCount,
};
use crate::gravity::{geodetic, measured, Deflections};
use crate::settings::Settings;
use crate::window::{
    is_motion, screen_tilt, Closed, Sample, TiltScreen, TILT_GATE_FLOOR_ARCSEC,
    TURN_PERSIST_SAMPLES,
};

/// A window that moved without a trend (vibration, an oscillation, a bump): scatter beyond
/// `ratio` × the configured white noise on a tracker axis or tilt angle, or a quarter or
/// more of its frames gated as outliers (a few misidentified star fields are far fewer).
fn unsteady(
    s: &crate::solve::Solved,
    e: &config::Errors,
    ratio: f64,
    frames: usize,
) -> Option<String> {
    let outliers = s.fix.rejected.len();
    if outliers * 4 >= frames.max(1) {
        return Some(format!(
            "{outliers} of {frames} tracker frames are outliers: the attitude was not steady"
        ));
    }
    let tilt_spec = e.accel_ug * 1e-6 / ARCSEC;
    let tr = s.fix.scatter.tracker_rad;
    let checks = [
        ("tracker cross x", tr[0], e.tracker_cross_arcsec),
        ("tracker cross y", tr[1], e.tracker_cross_arcsec),
        ("tracker roll", tr[2], e.tracker_roll_arcsec),
        ("tilt x", s.fix.tilt.scatter[0], tilt_spec),
        ("tilt y", s.fix.tilt.scatter[1], tilt_spec),
    ];
    for (name, scatter_rad, spec) in checks {
        let sc = crate::solve::arcsec(scatter_rad);
        if spec > 0.0 && sc > ratio * spec {
            return Some(format!(
                "{name} scatter {sc:.1}\" is {:.1}× the configured {spec:.1}\"",
                sc / spec
            ));
        }
    }
    None
}

/// What a window's solve reads besides the window: the settings, fixed for the pipeline's
/// life, shared by its jobs.
#[derive(Debug)]
pub(crate) struct JobContext {
    pub(crate) settings: Settings,
    mount: Mount,
    deflection: Option<Deflection>,
}

impl JobContext {
    /// The context of `settings`: its mount and deflection of the vertical built once.
    pub(crate) fn new(settings: Settings) -> Self {
        let [r, p, y] = settings.mount_deg;
        // A configured deflection goes through the solve (`fusion::fix`), as it always did;
        // a model's depends on the position and is applied after it (`geodetic`).
        let deflection = settings
            .site
            .as_ref()
            .and_then(|s| match s.deflections.as_deref() {
                Some(Deflections::Configured {
                    xi_arcsec,
                    eta_arcsec,
                }) => Some(Deflection::from_arcsec(*xi_arcsec, *eta_arcsec)),
                _ => None,
            });
        JobContext {
            mount: Mount::from_degrees(r, p, y),
            deflection,
            settings,
        }
    }
}

/// A closed window with everything its solve needs, owned (`Send`): its frames and tilt
/// samples, the settings, the reducer captured when the window opened, and the clock's
/// reading of its times when it became ready. [`WindowJob::solve`] is a pure function of it.
#[derive(Debug)]
pub struct WindowJob {
    window: u64,
    w: Closed,
    samples: Vec<Sample>,
    reducer: Arc<Reducer>,
    ctx: Arc<JobContext>,
    /// UTC of the first frame, the last and the middle.
    utc: [Option<fusion::Utc>; 3],
    clock_steps: u64,
    /// Why the window's table cannot solve it (it ends before the window does).
    expired: Option<String>,
    /// Days left in the window's table at its middle.
    days_left: Option<i64>,
}

/// A solved window, to be handed back with [`crate::Pipeline::complete`].
#[derive(Debug)]
pub struct WindowDone {
    window: u64,
    output: Output,
}

impl WindowDone {
    /// The window's number and its output.
    pub(crate) fn into_parts(self) -> (u64, Output) {
        (self.window, self.output)
    }
}

impl WindowJob {
    /// Window number `window` of `w` and its tilt `samples`, to be solved with `reducer`:
    /// what `clock` makes of its times now, and whether the table still covers it.
    pub(crate) fn new(
        window: u64,
        w: Closed,
        samples: Vec<Sample>,
        reducer: Arc<Reducer>,
        ctx: Arc<JobContext>,
        clock: &Clock,
    ) -> Self {
        let utc = match w.span() {
            Some((start, end)) => [start, end, 0.5 * (start + end)].map(|t| clock.utc_at(t).ok()),
            None => [None; 3],
        };
        let leaps = clock.leaps();
        let mjd = utc.map(|u| u.and_then(|u| u.mjd_f64(leaps).ok()));
        let table = reducer.earth().eop();
        // Past the table's last day the window cannot be solved (no extrapolation:
        // `fusion::eop::EopTable::at_mjd`).
        let expired = mjd[1].filter(|&m| m > table.range().1 as f64).map(|_| {
            format!(
                "the IERS table ends {}: install a newer finals2000A.all at [eop] file and \
                 reload (systemctl reload starfixd)",
                crate::eop::mjd_date(crate::eop::ends_mjd(table))
            )
        });
        let days_left = mjd[2].map(|m| crate::eop::days_left(table, m));
        WindowJob {
            window,
            w,
            samples,
            reducer,
            ctx,
            utc,
            clock_steps: clock.steps(),
            expired,
            days_left,
        }
    }

    /// The window's number (1, 2, … in the order windows became ready).
    pub fn window(&self) -> u64 {
        self.window
    }

    /// The UTC day (MJD) of the window's earliest frame, if it has frames: with
    /// [`crate::eop::covers`], whether a table read from a later day can solve it.
    pub fn first_day(&self) -> Option<i64> {
        self.w.frames.iter().map(|f| f.utc.mjd).min()
    }

    /// The job solved with `reducer` instead of the one captured when its window opened: a
    /// table covering more days (see [`crate::eop::load_from`]).
    pub fn with_reducer(mut self, reducer: Arc<Reducer>) -> Self {
        self.reducer = reducer;
        self
    }

    /// Solves the window: a FIX (numbered when handed back) or a discarded WINDOW.
    pub fn solve(self) -> WindowDone {
        let output = self.evaluate();
        WindowDone {
            window: self.window,
            output,
        }
    }

    fn evaluate(&self) -> Output {
        let (w, samples) = (&self.w, &self.samples);
        let settings = &self.ctx.settings;
        let cfg = settings.window;
        if w.span().is_none() {
            return self.discard("too-few-frames", "no usable tracker frame".into());
        }
        if w.frames.len() < cfg.min_frames as usize {
            let detail = format!(
                "{} usable tracker frames, minimum {}",
                w.frames.len(),
                cfg.min_frames
            );
            return self.discard("too-few-frames", detail);
        }
        // Far tilt outliers out before anything averages them (docs/robustness.md): isolated
        // ones are corruption, a run of them or a quarter of the window is the rig moving.
        let screen = screen_tilt(
            samples,
            settings.sources.len(),
            TILT_GATE_FLOOR_ARCSEC * ARCSEC,
        );
        let (run, run_source) = screen.longest_run;
        if run >= TURN_PERSIST_SAMPLES
            || (!samples.is_empty() && screen.rejected.len() * 4 >= samples.len())
        {
            let name = settings
                .sources
                .get(run_source)
                .map_or("?", |s| s.name.as_str());
            let detail = format!(
                "{} of {} tilt samples beyond the outlier gate ({:.1}\"), {run} in a row from \
                 {name}: the tilt changed",
                screen.rejected.len(),
                samples.len(),
                crate::solve::arcsec(screen.gate_rad)
            );
            return self.discard("motion", detail);
        }
        let screened: Cow<'_, [Sample]> = if screen.rejected.is_empty() {
            Cow::Borrowed(samples)
        } else {
            let mut out = Vec::with_capacity(samples.len() - screen.rejected.len());
            let mut next = screen.rejected.iter().peekable();
            for (i, x) in samples.iter().enumerate() {
                if next.peek() == Some(&&i) {
                    next.next();
                } else {
                    out.push(*x);
                }
            }
            Cow::Owned(out)
        };
        if screened.len() < cfg.min_tilt_samples as usize {
            let detail = format!(
                "{} tilt samples ({} rejected as outliers), minimum {}",
                screened.len(),
                screen.rejected.len(),
                cfg.min_tilt_samples
            );
            return self.discard("too-few-tilt-samples", detail);
        }
        let sigma_t = w.frames.iter().map(|f| f.sigma_t).sum::<f64>() / w.frames.len() as f64;
        let e = settings.errors;
        let spec = ErrorSpec {
            tracker_cross_arcsec: e.tracker_cross_arcsec,
            tracker_roll_arcsec: e.tracker_roll_arcsec,
            accel_ug: e.accel_ug,
            alignment_deg: e.alignment_deg,
            gravity_ug: e.gravity_ug,
            clock_s: sigma_t,
        };
        let fcfg = FixConfig {
            deflection: self.ctx.deflection,
            // One pass at the solved position, as before `fusion::fix` existed: the default
            // two move the golden fixes by a few mas (kept until they are regenerated).
            position_passes: 1,
            ..FixConfig::new(self.ctx.mount, spec)
        };
        if let Some(detail) = &self.expired {
            return self.discard("eop-expired", detail.clone());
        }
        // The calibration is removed from every tilt sample before the solve (docs/interface.md
        // `[calibration]`); the session's design (`fusion::session`) uses the same definition.
        // Without one the samples are solved as they are (not copied: a window holds a
        // thousand); a calibrated sample's force is that of its calibrated tilt.
        let calibrated: Cow<'_, [Sample]> = match settings.calibration {
            None => screened,
            Some(c) => screened
                .iter()
                .map(|s| {
                    let mut s = *s;
                    s.tilt.roll -= c.tilt_offset_arcsec[0] * ARCSEC;
                    s.tilt.pitch -= c.tilt_offset_arcsec[1] * ARCSEC;
                    s.force = s.tilt.specific_force();
                    s
                })
                .collect(),
        };
        // The air measured during the window: its own refraction (a reducer sharing the
        // table, its knots its own); the configured air is the captured reducer's.
        let windowed =
            match crate::air::reducer_for(w.air.as_ref(), &settings.refraction, &self.reducer) {
                Ok(r) => r,
                Err(err) => return self.discard("solve-failed", err.to_string()),
            };
        let reducer = windowed.as_ref().unwrap_or(&self.reducer);
        let mut solved = match crate::solve::solve(reducer, &fcfg, &w.frames, &calibrated) {
            Ok(s) => s,
            Err(err) => return self.discard("solve-failed", err.to_string()),
        };
        if let Some(c) = settings.calibration {
            // Its σ replaces the misalignment about the body's horizontal axes it removes.
            let rig = fusion::covariance::Rig::at(
                &solved.fix.solution,
                solved.fix.tilt.tilt,
                self.ctx.mount,
            );
            let sigma = nalgebra::Vector2::new(c.sigma_arcsec[0], c.sigma_arcsec[1]) * ARCSEC;
            match fusion::session::calibrated_covariance(
                &solved.fix.cov,
                &rig,
                e.alignment_deg.to_radians(),
                &sigma,
            ) {
                Ok(cov) => {
                    solved.fix.cov = cov;
                    solved.fix.sigmas = Sigmas::of(&cov);
                }
                Err(err) => return self.discard("solve-failed", err.to_string()),
            }
        }
        // The refraction's own σ (the air's and the formula's) at the boresight.
        let air_report = match w
            .air
            .as_ref()
            .map(|a| crate::air::report(a, settings, self.ctx.mount, &mut solved.fix))
        {
            None => None,
            Some(Ok(r)) => Some(r),
            Some(Err(err)) => return self.discard("solve-failed", err.to_string()),
        };
        if solved.fix.frames < cfg.min_frames as usize {
            let detail = format!(
                "{} frames left after rejecting {} outliers, minimum {}",
                solved.fix.frames,
                solved.fix.rejected.len(),
                cfg.min_frames
            );
            return self.discard("too-few-frames", detail);
        }
        // Motion: any axis trending beyond the noise.
        // (x·π)/648 000, in this order: x·ARCSEC may differ in the last bit, and the floor
        // decides which windows are discarded.
        let floor = cfg.motion_floor_arcsec * std::f64::consts::PI / 648_000.0;
        let names = ["tracker cross x", "tracker cross y", "tracker roll"];
        for (t, name) in solved.tracker_trend.iter().zip(names) {
            if let Some(t) = t {
                if is_motion(t, cfg.motion_sigma, floor) {
                    let detail = format!(
                        "{name} changed {:.2}\" across the window (σ {:.2}\")",
                        crate::solve::arcsec(t.change),
                        crate::solve::arcsec(t.sigma)
                    );
                    return self.discard("motion", detail);
                }
            }
        }
        for (t, name) in solved.tilt_trend.iter().zip(["tilt roll", "tilt pitch"]) {
            if let Some(t) = t {
                if is_motion(t, cfg.motion_sigma, floor) {
                    let detail = format!(
                        "{name} changed {:.2}\" across the window (σ {:.2}\")",
                        crate::solve::arcsec(t.change),
                        crate::solve::arcsec(t.sigma)
                    );
                    return self.discard("motion", detail);
                }
            }
        }
        if let Some(detail) = unsteady(&solved, &e, cfg.max_scatter_ratio, w.frames.len()) {
            return self.discard("motion", detail);
        }
        self.publish(solved.fix, sigma_t, &screen, air_report)
    }

    fn discard(&self, reason: &'static str, detail: String) -> Output {
        let w = &self.w;
        let [start, end, mid] = self.utc.map(iso);
        Output::Discarded(Box::new(Discarded {
            class: "WINDOW",
            window: self.window,
            time: mid,
            start,
            end,
            frames: w.frames.len() + w.dropped.len(),
            samples: self.samples.len(),
            reason,
            detail,
            flags: if w.partial { vec!["partial"] } else { vec![] },
        }))
    }

    fn publish(
        &self,
        s: fusion::fix::Fix,
        sigma_t: f64,
        screen: &TiltScreen,
        air_report: Option<(crate::fixout::AirReport, bool)>,
    ) -> Output {
        let (w, samples) = (&self.w, &self.samples);
        let settings = &self.ctx.settings;
        let [start, end, mid] = self.utc;
        let sig = Sigmas::of(&s.cov);
        let mut cov = [0.0; 9];
        for (i, c) in cov.iter_mut().enumerate() {
            *c = s.cov[(i / 3, i % 3)];
        }
        // Per-source counts and rejections.
        let mut rejected_by: BTreeMap<String, usize> = BTreeMap::new();
        let mut rej_per_source = vec![0usize; settings.sources.len()];
        for d in &w.dropped {
            *rejected_by.entry(d.reason.to_string()).or_default() += 1;
            if let Some(c) = rej_per_source.get_mut(d.source) {
                *c += 1;
            }
        }
        for r in &s.rejected {
            *rejected_by.entry("outlier".to_string()).or_default() += 1;
            if let Some(f) = w.frames.get(r.index) {
                if let Some(c) = rej_per_source.get_mut(f.source) {
                    *c += 1;
                }
            }
        }
        // An inclinometer's `rejected`: its samples the outlier gate left out.
        for (c, t) in rej_per_source.iter_mut().zip(&screen.per_source) {
            *c += t;
        }
        let mut sources = Vec::new();
        for (i, spec) in settings.sources.iter().enumerate() {
            let (role, count) = match spec.role {
                Role::Tracker => (
                    "tracker",
                    w.frames.iter().filter(|f| f.source == i).count()
                        + w.dropped.iter().filter(|d| d.source == i).count(),
                ),
                Role::Inclinometer => (
                    "inclinometer",
                    samples.iter().filter(|x| x.source == i).count(),
                ),
                // A time or meteo source's contribution is in `clock` and `refraction`.
                Role::Time | Role::Meteo => continue,
            };
            sources.push(SourceCount {
                name: spec.name.clone(),
                role,
                count,
                rejected: rej_per_source.get(i).copied().unwrap_or(0),
            });
        }
        let mw = Sigmas::of(&s.scatter.model_white);
        let ew = Sigmas::of(&s.scatter.empirical_white);
        let eop = mid.and_then(|u| self.reducer.earth().eop().at(u).ok());
        let mut flags = Vec::new();
        if w.partial {
            flags.push("partial");
        }
        if eop.is_some_and(|e| e.predicted) {
            flags.push("eop-predicted");
        }
        if self
            .days_left
            .is_some_and(|d| (d as f64) < settings.eop_warn_days)
        {
            flags.push("eop-expiring");
        }
        match s.consistency.and_then(|c| c.flag) {
            Some(Inconsistency::ScatterTooLarge) => flags.push("scatter-too-large"),
            Some(Inconsistency::ScatterTooSmall) => flags.push("scatter-too-small"),
            None => {}
        }
        if samples.iter().any(|x| x.degraded) {
            flags.push("tilt-degraded");
        }
        if settings.calibration.is_some() {
            flags.push("calibrated");
        }
        if air_report
            .as_ref()
            .is_some_and(|(_, configured)| *configured)
        {
            flags.push("air-configured");
        }
        let flat = |m: nalgebra::Matrix3<f64>| {
            let mut c = [0.0; 9];
            for (i, v) in c.iter_mut().enumerate() {
                *v = m[(i / 3, i % 3)];
            }
            c
        };
        let level = s
            .per_source
            .iter()
            .filter(|(src, _)| matches!(src, Source::Gravity | Source::Clock))
            .map(|(_, m)| *m)
            .sum::<nalgebra::Matrix3<f64>>();
        let basis = w
            .frames
            .get(w.frames.len() / 2)
            .map_or("device", |f| f.basis.name());
        let deg = f64::to_degrees;
        let gravity = s
            .per_source
            .iter()
            .filter(|(src, _)| matches!(src, Source::Gravity))
            .map(|(_, m)| *m)
            .sum::<nalgebra::Matrix3<f64>>();
        let astro = [deg(s.solution.lat), deg(s.solution.lon)];
        let var = [s.cov[(0, 0)], s.cov[(1, 1)]];
        let gravity_var = [gravity[(0, 0)], gravity[(1, 1)]];
        let geo = settings.site.as_ref().and_then(|site| {
            let sigma = site.model_sigma_arcsec(settings.errors.gravity_ug);
            let d = site.deflections.as_deref()?;
            Some(geodetic(
                d,
                sigma,
                astro,
                var,
                gravity_var,
                s.geodetic.as_ref(),
            ))
        });
        let reference = w
            .reference
            .or_else(|| settings.site.as_ref().and_then(|site| site.reference));
        let measured = reference.map(|r| measured(&r, astro, var, gravity_var));
        let fix = Fix {
            class: "FIX",
            // Numbered when handed back, in order (`Pipeline::complete`).
            seq: 0,
            time: iso(mid).unwrap_or_default(),
            lat: deg(s.solution.lat),
            lon: deg(s.solution.lon),
            azimuth: {
                let a = deg(s.solution.azimuth).rem_euclid(360.0);
                // rem_euclid can round up to exactly 360.0 for tiny negative inputs.
                if a >= 360.0 {
                    0.0
                } else {
                    a
                }
            },
            sigma_n_m: sig.north_m,
            sigma_e_m: sig.east_m,
            sigma_azimuth_arcsec: crate::solve::arcsec(sig.azimuth_rad),
            cov,
            frames: s.frames,
            rejected: s.rejected.len() + w.dropped.len(),
            lat_geodetic: geo.as_ref().map(|g| g.lat),
            lon_geodetic: geo.as_ref().map(|g| g.lon),
            geodetic_sigma_n_m: geo.as_ref().map(|g| g.sigma_m[0]),
            geodetic_sigma_e_m: geo.as_ref().map(|g| g.sigma_m[1]),
            samples: samples.len() - screen.rejected.len(),
            tilt_rejected: screen.rejected.len(),
            start: iso(start).unwrap_or_default(),
            end: iso(end).unwrap_or_default(),
            sources,
            rejected_by,
            tilt_deg: [deg(s.tilt.tilt.roll), deg(s.tilt.tilt.pitch)],
            scatter: Scatter {
                tracker_arcsec: [
                    crate::solve::arcsec(s.scatter.tracker_rad[0]),
                    crate::solve::arcsec(s.scatter.tracker_rad[1]),
                    crate::solve::arcsec(s.scatter.tracker_rad[2]),
                ],
                tilt_arcsec: [
                    crate::solve::arcsec(s.tilt.scatter[0]),
                    crate::solve::arcsec(s.tilt.scatter[1]),
                ],
                model_sigma_n_m: mw.north_m,
                model_sigma_e_m: mw.east_m,
                empirical_sigma_n_m: ew.north_m,
                empirical_sigma_e_m: ew.east_m,
                chi2: s.consistency.map(|c| c.chi2),
                dof: s.consistency.map(|c| c.dof),
                p_upper: s.consistency.map(|c| c.p_upper),
            },
            corrections: Corrections {
                annual_aberration_arcsec: s.applied.annual_arcsec,
                diurnal_aberration_arcsec: s.applied.diurnal_arcsec,
                refraction_arcsec: s.applied.refraction_arcsec,
                total_arcsec: s.applied.total_arcsec,
                refraction_model: settings.refraction.model.name(),
            },
            eop: EopInfo {
                age_days: eop.map_or(f64::NAN, |e| e.age_days),
                predicted: eop.is_some_and(|e| e.predicted),
            },
            clock: ClockInfo {
                sigma_s: sigma_t,
                basis,
                steps: self.clock_steps,
            },
            flags,
            cov_white: flat(s.scatter.model_white),
            cov_level: flat(level),
            calibration: settings.calibration.map(|c| crate::fixout::Calibration {
                tilt_offset_arcsec: c.tilt_offset_arcsec,
                sigma_arcsec: c.sigma_arcsec,
            }),
            deflection_model: geo.map(|g| g.model),
            deflection: measured,
            refraction: air_report.map(|(r, _)| r),
        };
        if let Some(field) = fix.non_finite() {
            // Never a NaN or ∞ where a number is promised (it would print as null): the
            // window is explained instead of published.
            return self.discard(
                "solve-failed",
                format!("the fix's {field} is not a finite number"),
            );
        }
        Output::Fix(Box::new(fix))
    }
}

/// ISO-8601 text of a UTC instant.
fn iso(u: Option<fusion::Utc>) -> Option<String> {
    u.map(crate::timefmt::iso_utc)
}
