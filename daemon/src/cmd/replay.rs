//! `starfix replay`: plays recordings onto the wire, paced as they were recorded.
//!
//! - candump logs go onto SocketCAN interfaces, as can-utils' `canplayer` does: timing from
//!   the log, `--map LOG=DEV` interface mapping (`vcan0=can0`), `--loop N`, `--fast`.
//! - A serial recording goes into a new pty (`--pty`, the slave's path is printed on stdout)
//!   or a serial port (`--device`), paced by its receive stamps (stamped format), by the
//!   frames' own times (`--protocol sagitta|native|nmea` for a raw capture), or else at the
//!   baud rate.
//!
//! The schedule is built without I/O ([`can_schedule`], [`serial_schedule`]); only the
//! player sleeps and writes.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;
use protocols::{candump, native, nmea, sagitta, stamped, Decoder};

use pipeline::ConfigError;

/// Arguments of `starfix replay`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Recordings: candump -l logs (played onto CAN), or one raw or stamped serial capture.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// CAN interface mapping LOG=DEV, as canplayer (`vcan0=can0` sends what the log has on
    /// vcan0 to can0); repeatable. Unmapped interfaces are played to their own name.
    #[arg(long = "map", value_name = "LOG=DEV")]
    pub map: Vec<String>,
    /// Play the recordings N times; 0 loops forever.
    #[arg(long = "loop", value_name = "N", default_value_t = 1)]
    pub loops: u32,
    /// Ignore the timing: send everything as fast as the device takes it.
    #[arg(long)]
    pub fast: bool,
    /// Serial: create a pty pair, print the slave's path on stdout and play into it.
    #[arg(long, conflicts_with = "device")]
    pub pty: bool,
    /// Serial: play into this port.
    #[arg(long)]
    pub device: Option<PathBuf>,
    /// Serial: baud rate of `--device`, and the pace of a raw capture without `--protocol`.
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
    /// Serial, raw capture: pace by the time each frame carries (sagitta, native, nmea).
    #[arg(long)]
    pub protocol: Option<String>,
    /// Seconds to wait before the first unit (time for a reader to open the pty).
    #[arg(long, default_value_t = 0.0)]
    pub wait_s: f64,
    /// Print every unit sent on stderr.
    #[arg(short, long)]
    pub verbose: bool,
}

/// One CAN record to send at `time_us` (the log's time, POSIX µs) on `iface` (after mapping).
#[derive(Debug, Clone, PartialEq)]
pub struct CanUnit {
    /// Log time, µs.
    pub time_us: i64,
    /// Interface to send on.
    pub iface: String,
    /// The frame.
    pub frame: candump::CanFrame,
}

/// Parses `LOG=DEV` mappings.
pub fn parse_map(map: &[String]) -> Result<Vec<(String, String)>, ConfigError> {
    map.iter()
        .map(|m| match m.split_once('=') {
            Some((a, b)) if !a.is_empty() && !b.is_empty() => Ok((a.into(), b.into())),
            _ => Err(ConfigError {
                file: "--map".into(),
                key: m.clone(),
                reason: "expected LOG=DEV, e.g. vcan0=can0".into(),
            }),
        })
        .collect()
}

/// The records of candump logs, merged in time order, interfaces mapped. Lines that are not
/// records (comments, blank) are skipped, as canplayer skips lines not starting with `(`;
/// a malformed record is an error naming the file and line.
pub fn can_schedule(
    logs: &[(String, String)],
    map: &[(String, String)],
) -> anyhow::Result<Vec<CanUnit>> {
    let mut out = Vec::new();
    for (name, text) in logs {
        for (n, line) in text.lines().enumerate() {
            if !line.trim_start().starts_with('(') {
                continue;
            }
            let r = candump::parse_line(line)
                .map_err(|e| anyhow::anyhow!("{name} line {}: {e:?}", n + 1))?;
            let iface = r.iface.as_str();
            let iface = map
                .iter()
                .find(|(a, _)| a == iface)
                .map_or(iface, |(_, b)| b.as_str())
                .to_string();
            out.push(CanUnit {
                time_us: r.time.device_time().micros,
                iface,
                frame: r.frame,
            });
        }
    }
    // Stable: records with equal times keep their order within a log.
    out.sort_by_key(|u| u.time_us);
    Ok(out)
}

/// How a raw serial capture is paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SerialPace {
    /// By the time each frame of this protocol carries.
    Frames(FrameTimes),
    /// At the baud rate (10 bits per byte), in chunks of 64 bytes.
    Baud(u32),
}

/// Protocols whose frames carry their own time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameTimes {
    /// Sagitta solution telemetry.
    Sagitta,
    /// The native frame.
    Native,
    /// NMEA ZDA/RMC.
    Nmea,
}

impl FrameTimes {
    /// From a protocol key.
    pub fn parse(key: &str) -> Option<FrameTimes> {
        Some(match key {
            "sagitta" => FrameTimes::Sagitta,
            "native" => FrameTimes::Native,
            "nmea" => FrameTimes::Nmea,
            _ => return None,
        })
    }
}

/// `(time µs, bytes)` units of a serial recording: a stamped recording by its stamps, a raw
/// capture as `pace` says. Bytes before a frame travel with it (garbage included).
pub fn serial_schedule(bytes: &[u8], pace: SerialPace) -> Vec<(i64, Vec<u8>)> {
    if bytes.starts_with(stamped::HEADER.as_bytes()) {
        let mut d = stamped::StampedDecoder::new();
        let mut out: Vec<(i64, Vec<u8>)> = d
            .feed(bytes)
            .into_iter()
            .map(|c| (c.time_us, c.bytes))
            .collect();
        out.extend(d.feed(b"\n").into_iter().map(|c| (c.time_us, c.bytes)));
        return out;
    }
    match pace {
        SerialPace::Baud(baud) => {
            let per_byte_us = 10e6 / f64::from(baud.max(1));
            bytes
                .chunks(64)
                .enumerate()
                .map(|(i, c)| ((i as f64 * 64.0 * per_byte_us) as i64, c.to_vec()))
                .collect()
        }
        SerialPace::Frames(p) => {
            let mut out = Vec::new();
            let mut start = 0;
            let mut last_t: Option<i64> = None;
            let mut sag = sagitta::SagittaDecoder::new();
            let mut nat = native::NativeDecoder::new();
            let mut nm = nmea::NmeaDecoder::new();
            for i in 0..bytes.len() {
                let b = &bytes[i..=i];
                let t: Option<i64> = match p {
                    FrameTimes::Sagitta => sag.feed(b).last().map(|s| s.time_us as i64),
                    FrameTimes::Native => nat.feed(b).last().map(|s| s.time.micros),
                    FrameTimes::Nmea => nm
                        .feed(b)
                        .last()
                        .and_then(|s| s.time().and_then(|t| mark_us(&t.mark))),
                };
                if let Some(t) = t {
                    // A frame whose time goes back is sent with the previous one.
                    let t = last_t.map_or(t, |l| t.max(l));
                    out.push((t, bytes[start..=i].to_vec()));
                    start = i + 1;
                    last_t = Some(t);
                }
            }
            // Bytes after the last frame (its line end, a cut frame) go with it.
            if start < bytes.len() {
                match out.last_mut() {
                    Some((_, b)) => b.extend_from_slice(&bytes[start..]),
                    None => out.push((0, bytes[start..].to_vec())),
                }
            }
            out
        }
    }
}

fn mark_us(m: &protocols::TimeMark) -> Option<i64> {
    pipeline::timefmt::mark_posix_micros(m)
}

/// Sleeps until `t_us` of the recording is due: `start` is the wall instant of `t0_us`.
fn pace_to(start: Instant, t0_us: i64, t_us: i64) {
    let due = start + Duration::from_micros(u64::try_from(t_us - t0_us).unwrap_or(0));
    let now = Instant::now();
    if due > now {
        std::thread::sleep(due - now);
    }
}

/// Runs `starfix replay`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let mut logs = Vec::new();
    let mut serial = Vec::new();
    for f in &args.files {
        let data = std::fs::read(f).with_context(|| format!("cannot read {}", f.display()))?;
        if is_candump(&data) {
            logs.push((
                f.display().to_string(),
                String::from_utf8_lossy(&data).into_owned(),
            ));
        } else {
            serial.push((f.clone(), data));
        }
    }
    if !args.wait_s.is_finite() || args.wait_s < 0.0 {
        return Err(ConfigError {
            file: "--wait-s".into(),
            key: "wait_s".into(),
            reason: "must be ≥ 0".into(),
        }
        .into());
    }
    match (logs.is_empty(), serial.len()) {
        (false, 0) => play_can(&args, &logs),
        (true, 1) => play_serial(&args, &serial[0].0, &serial[0].1),
        (true, _) => anyhow::bail!("give one serial recording per replay (one pty or port each)"),
        (false, _) => anyhow::bail!("give either candump logs or one serial recording, not both"),
    }
}

/// Whether a file is a candump log: its first line that is not a comment or blank is a record.
pub fn is_candump(data: &[u8]) -> bool {
    let text = String::from_utf8_lossy(&data[..data.len().min(4096)]);
    text.lines()
        .map(str::trim)
        .find(|l| !l.is_empty() && !l.starts_with('#'))
        .is_some_and(|l| candump::parse_line(l).is_ok())
}

fn play_can(args: &Args, logs: &[(String, String)]) -> anyhow::Result<ExitCode> {
    let map = parse_map(&args.map)?;
    let units = can_schedule(logs, &map)?;
    let Some(first) = units.first() else {
        anyhow::bail!("the logs hold no CAN records");
    };
    let t0 = first.time_us;
    let mut ifaces: Vec<String> = units.iter().map(|u| u.iface.clone()).collect();
    ifaces.sort();
    ifaces.dedup();
    let sockets = open_can(&ifaces)?;
    std::thread::sleep(Duration::from_secs_f64(args.wait_s));
    let mut sent = 0u64;
    let mut k = 0u32;
    while args.loops == 0 || k < args.loops {
        let start = Instant::now();
        for u in &units {
            if !args.fast {
                pace_to(start, t0, u.time_us);
            }
            let i = ifaces.binary_search(&u.iface).unwrap_or(0);
            if let Some(s) = sockets.get(i) {
                send_can(s, &u.frame)
                    .with_context(|| format!("cannot send on {} ({:?})", u.iface, u.frame))?;
            }
            sent += 1;
            if args.verbose {
                eprintln!("{} {} {:?}", u.time_us, u.iface, u.frame);
            }
        }
        k += 1;
    }
    eprintln!(
        "starfix replay: sent {sent} CAN frames on {}",
        ifaces.join(", ")
    );
    Ok(ExitCode::SUCCESS)
}

fn open_can(ifaces: &[String]) -> anyhow::Result<Vec<socketcan::CanSocket>> {
    use socketcan::Socket;
    ifaces
        .iter()
        .map(|i| {
            socketcan::CanSocket::open(i).map_err(|e| {
                // /proc/net/can appears when the kernel has the can module (AF_CAN).
                let no_af_can =
                    e.raw_os_error() == Some(97) || !Path::new("/proc/net/can").exists();
                let hint = if no_af_can {
                    " — this kernel has no SocketCAN (AF_CAN): load the can, can_raw and vcan \
                     modules (`modprobe vcan; ip link add dev vcan0 type vcan; ip link set up \
                     vcan0`); tests/vcan/run.sh does this in a VM"
                } else {
                    " — does the interface exist and is it up? (`ip link show`)"
                };
                anyhow::anyhow!("cannot open CAN interface {i}: {e}{hint}")
            })
        })
        .collect()
}

fn send_can(s: &socketcan::CanSocket, f: &candump::CanFrame) -> anyhow::Result<()> {
    use embedded_can::Frame as _;
    use socketcan::Socket;
    let frame: socketcan::CanFrame = match f {
        candump::CanFrame::Data { id, data } => socketcan::CanFrame::new(*id, data.as_slice())
            .ok_or_else(|| anyhow::anyhow!("not a classic CAN frame"))?,
        candump::CanFrame::Remote { id, len } => {
            socketcan::CanFrame::new_remote(*id, usize::from(*len))
                .ok_or_else(|| anyhow::anyhow!("bad remote frame"))?
        }
        candump::CanFrame::Error(e) => socketcan::CanFrame::Error(
            socketcan::CanErrorFrame::new_error(e.class, e.data.as_slice())
                .map_err(|e| anyhow::anyhow!("error frame: {e}"))?,
        ),
        candump::CanFrame::Fd { .. } => anyhow::bail!("CAN FD frames are not replayed"),
    };
    s.write_frame_insist(&frame)?;
    Ok(())
}

fn play_serial(args: &Args, path: &Path, data: &[u8]) -> anyhow::Result<ExitCode> {
    let pace = match &args.protocol {
        Some(p) => SerialPace::Frames(FrameTimes::parse(p).ok_or_else(|| ConfigError {
            file: "--protocol".into(),
            key: p.clone(),
            reason: "pacing by frame times knows sagitta, native and nmea".into(),
        })?),
        None => SerialPace::Baud(args.baud),
    };
    let units = serial_schedule(data, pace);
    let Some(&(t0, _)) = units.first() else {
        anyhow::bail!("{} holds no bytes", path.display());
    };
    // The slave end stays open while playing so that the pty keeps its raw settings.
    let (mut port, _slave): (Box<dyn Write>, Option<serialport::TTYPort>) = if args.pty {
        let (master, slave) = serialport::TTYPort::pair().context("cannot create a pty pair")?;
        let name = serialport::SerialPort::name(&slave).unwrap_or_default();
        let mut out = std::io::stdout();
        writeln!(out, "{name}")?;
        out.flush()?;
        (Box::new(master), Some(slave))
    } else if let Some(dev) = &args.device {
        let p = serialport::new(dev.display().to_string(), args.baud)
            .timeout(Duration::from_secs(5))
            .open_native()
            .with_context(|| format!("cannot open {}", dev.display()))?;
        (Box::new(p), None)
    } else {
        return Err(ConfigError {
            file: "command line".into(),
            key: "--pty / --device".into(),
            reason: "a serial recording needs --pty or --device PATH".into(),
        }
        .into());
    };
    std::thread::sleep(Duration::from_secs_f64(args.wait_s));
    let mut bytes = 0usize;
    let mut k = 0u32;
    while args.loops == 0 || k < args.loops {
        let start = Instant::now();
        for (t, b) in &units {
            if !args.fast {
                pace_to(start, t0, *t);
            }
            port.write_all(b)
                .context("cannot write to the serial output")?;
            bytes += b.len();
            if args.verbose {
                eprintln!("{t} {} bytes", b.len());
            }
        }
        port.flush()?;
        k += 1;
    }
    eprintln!(
        "starfix replay: wrote {bytes} bytes from {}",
        path.display()
    );
    // Give the reader a moment to drain the pty before the master closes.
    if args.pty {
        std::thread::sleep(Duration::from_millis(200));
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn candump_logs_merge_in_time_order_and_map_interfaces() {
        // can-utils log lines (protocol-facts worked frames).
        let a = "# header\n(1718459130.000000) vcan0 0CF029E2#00C07D00A07C1100\n\
                 (1718459130.200000) vcan0 0CF029E2#00C07D00A07C1100\n";
        let b = "(1718459130.100000) can1 100#002E93021239\n";
        let u = can_schedule(
            &[("a".into(), a.into()), ("b".into(), b.into())],
            &parse_map(&["vcan0=can0".into()]).unwrap(),
        )
        .unwrap();
        let got: Vec<(i64, &str)> = u.iter().map(|u| (u.time_us, u.iface.as_str())).collect();
        assert_eq!(
            got,
            vec![
                (1_718_459_130_000_000, "can0"),
                (1_718_459_130_100_000, "can1"),
                (1_718_459_130_200_000, "can0")
            ]
        );
        assert!(parse_map(&["vcan0".into()]).is_err());
        assert!(is_candump(a.as_bytes()));
        assert!(!is_candump(b"\xC0\x21\x84"));
    }

    #[test]
    fn nmea_capture_is_paced_by_its_sentences() {
        // Two ZDA sentences one second apart (checksums computed by hand: XOR of the body).
        let s1 = "GPZDA,120000.00,15,06,2024,00,00";
        let s2 = "GPZDA,120001.00,15,06,2024,00,00";
        let x = |s: &str| s.bytes().fold(0u8, |a, b| a ^ b);
        let cap = format!("junk${s1}*{:02X}\r\n${s2}*{:02X}\r\n", x(s1), x(s2));
        let u = serial_schedule(cap.as_bytes(), SerialPace::Frames(FrameTimes::Nmea));
        assert_eq!(u.len(), 2, "{u:?}");
        assert_eq!(u[1].0 - u[0].0, 1_000_000);
        assert!(u[0].1.starts_with(b"junk$GPZDA"));
        // At 9600 baud 960 bytes/s: chunk k of 64 bytes starts at k·64/960 s.
        let raw = vec![0u8; 200];
        let b = serial_schedule(&raw, SerialPace::Baud(9600));
        assert_eq!(b.len(), 4);
        assert_eq!(b[1].0, 66_666);
    }
}
