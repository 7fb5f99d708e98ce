//! `starfixd --help`, `--check-config` (exit 0, or 78 naming file, key and reason).

use std::process::Command;

use crate::support::*;

fn starfixd(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_starfixd"))
        .args(args)
        .output()
        .expect("run starfixd")
}

#[test]
fn help_and_check_config() {
    let help = starfixd(&["--help"]);
    assert!(help.status.success());
    let text = String::from_utf8_lossy(&help.stdout);
    for flag in ["--config", "--check-config", "--demo"] {
        assert!(text.contains(flag), "--help lacks {flag}: {text}");
    }

    let dir = scratch("cli");
    let sc = scenario(now_us(), 10.0, 100.0);
    let links: Vec<_> = ["a", "b", "c"].iter().map(|n| dir.join(n)).collect();
    let good = config(&dir, &sc, &links, free_port(), 20);
    let good = good.to_string_lossy().to_string();
    let ok = starfixd(&["--check-config", "--config", &good]);
    assert_eq!(
        ok.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );

    // A typo in a key: exit 78, and the message names the file and the key.
    let text = std::fs::read_to_string(&good).expect("read");
    let bad_path = dir.join("bad.toml");
    std::fs::write(
        &bad_path,
        text.replacen("[window]\nframes", "[window]\nfrmes", 1),
    )
    .expect("write");
    let bad = starfixd(&["--check-config", "--config", &bad_path.to_string_lossy()]);
    let err = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(bad.status.code(), Some(78), "{err}");
    assert!(
        err.contains("bad.toml") && err.contains("window.frmes"),
        "{err}"
    );

    // A protocol key the decoder does not know: 78, naming the source.
    std::fs::write(
        &bad_path,
        text.replacen(
            "protocol = \"sagitta\"",
            "protocol = \"sagitta\"\nnode_idd = 3",
            1,
        ),
    )
    .expect("write");
    let bad = starfixd(&["--check-config", "--config", &bad_path.to_string_lossy()]);
    let err = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(bad.status.code(), Some(78), "{err}");
    assert!(
        err.contains("source[0]") && err.contains("node_idd"),
        "{err}"
    );

    // A missing file: 78 as well (a configuration error).
    let none = starfixd(&["--check-config", "--config", "/nonexistent/rig.toml"]);
    assert_eq!(none.status.code(), Some(78));
}
