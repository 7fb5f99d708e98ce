//! The recording support (`starfix-testkit`), plus the real `starfix solve` binary.

use std::path::Path;

use starfix_testkit as recordings;

pub use recordings::*;

/// Runs the real `starfix solve --config CONFIG` (with `args` before `--config`), asserts
/// exit 0 and returns every output object (one JSON object per line).
pub fn solve_binary(config: &Path, args: &[&str]) -> Vec<serde_json::Value> {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_starfix"))
        .arg("solve")
        .args(args)
        .arg("--config")
        .arg(config)
        .output()
        .expect("run starfix");
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .expect("utf8")
        .lines()
        .map(|l| serde_json::from_str(l).expect("one JSON object per line"))
        .collect()
}
