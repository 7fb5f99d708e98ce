//! The starfixd runtime: source tasks → fusion task → publishers, with signals and systemd.
//!
//! ```text
//!  source task ─┐  bounded mpsc<Input>        ┌─► broadcast<Event> ─► TCP / Unix clients
//!  source task ─┼──────────────────────► fusion task ─► watch<latest FIX>  (each: bounded queue)
//!  source task ─┘   (try_send: live,       (owns the  ─► mpsc<Event> ─► stdout
//!                    send: recordings)      Core)     ─► mpsc<Event> ─► file log
//!                                                     ─► mpsc<Event> ─► MQTT (spool on disk)
//! ```
//!
//! The fusion task ([`fusion_task`]) owns the pipeline ([`Core`]) and all its state; it `select!`s over its
//! input channel, a one-second tick (rates, `STATUS`, the systemd watchdog) and shutdown.
//! Nothing it sends to can make it wait: broadcast never blocks, sinks are `try_send`.
//!
//! Shutdown (SIGTERM, SIGINT): sources stop, the fusion task drains what is queued, calls
//! [`Core::finish`] and publishes what that yields, then drops its senders; the file log
//! drains and syncs; the process exits 0 — well inside a second.

pub mod core;
pub mod demo;
pub mod fusion_task;

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use ::fusion::correct::Reducer;
use anyhow::Context;
use tokio::sync::{broadcast, mpsc, watch};

use self::core::{Core, Decoders};
use crate::health::{HealthBoard, SourceInfo, SourceState};
use crate::messages::{Event, CONTROL_CAPACITY};
use crate::publish::{self, filelog, stdout, Hub};
use crate::sources::{self, SourceCtx};
use crate::systemd::Notifier;
use pipeline::config::{Config, Input as SourceInput};
use pipeline::decoders::Transport;

/// Capacity of each local sink's queue (stdout, file log), in objects.
pub const SINK_CAPACITY: usize = 4096;
/// How long shutdown may take before the process exits anyway.
pub const SHUTDOWN_GRACE: Duration = Duration::from_millis(800);

/// What `starfixd` runs: the configuration plus what the binary adds.
#[derive(Debug, Clone)]
pub struct Options {
    /// Write FIX lines to stdout (also `[publish] stdout = true`).
    pub stdout: bool,
    /// Which objects stdout gets (the demo shows SESSION and WINDOW objects too).
    pub stdout_select: stdout::Select,
    /// File log fsync policy.
    pub fsync: filelog::Fsync,
    /// How often watchers get a `STATUS` object.
    pub status_interval: Duration,
    /// Drive every source from the simulated rig instead of its configured input (`--demo`).
    pub sim: Option<sources::sim::SimRig>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            stdout: false,
            stdout_select: stdout::Select::Fixes,
            fsync: filelog::Fsync::EveryFix,
            status_interval: Duration::from_secs(10),
            sim: None,
        }
    }
}

/// The `SourceInfo` of each configured source.
/// SOURCE `path` of a recording: its file, or the first of several and how many follow.
fn replay_path(paths: &[std::path::PathBuf]) -> String {
    match paths {
        [one] => one.display().to_string(),
        [first, rest @ ..] => format!("{} (+{} more)", first.display(), rest.len()),
        [] => String::new(),
    }
}

pub fn source_infos(cfg: &Config) -> Vec<SourceInfo> {
    cfg.sources
        .iter()
        .map(|s| {
            let (transport, path) = match &s.input {
                SourceInput::Serial(p) => ("serial", p.device.display().to_string()),
                SourceInput::Can { iface } => ("can", iface.clone()),
                SourceInput::Replay { paths, .. } => ("replay", replay_path(paths)),
            };
            SourceInfo {
                name: s.name.clone(),
                role: format!("{:?}", s.role).to_lowercase(),
                protocol: s.protocol.clone(),
                transport,
                path,
            }
        })
        .collect()
}

/// Runs the service until SIGTERM/SIGINT. `decoders` has one entry per `[[source]]`.
pub async fn run(
    cfg: Config,
    core: Core,
    decoders: Decoders,
    opts: Options,
    notifier: Notifier,
) -> anyhow::Result<()> {
    let (shutdown_tx, shutdown_rx) = watch::channel(false);
    let (hup_tx, hup_rx) = watch::channel(0u64);
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        .context("installing the SIGTERM handler")?;
    let mut hup = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::hangup())
        .context("installing the SIGHUP handler")?;

    let health = Arc::new(HealthBoard::new(source_infos(&cfg)));
    let (events_tx, _) = broadcast::channel::<Event>(publish::BROADCAST_CAPACITY);
    let (latest_tx, latest_rx) = watch::channel::<Option<Event>>(None);
    let (session_tx, session_rx) = watch::channel::<Option<Event>>(None);
    let (control_tx, control_rx) = mpsc::channel(CONTROL_CAPACITY);
    let hub = Hub {
        events: events_tx.clone(),
        latest_fix: latest_rx,
        latest_session: session_rx,
        control: control_tx,
        health: health.clone(),
        shutdown: shutdown_rx.clone(),
        limits: publish::Limits::from_config(cfg.publish.as_ref()),
    };

    // Publishers first, so a bad address fails before any device is touched.
    let publish_cfg = cfg.publish.clone();
    let mut sinks: Vec<mpsc::Sender<Event>> = Vec::new();
    let mut sink_tasks = Vec::new();
    if let Some(p) = &publish_cfg {
        if let Some(addr) = p.tcp {
            let l = publish::tcp::bind(&addr.to_string()).await?;
            tracing::info!("serving gpsd-style JSON on tcp {}", l.local_addr()?);
            tokio::spawn(publish::tcp::serve(l, hub.clone()));
        }
        if let Some(path) = &p.unix {
            let l = publish::unix::bind(path)?;
            tracing::info!("serving gpsd-style JSON on unix {}", path.display());
            tokio::spawn(publish::unix::serve(l, path.clone(), hub.clone()));
        }
        if let Some(path) = &p.file {
            let f = filelog::open(path).await?;
            let (tx, rx) = mpsc::channel(SINK_CAPACITY);
            sinks.push(tx);
            sink_tasks.push(tokio::spawn(filelog::run(
                f,
                path.clone(),
                rx,
                opts.fsync,
                hup_rx.clone(),
            )));
        }
        if let Some(m) = &p.mqtt {
            let spool = publish::mqtt::open_spool(m)?;
            tracing::info!(
                "publishing to mqtt {}:{} under {} ({} spooled)",
                m.host,
                m.port,
                m.topic_prefix,
                spool.queue_len()
            );
            let (tx, rx) = mpsc::channel(SINK_CAPACITY);
            sinks.push(tx);
            sink_tasks.push(tokio::spawn(publish::mqtt::run(
                m.clone(),
                spool,
                rx,
                health.clone(),
                opts.status_interval,
            )));
        }
    }
    if opts.stdout || publish_cfg.as_ref().is_some_and(|p| p.stdout) {
        let (tx, rx) = mpsc::channel(SINK_CAPACITY);
        sinks.push(tx);
        sink_tasks.push(tokio::spawn(stdout::run(rx, opts.stdout_select)));
    }

    // Sources. Recordings keep together in recorded time (one watermark).
    let replays: Vec<usize> = cfg
        .sources
        .iter()
        .enumerate()
        .filter(|(_, s)| matches!(s.input, SourceInput::Replay { .. }))
        .map(|(i, _)| i)
        .collect();
    let watermark = (replays.len() > 1).then(|| sources::replay::Watermark::new(replays.len()));
    let (input_tx, input_rx) = mpsc::channel(sources::INPUT_CAPACITY);
    let mut source_tasks = Vec::new();
    let mut sim_ctxs = Vec::new();
    for (i, (src, decoder)) in cfg.sources.iter().zip(decoders).enumerate() {
        let Some(h) = health.sources.get(i).cloned() else {
            break;
        };
        let ctx = SourceCtx {
            index: i,
            health: h,
            decoder,
            tx: input_tx.clone(),
            shutdown: shutdown_rx.clone(),
        };
        if opts.sim.is_some() {
            sim_ctxs.push(ctx);
            continue;
        }
        if let (Some(pps), SourceInput::Serial(_) | SourceInput::Can { .. }, Ok(decoder)) = (
            &src.time.pps,
            &src.input,
            pipeline::decoders::SourceDecoder::new(&src.protocol, &src.protocol_keys),
        ) {
            // The pulse of a live time source: its own blocking thread (PPS_FETCH waits).
            let pctx = SourceCtx {
                index: i,
                health: ctx.health.clone(),
                decoder,
                tx: input_tx.clone(),
                shutdown: shutdown_rx.clone(),
            };
            let path = pps.clone();
            source_tasks.push(tokio::task::spawn_blocking(move || {
                sources::pps::run(path, pctx)
            }));
        }
        let task = match &src.input {
            SourceInput::Serial(port) => tokio::spawn(sources::serial::run(port.clone(), ctx)),
            SourceInput::Can { iface } => {
                tokio::spawn(sources::can::run(iface.clone(), src.filters.clone(), ctx))
            }
            SourceInput::Replay {
                paths,
                format,
                pace,
            } => tokio::spawn(sources::replay::run(
                paths.clone(),
                *format,
                *pace,
                src.transport() == Transport::Can,
                watermark.as_ref().and_then(|m| {
                    let slot = replays.iter().position(|&r| r == i)?;
                    Some(sources::replay::Slot::new(m.clone(), slot))
                }),
                ctx,
            )),
        };
        source_tasks.push(task);
    }
    if let Some(rig) = opts.sim.clone() {
        source_tasks.push(tokio::spawn(sources::sim::run(rig, sim_ctxs)));
    }
    drop(input_tx);

    if let Some(eop) = &cfg.eop {
        health.eop.start(
            eop.file.display().to_string(),
            eop.warn_days,
            Some(core.eop_ends_mjd()),
        );
    }
    let (reload_tx, reload_rx) = mpsc::channel(1);
    let fusion = tokio::spawn(fusion_task::run(fusion_task::Wiring {
        core,
        inputs: input_rx,
        events: events_tx,
        latest: latest_tx,
        latest_session: session_tx,
        control: control_rx,
        sinks,
        health: health.clone(),
        shutdown: shutdown_rx.clone(),
        notifier: notifier.clone(),
        status_interval: opts.status_interval,
        reloads: reload_rx,
        solver: fusion_task::solver(),
        recordings_only: opts.sim.is_none() && replays.len() == cfg.sources.len(),
    }));

    // READY once every source has made its first attempt (open or down), at most 2 s.
    let ready_by = tokio::time::Instant::now() + Duration::from_secs(2);
    while tokio::time::Instant::now() < ready_by
        && health
            .sources
            .iter()
            .any(|s| s.state() == SourceState::Opening)
    {
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let open = health.active();
    let status = format!(
        "{open} of {} sources open; no fix yet",
        health.sources.len()
    );
    notifier.ready(&status);
    tracing::info!("ready: {status}");

    loop {
        tokio::select! {
            _ = term.recv() => { tracing::info!("SIGTERM: shutting down"); break }
            r = tokio::signal::ctrl_c() => {
                if r.is_ok() { tracing::info!("SIGINT: shutting down"); }
                break
            }
            _ = hup.recv() => {
                tracing::info!("SIGHUP: reopening log files, reloading the IERS files");
                hup_tx.send_modify(|g| *g += 1);
                reload_eop(&cfg, &health, &reload_tx).await;
            }
        }
    }
    notifier.stopping();
    let _ = shutdown_tx.send(true);
    let drain = async {
        for t in source_tasks {
            let _ = t.await;
        }
        let _ = fusion.await;
        for t in sink_tasks {
            let _ = t.await;
        }
    };
    if tokio::time::timeout(SHUTDOWN_GRACE, drain).await.is_err() {
        tracing::warn!("shutdown took longer than {SHUTDOWN_GRACE:?}; exiting anyway");
    }
    Ok(())
}

/// Re-reads `[eop]`'s files off the async threads (a parse of ~0.1 s) and hands a good table
/// to the fusion task, which installs it between windows. A file that does not parse is
/// refused: the table in use stays, STATUS `eop.error` and one journal line say why.
async fn reload_eop(cfg: &Config, health: &HealthBoard, to_fusion: &mpsc::Sender<Arc<Reducer>>) {
    let Some(eop) = cfg.eop.clone() else {
        return;
    };
    let refraction = cfg.refraction;
    let parsed = tokio::task::spawn_blocking(move || pipeline::eop::load(&eop, &refraction)).await;
    match parsed {
        Ok(Ok(r)) => {
            // The fusion task takes at most one waiting table; a newer one replaces it there.
            if to_fusion.send(Arc::new(r)).await.is_err() {
                tracing::warn!("IERS reload: the fusion task has stopped");
            }
        }
        Ok(Err(e)) => {
            tracing::warn!("IERS reload refused, the table in use is kept: {e}");
            health.eop.refused(e.to_string());
        }
        Err(e) => {
            tracing::error!("IERS reload failed: {e}");
            health.eop.refused(format!("reload failed: {e}"));
        }
    }
}

/// Resolves the file-log fsync policy; kept here so the binary and tests agree.
pub fn fsync_policy(cfg: &Config) -> filelog::Fsync {
    match cfg.publish.as_ref().map(|p| p.fsync) {
        Some(pipeline::config::Fsync::Never) => filelog::Fsync::Never,
        Some(pipeline::config::Fsync::Interval(s)) => {
            filelog::Fsync::Interval(std::time::Duration::from_secs_f64(s))
        }
        Some(pipeline::config::Fsync::Always) | None => filelog::Fsync::EveryFix,
    }
}

/// The path of the file log, if configured (for `--check-config` reports).
pub fn file_log(cfg: &Config) -> Option<PathBuf> {
    cfg.publish.as_ref().and_then(|p| p.file.clone())
}
