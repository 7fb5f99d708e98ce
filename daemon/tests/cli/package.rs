//! The Debian package's parts that can be checked without building it (`.ci/run` builds it,
//! lists it against docs/interface.md and installs it): the example rig it ships as
//! /etc/starfix/rig.toml is accepted by `starfixd --check-config` once the operator has named
//! the devices, and the maintainer scripts are valid POSIX shell.

use std::path::Path;
use std::process::Command;

use crate::support::repo;

fn check_config(path: &Path) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_starfixd"))
        .args(["--check-config", "--config"])
        .arg(path)
        .output()
        .expect("run starfixd");
    let text =
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    (out.status.code().unwrap_or(-1), text)
}

#[test]
fn the_example_rig_is_accepted_once_the_devices_are_named() {
    let example = std::fs::read_to_string(repo().join("systemd/rig.toml")).expect("example");
    let dir = std::env::temp_dir().join(format!("starfix-package-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    // What postinst puts in /var/lib/starfix: the bundled IERS files.
    let eop = repo().join("data/eop/finals2000A.all");
    let mut named = example.replace(
        "/var/lib/starfix/finals2000A.all",
        &eop.display().to_string(),
    );
    // The operator's devices in place of the example's (a tracker on another adapter, the
    // inclinometer on can1, the GNSS receiver on an ACM port).
    for (from, to) in [
        (
            "/dev/serial/by-id/usb-FTDI_FT232R_USB_UART_A1B2C3D4-if00-port0",
            "/dev/serial/by-id/usb-Prolific_PL2303-if00-port0",
        ),
        ("can = \"can0\"", "can = \"can1\""),
        (
            "/dev/serial/by-id/usb-u-blox_AG_GNSS_receiver-if00",
            "/dev/ttyACM0",
        ),
    ] {
        assert!(named.contains(from), "the example no longer names {from}");
        named = named.replace(from, to);
    }
    let path = dir.join("rig.toml");
    std::fs::write(&path, &named).expect("write");
    let (code, text) = check_config(&path);
    assert_eq!(code, 0, "{text}");
    assert!(text.contains("configuration OK (3 sources)"), "{text}");
    // Without the IERS file (postinst not run): a configuration error naming the key.
    std::fs::write(
        &path,
        named.replace(&eop.display().to_string(), "/nonexistent/finals2000A.all"),
    )
    .expect("write");
    let (code, text) = check_config(&path);
    assert_eq!(code, 78, "{text}");
    assert!(text.contains("eop.file"), "{text}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_maintainer_scripts_are_posix_shell() {
    for s in ["postinst", "prerm", "postrm"] {
        let p = repo().join("daemon/debian").join(s);
        let out = Command::new("sh")
            .arg("-n")
            .arg(&p)
            .output()
            .expect("sh -n");
        assert!(
            out.status.success(),
            "{s}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(&p).expect("script").permissions().mode();
        assert_eq!(mode & 0o111, 0o111, "{s} is not executable");
        // dpkg runs them with an action; anything unknown must fail, not pass silently.
        let out = Command::new("sh")
            .arg(&p)
            .arg("bogus-action")
            .output()
            .expect("run");
        assert!(!out.status.success(), "{s} accepted an unknown action");
    }
}
