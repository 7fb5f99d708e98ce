//! The fusion task's [`Core`]: the sans-I/O pipeline ([`pipeline::Pipeline`]) and the session
//! its fixes make; observations in, [`Output`]s polled.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use protocols::Observation;
use serde_json::{json, Value};

use crate::messages::Control;
use pipeline::decoders::SourceDecoder;
use pipeline::fixout;
use pipeline::session::{SessionSettings, SessionState, WindowRecord};
use pipeline::Pipeline;

/// What the pipeline yields.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// A FIX object and a one-line summary for `systemctl status`.
    Fix {
        /// The FIX object as one JSON line (docs/interface.md fields first, in the pipeline's order).
        line: String,
        /// e.g. `fix 12: 52.1234567 N 13.1234567 E az 123.4567°`.
        summary: String,
    },
    /// Any other object as one JSON line (`WINDOW` for a discarded window, …).
    Other(String),
}

/// The shared sans-I/O pipeline, driven by the service, and the session its fixes make.
pub struct Core {
    pipeline: Pipeline,
    session: SessionState,
    /// Where the open session is kept across a restart (rewritten after every window).
    state_file: Option<PathBuf>,
    queued: VecDeque<Output>,
}

impl std::fmt::Debug for Core {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Core").finish_non_exhaustive()
    }
}

impl Core {
    /// Wraps a pipeline built from the configuration, with a fresh session.
    pub fn new(pipeline: Pipeline, session: SessionState) -> Self {
        Core {
            pipeline,
            session,
            state_file: None,
            queued: VecDeque::new(),
        }
    }

    /// Keeps the session in `path` and continues the one it holds (a restart mid-session).
    /// A missing file is a fresh start; unreadable lines are skipped and logged.
    pub fn with_state_file(mut self, path: PathBuf) -> Self {
        match std::fs::read_to_string(&path) {
            Ok(text) => {
                let (windows, skipped) = self.session.restore(&text);
                tracing::info!(
                    "session continued from {}: {windows} windows ({skipped} lines skipped)",
                    path.display()
                );
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => tracing::warn!("session state {} not read: {e}", path.display()),
        }
        self.state_file = Some(path);
        self
    }

    /// Rewrites the state file (a temporary beside it, then renamed: never half written).
    fn save(&self) {
        let Some(path) = &self.state_file else {
            return;
        };
        let tmp = path.with_extension("ndjson.tmp");
        let r = std::fs::write(&tmp, self.session.to_state_text())
            .and_then(|()| std::fs::rename(&tmp, path));
        if let Err(e) = r {
            tracing::warn!("session state {} not written: {e}", path.display());
        }
    }
}

/// The session state file: `[session] state_file`, else `session.ndjson` in systemd's
/// `$STATE_DIRECTORY` (StateDirectory=starfix), else none.
pub fn state_file(
    cfg: &pipeline::config::Config,
    state_directory: Option<&Path>,
) -> Option<PathBuf> {
    cfg.session
        .state_file
        .clone()
        .or_else(|| state_directory.map(|d| d.join("session.ndjson")))
}

/// `systemctl status` line of a fix.
fn summary(f: &fixout::Fix) -> String {
    // Rounded first, so 359.999999° reads 0.00000, not 360.00000.
    let az = ((f.azimuth * 1e5).round() / 1e5).rem_euclid(360.0);
    format!(
        "fix {} at {}: lat {:.7} lon {:.7} az {:.5} (σ {:.1} m N, {:.1} m E, {:.1}\" az)",
        f.seq, f.time, f.lat, f.lon, az, f.sigma_n_m, f.sigma_e_m, f.sigma_azimuth_arcsec
    )
}

impl Core {
    /// One observation from source `source` received at `received_us` (POSIX µs; `None`
    /// when the input records no receive time, a raw serial capture).
    pub fn handle_observation(
        &mut self,
        source: usize,
        received_us: Option<i64>,
        obs: Observation,
    ) {
        self.pipeline.handle_observation(source, received_us, obs);
    }

    /// A PPS edge of time source `source` at host time `host_us` (POSIX µs).
    pub fn handle_pps(&mut self, source: usize, host_us: i64) {
        self.pipeline.handle_pps(source, host_us);
    }

    /// The next output, if any; call until `None` after every input.
    pub fn poll_output(&mut self) -> Option<Output> {
        if let Some(o) = self.queued.pop_front() {
            return Some(o);
        }
        let out = self.pipeline.poll_output()?;
        let line = out.to_json();
        Some(match &out {
            fixout::Output::Fix(f) => {
                // After every window, the session it joins (the same publish path as FIX).
                if let Some(s) = self.session.handle_fix(WindowRecord::from_fix(f)) {
                    self.queued.push_back(Output::Other(s.to_json()));
                }
                self.save();
                Output::Fix {
                    line,
                    summary: summary(f),
                }
            }
            fixout::Output::Discarded(_) => Output::Other(line),
        })
    }

    /// A request from a client (`?SESSION={"reset":true};`); outputs follow from
    /// [`Core::poll_output`].
    pub fn handle_control(&mut self, c: Control) {
        match c {
            Control::ResetSession => {
                self.session.reset();
                self.save();
                tracing::info!("session reset: a new station");
            }
        }
    }

    /// No more input: close the open window (outputs follow from [`Core::poll_output`]).
    pub fn finish(&mut self) {
        self.pipeline.finish();
    }

    /// Installs a reloaded IERS table for the windows that open from now on.
    pub fn replace_reducer(&mut self, reducer: std::sync::Arc<fusion::correct::Reducer>) {
        self.pipeline.replace_reducer(reducer);
    }

    /// The last day the table in use covers (MJD).
    pub fn eop_ends_mjd(&self) -> i64 {
        pipeline::eop::ends_mjd(self.pipeline.reducer().earth().eop())
    }

    /// Days left in the table at the latest frame, and that frame's UTC day (MJD).
    pub fn eop_days_left(&self) -> Option<(i64, i64)> {
        let days = self.pipeline.eop_days_left()?;
        // The day counted from: the table's last day less the days left.
        Some((days, self.eop_ends_mjd() - days))
    }

    /// The next closed window to solve off the fusion task's thread, if any.
    pub fn take_job(&mut self) -> Option<pipeline::WindowJob> {
        self.pipeline.take_job()
    }

    /// A solved window back, in the order the jobs were taken.
    pub fn complete(&mut self, done: pipeline::WindowDone) {
        self.pipeline.complete(done);
    }

    /// The clock state for a `SOURCE` object (one clock model serves every source).
    pub fn clock_state(&self) -> Value {
        let clock = self.pipeline.clock();
        let (marks, rejected) = clock.mark_counts();
        json!({
            "host_measured": clock.measured(),
            "time_marks": marks,
            "time_marks_rejected": rejected,
            "clock_steps": clock.steps(),
        })
    }
}

/// One decoder per `[[source]]`.
pub type Decoders = Vec<SourceDecoder>;

/// Everything `starfixd --config` needs from a configuration: it is checked for the
/// service, every source's decoder is built (protocol keys validated) and the EOP file read.
/// Errors are configuration errors (exit 78) naming file and key, or I/O errors reading EOP.
pub fn build(cfg: &pipeline::config::Config) -> anyhow::Result<(Core, Decoders)> {
    cfg.for_service()?;
    let file = cfg.file.display().to_string();
    let mut decoders = Decoders::new();
    for (i, s) in cfg.sources.iter().enumerate() {
        let d = SourceDecoder::new(&s.protocol, &s.protocol_keys)
            .map_err(|e| e.into_config_error(&file, &format!("source[{i}]")))?;
        decoders.push(d);
    }
    let reducer = pipeline::eop::reducer_from_config(cfg)?;
    let pipeline = Pipeline::new(reducer, pipeline::Settings::from_config(cfg));
    let mut core = Core::new(
        pipeline,
        SessionState::new(SessionSettings::from_config(cfg)),
    );
    let state_dir = std::env::var_os("STATE_DIRECTORY").map(PathBuf::from);
    if let Some(p) = state_file(cfg, state_dir.as_deref()) {
        core = core.with_state_file(p);
    }
    Ok((core, decoders))
}
