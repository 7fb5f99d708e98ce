//! What the `starfix` tool tests share: the binary, the repository, scratch directories.

use std::path::{Path, PathBuf};

/// The `starfix` binary of this build.
pub const BIN: &str = env!("CARGO_BIN_EXE_starfix");

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A fresh scratch directory, `starfix-NAME-PID` under the system's temporary directory.
pub fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("starfix-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
