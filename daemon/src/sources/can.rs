//! SocketCAN sources (socketcan with its tokio feature).
//!
//! The socket gets the configured id/mask filters, accepts every error frame
//! (`CAN_ERR_MASK`), and asks for kernel receive time stamps (`SO_TIMESTAMPNS`); where the
//! kernel will not give them, the host time at read is used and `SOURCE.timestamps` says
//! `host`. Error frames are counted by class (bus-off, controller, protocol, …) in
//! `SOURCE.can_errors` and logged. When the interface goes away, or the kernel has no CAN
//! support at all (`EAFNOSUPPORT`), the source reports `down` and retries with backoff.

use std::time::SystemTime;

use socketcan::{CanFilter, CanFrame, EmbeddedFrame, ErrorCause, SocketOptions};

use super::{Backoff, SourceCtx};
use crate::clock::posix_us;
use crate::health::{CanErrors, SourceState};
use pipeline::config::CanFilter as FilterConfig;

type Socket = socketcan::tokio::CanSocket;

fn open(iface: &str, filters: &[FilterConfig]) -> std::io::Result<(Socket, bool)> {
    let sock = Socket::open(iface)?;
    if !filters.is_empty() {
        let f: Vec<CanFilter> = filters
            .iter()
            .map(|f| CanFilter::new(f.id, f.mask))
            .collect();
        sock.set_filters(&f)?;
    }
    sock.set_error_filter_accept_all()?;
    let kernel_ts = sock.set_recv_timestamp(true).is_ok();
    Ok((sock, kernel_ts))
}

/// Runs a CAN source until shutdown.
pub async fn run(iface: String, filters: Vec<FilterConfig>, mut ctx: SourceCtx) {
    let mut backoff = Backoff::new();
    loop {
        if ctx.stopping() {
            return;
        }
        match open(&iface, &filters) {
            Ok((sock, kernel_ts)) => {
                ctx.health
                    .set_timestamps(if kernel_ts { "kernel" } else { "host" });
                ctx.set_state(SourceState::Open, None);
                backoff.reset();
                match read_loop(&sock, kernel_ts, &mut ctx).await {
                    None => return,
                    Some(reason) => ctx.set_state(SourceState::Down, Some(reason)),
                }
            }
            Err(e) => {
                let hint = if e.raw_os_error() == Some(97) {
                    " (this kernel has no SocketCAN support: modprobe can-raw)"
                } else {
                    ""
                };
                ctx.set_state(
                    SourceState::Down,
                    Some(format!("cannot open CAN interface {iface}: {e}{hint}")),
                );
            }
        }
        if !ctx.sleep(backoff.delay()).await {
            return;
        }
    }
}

async fn read_loop(sock: &Socket, kernel_ts: bool, ctx: &mut SourceCtx) -> Option<String> {
    loop {
        let r = tokio::select! {
            r = read(sock, kernel_ts) => r,
            _ = ctx.shutdown.changed() => return None,
        };
        let (frame, t) = match r {
            Ok(v) => v,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Some(format!("read failed: {e}")),
        };
        match frame {
            CanFrame::Data(f) => {
                let obs = ctx.decoder.handle_can(f.id(), f.data());
                let n = usize::from(obs.is_some());
                ctx.health
                    .record_read(f.data().len(), n, t, &ctx.decoder.stats());
                ctx.deliver_live(obs.into_iter().collect(), posix_us(t));
            }
            CanFrame::Remote(_) => {}
            CanFrame::Error(f) => {
                let err = f.into_error();
                let mut bus_off = false;
                ctx.health.record_can_error(|c: &mut CanErrors| {
                    for cause in err.causes() {
                        match cause {
                            ErrorCause::BusOff => {
                                c.bus_off += 1;
                                bus_off = true;
                            }
                            ErrorCause::Controller(_) => c.controller += 1,
                            ErrorCause::Protocol { .. } => c.protocol += 1,
                            ErrorCause::Restarted => c.restarted += 1,
                            _ => c.other += 1,
                        }
                    }
                });
                if bus_off {
                    tracing::error!(source = %ctx.name(), "CAN bus-off: {err:?}");
                } else {
                    tracing::warn!(source = %ctx.name(), "CAN error frame: {err:?}");
                }
            }
        }
    }
}

async fn read(sock: &Socket, kernel_ts: bool) -> std::io::Result<(CanFrame, SystemTime)> {
    if kernel_ts {
        sock.read_frame_with_timestamp().await
    } else {
        Ok((sock.read_frame().await?, SystemTime::now()))
    }
}
