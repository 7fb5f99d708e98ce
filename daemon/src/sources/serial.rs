//! Serial sources (tokio-serial): open, read, decode; reopen with backoff on unplug.
//!
//! Name ports by `/dev/serial/by-id/…` (a udev symlink): after an unplug the adapter may
//! come back as another `ttyUSBn`, and the symlink follows it; the path is reopened each time.

use std::time::SystemTime;

use tokio::io::AsyncReadExt;
use tokio_serial::{SerialPortBuilderExt, SerialStream};

use super::{Backoff, SourceCtx};
use crate::clock::posix_us;
use crate::health::SourceState;
use pipeline::config::{FlowControl, Parity, SerialPort};

fn open(port: &SerialPort) -> Result<SerialStream, tokio_serial::Error> {
    let parity = match port.parity {
        Parity::None => tokio_serial::Parity::None,
        Parity::Even => tokio_serial::Parity::Even,
        Parity::Odd => tokio_serial::Parity::Odd,
    };
    let flow = match port.flow_control {
        FlowControl::None => tokio_serial::FlowControl::None,
        FlowControl::Software => tokio_serial::FlowControl::Software,
        FlowControl::Hardware => tokio_serial::FlowControl::Hardware,
    };
    let data_bits = match port.data_bits {
        5 => tokio_serial::DataBits::Five,
        6 => tokio_serial::DataBits::Six,
        7 => tokio_serial::DataBits::Seven,
        _ => tokio_serial::DataBits::Eight,
    };
    let stop_bits = match port.stop_bits {
        2 => tokio_serial::StopBits::Two,
        _ => tokio_serial::StopBits::One,
    };
    tokio_serial::new(port.device.to_string_lossy(), port.baud)
        .parity(parity)
        .flow_control(flow)
        .data_bits(data_bits)
        .stop_bits(stop_bits)
        .open_native_async()
}

/// Runs a serial source until shutdown.
pub async fn run(port: SerialPort, mut ctx: SourceCtx) {
    let mut backoff = Backoff::new();
    let mut buf = vec![0u8; 4096];
    loop {
        if ctx.stopping() {
            return;
        }
        match open(&port) {
            Ok(mut stream) => {
                ctx.set_state(SourceState::Open, None);
                backoff.reset();
                let why = read_loop(&mut stream, &mut buf, &mut ctx).await;
                match why {
                    None => return, // shutdown
                    Some(reason) => ctx.set_state(SourceState::Down, Some(reason)),
                }
            }
            Err(e) => ctx.set_state(
                SourceState::Down,
                Some(format!("cannot open {}: {e}", port.device.display())),
            ),
        }
        if !ctx.sleep(backoff.delay()).await {
            return;
        }
    }
}

/// Reads until the port fails (`Some(reason)`) or the service stops (`None`).
async fn read_loop(
    stream: &mut SerialStream,
    buf: &mut [u8],
    ctx: &mut SourceCtx,
) -> Option<String> {
    loop {
        let r = tokio::select! {
            r = stream.read(buf) => r,
            _ = ctx.shutdown.changed() => return None,
        };
        let now = SystemTime::now();
        match r {
            Ok(0) => return Some("end of file (device closed)".into()),
            Ok(n) => {
                let bytes = buf.get(..n).unwrap_or_default();
                let obs = ctx.decoder.feed(bytes);
                ctx.health
                    .record_read(n, obs.len(), now, &ctx.decoder.stats());
                ctx.deliver_live(obs, posix_us(now));
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Some(format!("read failed: {e}")),
        }
    }
}
