//! The pipeline ([`pipeline::Pipeline`]) as the fusion task's [`Core`].

use protocols::Observation;
use serde_json::{json, Value};

use super::fusion::{Core, Output};
use pipeline::fixout;
use pipeline::Pipeline;

/// The shared sans-I/O pipeline, driven by the service.
pub struct PipelineCore {
    pipeline: Pipeline,
}

impl std::fmt::Debug for PipelineCore {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PipelineCore").finish_non_exhaustive()
    }
}

impl PipelineCore {
    /// Wraps a pipeline built from the configuration.
    pub fn new(pipeline: Pipeline) -> Self {
        PipelineCore { pipeline }
    }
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

impl Core for PipelineCore {
    fn handle_observation(&mut self, source: usize, received_us: Option<i64>, obs: Observation) {
        self.pipeline.handle_observation(source, received_us, obs);
    }

    fn poll_output(&mut self) -> Option<Output> {
        let out = self.pipeline.poll_output()?;
        let line = out.to_json();
        Some(match &out {
            fixout::Output::Fix(f) => Output::Fix {
                line,
                summary: summary(f),
            },
            fixout::Output::Discarded(_) => Output::Other(line),
        })
    }

    fn finish(&mut self) {
        self.pipeline.finish();
    }

    fn take_job(&mut self) -> Option<pipeline::WindowJob> {
        self.pipeline.take_job()
    }

    fn complete(&mut self, done: pipeline::WindowDone) {
        self.pipeline.complete(done);
    }

    fn clock_state(&self, _source: usize) -> Option<Value> {
        let clock = self.pipeline.clock();
        let (marks, rejected) = clock.mark_counts();
        Some(json!({
            "host_measured": clock.measured(),
            "time_marks": marks,
            "time_marks_rejected": rejected,
            "clock_steps": clock.steps(),
        }))
    }
}

/// One decoder per `[[source]]`.
pub type Decoders = Vec<Box<dyn crate::sources::Decode>>;

/// Everything `starfixd --config` needs from a configuration: it is checked for the
/// service, every source's decoder is built (protocol keys validated) and the EOP file read.
/// Errors are configuration errors (exit 78) naming file and key, or I/O errors reading EOP.
pub fn build(cfg: &pipeline::config::Config) -> anyhow::Result<(Box<dyn Core>, Decoders)> {
    cfg.for_service()?;
    let file = cfg.file.display().to_string();
    let mut decoders: Vec<Box<dyn crate::sources::Decode>> = Vec::new();
    for (i, s) in cfg.sources.iter().enumerate() {
        let d = pipeline::decoders::SourceDecoder::new(&s.protocol, &s.protocol_keys)
            .map_err(|e| e.into_config_error(&file, &format!("source[{i}]")))?;
        decoders.push(Box::new(d));
    }
    let reducer = pipeline::eop::reducer_from_config(cfg)?;
    let pipeline = Pipeline::new(reducer, pipeline::Settings::from_config(cfg));
    Ok((Box::new(PipelineCore::new(pipeline)), decoders))
}
