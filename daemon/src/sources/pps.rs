//! A time source's PPS device (`pps = "/dev/pps0"`): the RFC 2783 interface of Linux's PPS
//! subsystem (`include/uapi/linux/pps.h`), read on a blocking thread of its own, each assert
//! edge into the fusion task (`Pipeline::handle_pps`).
//!
//! The device is opened read-write (as chrony's `refclock_pps.c` does), asked for its
//! capabilities (`PPS_GETCAP`: assert capture is required), set to capture assert edges with
//! `struct timespec` stamps (`PPS_SETPARAMS`), then fetched (`PPS_FETCH`) with a one-second
//! timeout where the device can wait (`PPS_CANWAIT`), else polled every 100 ms with a zero
//! timeout. A repeated sequence number is the edge already taken and is ignored; a gap is
//! counted as missed pulses. A device that fails or disappears marks the time source `down`
//! and is reopened with the sources' [`Backoff`], like a replugged serial port.
//!
//! `pps-time` 0.2.3 was not used: its request codes are the 64-bit ones hard-coded
//! (`0x800870a1` …), which a 32-bit kernel refuses, and it opens the device read-only. The
//! ioctls are in [`sys`], the workspace's one module allowed `unsafe`.

use std::io;
use std::path::{Path, PathBuf};
use std::time::Duration;

use super::{Backoff, Input, SourceCtx};
use crate::health::SourceState;

/// One assert edge as the kernel stamped it (CLOCK_REALTIME).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Edge {
    /// `assert_sequence`: counts edges since the device appeared.
    pub sequence: u32,
    /// Seconds since 1970 (POSIX).
    pub sec: i64,
    /// Nanoseconds, [0, 1e9).
    pub nsec: i32,
}

impl Edge {
    /// The edge's host time, POSIX µs (rounded).
    pub fn posix_us(&self) -> i64 {
        self.sec * 1_000_000 + (i64::from(self.nsec) + 500) / 1000
    }
}

/// What reads edges: the device ([`sys::Device`]) or a test's fake.
pub trait Fetch {
    /// The latest assert edge, waiting up to `timeout` for one when the device can wait
    /// (`Ok(None)`: none came). An error is the device failing.
    fn fetch(&mut self, timeout: Duration) -> io::Result<Option<Edge>>;
    /// Whether `fetch` waits (`PPS_CANWAIT`); otherwise it returns at once and is polled.
    fn can_wait(&self) -> bool;
}

/// New edges from successive fetches: a fetch returns the latest edge, so the same edge
/// comes back until the next pulse (a polled device) and one sequence number may be skipped
/// (a pulse missed).
#[derive(Debug, Default)]
pub struct Edges {
    last: Option<u32>,
    /// Pulses the sequence numbers say were not fetched.
    pub missed: u64,
}

impl Edges {
    /// The edge if it is new (its host time, POSIX µs), `None` for the one already taken or
    /// the zero-sequence "no edge yet" of a fresh device.
    pub fn accept(&mut self, e: Edge) -> Option<i64> {
        if e.sequence == 0 || self.last == Some(e.sequence) {
            return None;
        }
        if let Some(l) = self.last {
            self.missed += u64::from(e.sequence.wrapping_sub(l).saturating_sub(1));
        }
        self.last = Some(e.sequence);
        Some(e.posix_us())
    }
}

/// Fetches from `dev` until it fails (the error) or `stop()` (`None`), each new edge's POSIX
/// µs to `emit`.
pub fn pump(
    dev: &mut dyn Fetch,
    edges: &mut Edges,
    stop: &dyn Fn() -> bool,
    emit: &mut dyn FnMut(i64),
) -> Option<io::Error> {
    let wait = dev.can_wait();
    while !stop() {
        let timeout = if wait {
            Duration::from_secs(1)
        } else {
            Duration::ZERO
        };
        match dev.fetch(timeout) {
            Ok(Some(e)) => {
                if let Some(us) = edges.accept(e) {
                    emit(us);
                }
            }
            Ok(None) => {}
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Some(e),
        }
        if !wait {
            std::thread::sleep(Duration::from_millis(100));
        }
    }
    None
}

/// Runs the PPS device of time source `ctx` until shutdown (on a blocking thread): each new
/// edge to the fusion task as [`Input::Pps`]; `open` opens the device (the real one is
/// [`sys::Device::open`]).
pub fn run_with<F: Fetch>(
    path: &Path,
    ctx: &SourceCtx,
    mut open: impl FnMut(&Path) -> io::Result<F>,
) {
    let mut backoff = Backoff::new();
    let mut edges = Edges::default();
    let stop = || ctx.stopping();
    loop {
        if stop() {
            return;
        }
        match open(path) {
            Ok(mut dev) => {
                ctx.set_state(SourceState::Open, None);
                backoff.reset();
                let mut emit = |host_us| {
                    let msg = Input::Pps {
                        source: ctx.index,
                        host_us,
                    };
                    if ctx.tx.try_send(msg).is_err() {
                        ctx.health.record_dropped(1);
                    }
                };
                match pump(&mut dev, &mut edges, &stop, &mut emit) {
                    None => return,
                    Some(e) => ctx.set_state(
                        SourceState::Down,
                        Some(format!("PPS {}: {e}", path.display())),
                    ),
                }
            }
            Err(e) => ctx.set_state(
                SourceState::Down,
                Some(format!("cannot open PPS {}: {e}", path.display())),
            ),
        }
        // A sleep that wakes for shutdown: in slices, this being a plain thread.
        let until = std::time::Instant::now() + backoff.delay();
        while std::time::Instant::now() < until {
            if stop() {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

/// Runs `path` (the device) for time source `ctx`: [`run_with`] over [`sys::Device`].
pub fn run(path: PathBuf, ctx: SourceCtx) {
    run_with(&path, &ctx, sys::Device::open);
}

/// The RFC 2783 ioctls. `#[allow(unsafe_code)]` here only (the workspace denies it): three
/// `ioctl(2)` calls on an owned descriptor, each given a pointer to a `#[repr(C)]` value of
/// exactly the type the request code encodes, alive for the call.
#[allow(unsafe_code)]
pub mod sys {
    use std::fs::{File, OpenOptions};
    use std::io;
    use std::os::fd::AsRawFd;
    use std::path::Path;
    use std::time::Duration;

    use super::{Edge, Fetch};

    /// `struct pps_ktime` (pps.h): seconds, nanoseconds, flags.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default)]
    pub struct PpsKtime {
        /// `__s64 sec`.
        pub sec: i64,
        /// `__s32 nsec`.
        pub nsec: i32,
        /// `__u32 flags` (`PPS_TIME_INVALID`).
        pub flags: u32,
    }

    /// `struct pps_kinfo`.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default)]
    pub struct PpsKinfo {
        /// `__u32 assert_sequence`.
        pub assert_sequence: u32,
        /// `__u32 clear_sequence`.
        pub clear_sequence: u32,
        /// `struct pps_ktime assert_tu`.
        pub assert_tu: PpsKtime,
        /// `struct pps_ktime clear_tu`.
        pub clear_tu: PpsKtime,
        /// `int current_mode`.
        pub current_mode: i32,
    }

    /// `struct pps_kparams`.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default)]
    pub struct PpsKparams {
        /// `int api_version`.
        pub api_version: i32,
        /// `int mode`.
        pub mode: i32,
        /// `struct pps_ktime assert_off_tu`.
        pub assert_off_tu: PpsKtime,
        /// `struct pps_ktime clear_off_tu`.
        pub clear_off_tu: PpsKtime,
    }

    /// `struct pps_fdata`: the edge fetched and the timeout.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default)]
    pub struct PpsFdata {
        /// `struct pps_kinfo info`.
        pub info: PpsKinfo,
        /// `struct pps_ktime timeout`.
        pub timeout: PpsKtime,
    }

    /// pps.h mode bits.
    pub const PPS_CAPTUREASSERT: i32 = 0x01;
    /// Wait in `PPS_FETCH` (a capability).
    pub const PPS_CANWAIT: i32 = 0x100;
    /// `struct timespec` stamps.
    pub const PPS_TSFMT_TSPEC: i32 = 0x1000;
    /// `PPS_API_VERS_1`.
    pub const PPS_API_VERS_1: i32 = 1;

    // asm-generic/ioctl.h: nr 8 bits, type 8, size 14, dir 2 (write 1, read 2); powerpc,
    // mips and sparc: size 13, dir 3 (none 1, read 2, write 4).
    #[cfg(not(any(
        target_arch = "powerpc",
        target_arch = "powerpc64",
        target_arch = "mips",
        target_arch = "mips64",
        target_arch = "sparc",
        target_arch = "sparc64"
    )))]
    const IOC: (u32, u32, u32) = (1, 2, 30); // (write, read, dir shift)
    #[cfg(any(
        target_arch = "powerpc",
        target_arch = "powerpc64",
        target_arch = "mips",
        target_arch = "mips64",
        target_arch = "sparc",
        target_arch = "sparc64"
    ))]
    const IOC: (u32, u32, u32) = (4, 2, 29);

    /// `_IOC(dir, 'p', nr, size)`.
    pub const fn ioc(dir: u32, nr: u32, size: usize) -> u32 {
        (dir << IOC.2) | ((size as u32) << 16) | ((b'p' as u32) << 8) | nr
    }
    /// pps.h declares each request with a *pointer* type (`_IOR('p', 0xa1, struct pps_kparams
    /// *)`), so the size field is the pointer size: 8 on 64-bit, 4 on 32-bit.
    const PTR: usize = std::mem::size_of::<*mut u8>();
    /// `PPS_GETPARAMS` `_IOR('p', 0xa1, struct pps_kparams *)`.
    pub const PPS_GETPARAMS: u32 = ioc(IOC.1, 0xa1, PTR);
    /// `PPS_SETPARAMS` `_IOW('p', 0xa2, struct pps_kparams *)`.
    pub const PPS_SETPARAMS: u32 = ioc(IOC.0, 0xa2, PTR);
    /// `PPS_GETCAP` `_IOR('p', 0xa3, int *)`.
    pub const PPS_GETCAP: u32 = ioc(IOC.1, 0xa3, PTR);
    /// `PPS_FETCH` `_IOWR('p', 0xa4, struct pps_fdata *)`.
    pub const PPS_FETCH: u32 = ioc(IOC.0 | IOC.1, 0xa4, PTR);

    /// `ioctl(fd, request, arg)`; -1 → the OS error.
    fn ioctl<T>(f: &File, request: u32, arg: &mut T) -> io::Result<()> {
        // SAFETY: `arg` is a live, exclusive `#[repr(C)]` value of the type `request` names
        // (pps.h), which the kernel reads or writes only within its size during the call;
        // the descriptor is owned by `f`. The request is widened as libc's `Ioctl` type wants.
        let r = unsafe {
            libc::ioctl(
                f.as_raw_fd(),
                request as libc::Ioctl,
                arg as *mut T as *mut libc::c_void,
            )
        };
        if r == -1 {
            Err(io::Error::last_os_error())
        } else {
            Ok(())
        }
    }

    /// An open `/dev/ppsN` set to capture assert edges.
    #[derive(Debug)]
    pub struct Device {
        file: File,
        can_wait: bool,
    }

    impl Device {
        /// Opens `path` read-write, checks assert capture, sets it with timespec stamps.
        pub fn open(path: &Path) -> io::Result<Device> {
            let file = OpenOptions::new().read(true).write(true).open(path)?;
            let mut caps: i32 = 0;
            ioctl(&file, PPS_GETCAP, &mut caps)?;
            if caps & PPS_CAPTUREASSERT == 0 {
                return Err(io::Error::other("the device cannot capture assert edges"));
            }
            let mut params = PpsKparams::default();
            ioctl(&file, PPS_GETPARAMS, &mut params)?;
            params.api_version = PPS_API_VERS_1;
            params.mode = PPS_CAPTUREASSERT | PPS_TSFMT_TSPEC;
            ioctl(&file, PPS_SETPARAMS, &mut params)?;
            Ok(Device {
                file,
                can_wait: caps & PPS_CANWAIT != 0,
            })
        }
    }

    impl Fetch for Device {
        fn fetch(&mut self, timeout: Duration) -> io::Result<Option<Edge>> {
            let mut d = PpsFdata {
                timeout: PpsKtime {
                    sec: timeout.as_secs() as i64,
                    nsec: timeout.subsec_nanos() as i32,
                    flags: 0,
                },
                ..PpsFdata::default()
            };
            match ioctl(&self.file, PPS_FETCH, &mut d) {
                Ok(()) => Ok(Some(Edge {
                    sequence: d.info.assert_sequence,
                    sec: d.info.assert_tu.sec,
                    nsec: d.info.assert_tu.nsec,
                })),
                Err(e) if e.raw_os_error() == Some(libc::ETIMEDOUT) => Ok(None),
                Err(e) => Err(e),
            }
        }

        fn can_wait(&self) -> bool {
            self.can_wait
        }
    }
}

#[cfg(test)]
mod tests;
