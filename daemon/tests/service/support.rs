//! Shared by every test that runs starfixd (the `service`, `service_soak` and `mqtt_broker`
//! binaries): a simulated rig whose sensors are written in real time into pseudo-terminals,
//! a starfixd process reading them, and a line-oriented TCP client.
// Each of the three binaries uses a part of it.
#![allow(dead_code)]

use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::os::unix::fs::symlink;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use serde_json::Value;
use serialport::{SerialPort, TTYPort};
use sim::writers::Wire;
use sim::{Generator, Scenario, StarSky};

pub fn now_us() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_micros() as i64)
        .unwrap_or(0)
}

pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

pub fn eop_file() -> PathBuf {
    repo().join("data/eop/finals2000A.all")
}

/// A fresh scratch directory under the target dir.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("starfix-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

/// A free loopback port (bound, then released).
pub fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    l.local_addr().expect("addr").port()
}

/// ISO-8601 UTC of POSIX µs (the scenario's `start`).
pub fn iso(us: i64) -> String {
    pipeline::timefmt::iso_posix_micros(us, false)
}

/// The scenario: a level rig in Berlin, tracker at the zenith; Sagitta at 10 Hz, a Jewell
/// inclinometer at `tilt_hz`, NMEA time at 1 Hz.
pub fn scenario(start_us: i64, duration_s: f64, tilt_hz: f64) -> Scenario {
    let text = format!(
        r#"
seed = 7
start = "{}"
duration_s = {duration_s}
[site]
latitude_deg = 52.5
longitude_deg = 13.4
[[sensor]]
name = "tracker"
role = "tracker"
protocol = "sagitta"
rate_hz = 10.0
[[sensor]]
name = "inclinometer"
role = "inclinometer"
protocol = "jewell"
rate_hz = {tilt_hz}
[[sensor]]
name = "gnss"
role = "time"
protocol = "nmea"
rate_hz = 1.0
"#,
        iso(start_us)
    );
    Scenario::from_toml(&text, "test scenario").expect("scenario")
}

/// One pty standing in for a USB adapter: the test writes the master, starfixd opens the
/// `link` (as it would a `/dev/serial/by-id/…` name), which points at the slave.
pub struct Port {
    pub master: Option<TTYPort>,
    slave: Option<TTYPort>,
    pub link: PathBuf,
}

impl Port {
    pub fn new(link: PathBuf) -> Port {
        let mut p = Port {
            master: None,
            slave: None,
            link,
        };
        p.plug();
        p
    }

    /// A new pty pair, the link switched to it atomically (udev re-creating the symlink).
    pub fn plug(&mut self) {
        let (master, slave) = TTYPort::pair().expect("pty pair");
        let name = slave.name().expect("slave name");
        let tmp = self.link.with_extension("new");
        let _ = std::fs::remove_file(&tmp);
        symlink(&name, &tmp).expect("symlink");
        std::fs::rename(&tmp, &self.link).expect("rename symlink");
        self.master = Some(master);
        self.slave = Some(slave);
    }

    /// Closes both ends: the reader sees the device vanish.
    pub fn unplug(&mut self) {
        self.master = None;
        self.slave = None;
    }

    pub fn write(&mut self, b: &[u8]) {
        if let Some(m) = self.master.as_mut() {
            let _ = m.write_all(b);
        }
    }
}

/// Writes of the inclinometer: (scenario time µs, wall instant written).
pub type WriteLog = Arc<Mutex<Vec<(i64, Instant)>>>;

/// What the writer thread is told to do.
pub struct Plan {
    /// Unplug the tracker at this scenario second (from start) for `outage` seconds.
    pub unplug_at_s: Option<f64>,
    pub outage_s: f64,
}

/// The real-time writer: generates the scenario's wire output and writes each unit into
/// its port at its time. Returns (thread, stop flag, inclinometer write log, events written).
pub fn spawn_writer(
    sc: Scenario,
    mut ports: Vec<Port>,
    plan: Plan,
) -> (
    std::thread::JoinHandle<Vec<Port>>,
    Arc<AtomicBool>,
    WriteLog,
) {
    let stop = Arc::new(AtomicBool::new(false));
    let log: WriteLog = Arc::new(Mutex::new(Vec::new()));
    let (stop2, log2) = (stop.clone(), log.clone());
    let h = std::thread::spawn(move || {
        let sky = StarSky::from_eop_file(&sc, &eop_file()).expect("sky");
        let gen = Generator::new(&sc, &sky).expect("generator");
        let start_us = pipeline::timefmt::parse_iso_posix_micros(&sc.start).expect("start");
        let mut unplugged = false;
        let mut replugged = false;
        for ev in gen {
            if stop2.load(Ordering::Relaxed) {
                break;
            }
            let Ok(ev) = ev else { break };
            let Wire::Bytes(bytes) = &ev.wire else {
                continue;
            };
            // Wait until the event's time comes (scenario time is host time here).
            let wait = ev.time_us - now_us();
            // Skip what is already overdue (slow start-up) rather than write it in a burst.
            if wait < -50_000 {
                continue;
            }
            if wait > 0 {
                std::thread::sleep(Duration::from_micros(wait as u64));
            }
            let rel_s = (ev.time_us - start_us) as f64 / 1e6;
            if let Some(at) = plan.unplug_at_s {
                if !unplugged && rel_s >= at {
                    ports[0].unplug();
                    eprintln!("writer: tracker unplugged at {rel_s:.2} s");
                    unplugged = true;
                }
                if unplugged && !replugged && rel_s >= at + plan.outage_s {
                    ports[0].plug();
                    eprintln!("writer: tracker plugged in again at {rel_s:.2} s");
                    replugged = true;
                }
            }
            if ev.sensor == 0 && unplugged && !replugged {
                continue;
            }
            if let Some(p) = ports.get_mut(ev.sensor) {
                p.write(bytes);
            }
            if ev.sensor == 1 {
                if let Ok(mut l) = log2.lock() {
                    l.push((ev.time_us, Instant::now()));
                }
            }
        }
        ports
    });
    (h, stop, log)
}

/// A rig.toml for the three pty sources.
pub fn config(dir: &Path, sc: &Scenario, links: &[PathBuf], port: u16, frames: u32) -> PathBuf {
    let sky = StarSky::from_eop_file(sc, &eop_file()).expect("sky");
    let keys = Generator::new(sc, &sky).expect("generator").source_keys();
    let mut t = format!(
        "[eop]\nfile = {:?}\n\n[mount]\nroll_deg = 180.0\npitch_deg = 0.0\nyaw_deg = 0.0\n\n\
         [window]\nframes = {frames}\n\n[refraction]\nmodel = \"bennett\"\npressure_kpa = 101.0\n\
         temperature_c = 10.0\n",
        eop_file().display().to_string()
    );
    for ((s, link), k) in sc.sensors.iter().zip(links).zip(&keys) {
        let role = s.role.key();
        t.push_str(&format!(
            "\n[[source]]\nname = {:?}\nrole = \"{role}\"\nprotocol = {:?}\ndevice = {:?}\nbaud = 115200\n",
            s.name,
            s.protocol,
            link.display().to_string()
        ));
        for (key, v) in k {
            t.push_str(&format!("{key} = {v}\n"));
        }
        // The tracker is placed by its own time stamps fitted to receive times (the
        // default, `device`); STARFIX_TEST_TRACKER_TIMESTAMPS=receive places it by receive
        // time instead (the pipeline fits a clock rate only over ≥ 30 s since 8a2e151, so
        // receive jitter on a loaded machine no longer skews short windows).
        if role == "tracker" {
            let ts = std::env::var("STARFIX_TEST_TRACKER_TIMESTAMPS")
                .unwrap_or_else(|_| "device".into());
            t.push_str(&format!("timestamps = {ts:?}\n"));
        }
    }
    t.push_str(&format!(
        "\n[publish]\ntcp = \"127.0.0.1:{port}\"\nfile = {:?}\nfsync = \"always\"\n",
        dir.join("fixes.ndjson").display().to_string()
    ));
    let path = dir.join("rig.toml");
    std::fs::write(&path, t).expect("write config");
    path
}

/// A running starfixd, killed if the test ends without stopping it.
pub struct Daemon {
    pub child: Child,
}

impl Drop for Daemon {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Starts starfixd on `config`, stderr into `dir/starfixd.log`.
///
/// Start it before creating any pty: serialport's pty fds are not close-on-exec, and a child
/// that inherits a master keeps the "device" alive after the test unplugs it.
/// A simulated serial rig (tracker, inclinometer, NMEA on ptys behind `usb-*` links) and the
/// service started on it, as every service test sets them up.
pub struct Launched {
    /// The test's scratch folder (config, file log `fixes.ndjson`, links).
    pub dir: PathBuf,
    /// POSIX µs of the scenario's start: 3 s from now, so the service is up before the
    /// first byte.
    pub start_us: i64,
    /// The scenario.
    pub sc: Scenario,
    /// The service's TCP port.
    pub tcp: u16,
    /// The running service.
    pub daemon: Daemon,
    /// The pty pairs, created after the service (see `start`): it finds them on retry.
    pub ports: Vec<Port>,
}

/// Starts starfixd on a simulated rig of `duration_s` with windows of `frames` tracker frames.
pub fn launch(name: &str, duration_s: f64, frames: u32) -> Launched {
    let dir = scratch(name);
    let start_us = (now_us() / 1_000_000 + 3) * 1_000_000;
    let sc = scenario(start_us, duration_s, 100.0);
    let links: Vec<_> = ["tracker", "inclinometer", "gnss"]
        .iter()
        .map(|n| dir.join(format!("usb-{n}")))
        .collect();
    let tcp = free_port();
    let cfg = config(&dir, &sc, &links, tcp, frames);
    let daemon = start(&cfg, &dir);
    let ports = links.into_iter().map(Port::new).collect();
    Launched {
        dir,
        start_us,
        sc,
        tcp,
        daemon,
        ports,
    }
}

pub fn start(config: &Path, dir: &Path) -> Daemon {
    let log = std::fs::File::create(dir.join("starfixd.log")).expect("log");
    let child = Command::new(env!("CARGO_BIN_EXE_starfixd"))
        .arg("--config")
        .arg(config)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .expect("spawn starfixd");
    Daemon { child }
}

/// A client reading lines on a thread: every line with the instant it arrived.
pub struct Client {
    pub stream: TcpStream,
    pub lines: mpsc::Receiver<(Instant, Value)>,
}

impl Client {
    /// Connects (retrying while the service starts) and reads the VERSION object.
    pub fn connect(port: u16) -> Client {
        let deadline = Instant::now() + Duration::from_secs(20);
        let stream = loop {
            match TcpStream::connect(("127.0.0.1", port)) {
                Ok(s) => break s,
                Err(e) if Instant::now() < deadline => {
                    let _ = e;
                    std::thread::sleep(Duration::from_millis(50));
                }
                Err(e) => panic!("cannot connect to starfixd: {e}"),
            }
        };
        let _ = stream.set_nodelay(true);
        let rd = stream.try_clone().expect("clone");
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(rd).lines() {
                let Ok(line) = line else { break };
                let at = Instant::now();
                let v: Value = serde_json::from_str(&line)
                    .unwrap_or_else(|e| panic!("invalid JSON from starfixd: {e}: {line}"));
                if tx.send((at, v)).is_err() {
                    break;
                }
            }
        });
        let c = Client { stream, lines: rx };
        let (_, v) = c.next_class("VERSION", Duration::from_secs(5));
        assert!(v["proto_major"].is_number());
        c
    }

    pub fn send(&mut self, s: &str) {
        self.stream.write_all(s.as_bytes()).expect("send");
    }

    /// The next object of `class` within `within`, skipping others.
    pub fn next_class(&self, class: &str, within: Duration) -> (Instant, Value) {
        let deadline = Instant::now() + within;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok((at, v)) if v["class"] == class => return (at, v),
                Ok(_) => {}
                Err(_) => panic!("no {class} within {within:?}"),
            }
        }
    }
}

/// VmRSS of a process, kB.
pub fn rss_kb(pid: u32) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with("VmRSS:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|n| n.parse().ok())
        .unwrap_or(0)
}

/// utime + stime of a process, clock ticks.
pub fn cpu_ticks(pid: u32) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = s.rsplit_once(')').map(|(_, r)| r).unwrap_or("");
    let f: Vec<&str> = rest.split_whitespace().collect();
    let get = |i: usize| f.get(i).and_then(|x| x.parse::<u64>().ok()).unwrap_or(0);
    get(11) + get(12)
}

/// Sends SIGTERM.
pub fn sigterm(pid: u32) {
    let ok = Command::new("kill")
        .arg("-TERM")
        .arg(pid.to_string())
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    assert!(ok, "kill -TERM failed");
}

/// Waits for exit at most `within`; the exit status and how long it took.
pub fn wait_exit(
    child: &mut Child,
    within: Duration,
) -> Option<(std::process::ExitStatus, Duration)> {
    let t0 = Instant::now();
    while t0.elapsed() < within {
        if let Ok(Some(st)) = child.try_wait() {
            return Some((st, t0.elapsed()));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    None
}

/// A `starfix simulate` rig.toml with `pace = PACE` after the `replay` line of each of `files`.
pub fn paced(rig_toml: &str, files: &[&str], pace: &str) -> String {
    let mut t = rig_toml.to_string();
    for f in files {
        let line = format!("replay = \"{f}\"");
        assert!(t.contains(&line), "no {line} in {t}");
        t = t.replace(&line, &format!("{line}\npace = \"{pace}\""));
    }
    t
}

/// A simulated recording of `duration_s` starting at `start` (ISO), and a rig.toml that
/// replays it in real time (a CiA 410 inclinometer: its candump log is paced by its own
/// time stamps) with 20-frame windows (2 s), TCP on `tcp`, a file log, then `extra`.
pub fn replay_rig(
    dir: &Path,
    name: &str,
    start: &str,
    duration_s: f64,
    tcp: u16,
    extra: &str,
) -> PathBuf {
    let rec = dir.join(name);
    let scenario = dir.join(format!("{name}.scenario.toml"));
    std::fs::write(
        &scenario,
        format!(
            "seed = 7\nstart = \"{start}\"\nduration_s = {duration_s}\n[site]\n\
             latitude_deg = 52.5\nlongitude_deg = 13.4\n\
             [[sensor]]\nname = \"tracker\"\nrole = \"tracker\"\nprotocol = \"sagitta\"\nrate_hz = 10.0\n\
             [[sensor]]\nname = \"inclinometer\"\nrole = \"inclinometer\"\nprotocol = \"cia410\"\nrate_hz = 100.0\n"
        ),
    )
    .expect("scenario");
    let ok = Command::new(env!("CARGO_BIN_EXE_starfix"))
        .args(["simulate", "--scenario"])
        .arg(&scenario)
        .arg("--out")
        .arg(&rec)
        .stderr(Stdio::null())
        .status()
        .expect("starfix simulate");
    assert!(ok.success());
    let text = std::fs::read_to_string(rec.join("rig.toml")).expect("rig.toml");
    let text = text
        .replacen("[window]\nframes = 300", "[window]\nframes = 20", 1)
        .replace(
            "replay = \"tracker.bin\"",
            "replay = \"tracker.bin\"\npace = \"realtime\"",
        )
        .replace(
            "replay = \"inclinometer.log\"",
            "replay = \"inclinometer.log\"\npace = \"realtime\"",
        );
    let cfg = format!(
        "{text}\n[publish]\ntcp = \"127.0.0.1:{tcp}\"\nfile = {:?}{extra}\n",
        rec.join("fixes.ndjson").display().to_string()
    );
    let path = rec.join("rig.toml");
    std::fs::write(&path, cfg).expect("write rig.toml");
    path
}
