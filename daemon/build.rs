//! Sets `STARFIX_REV`, the build's source revision, for `VERSION`'s `rev` and `--version`:
//! the abbreviated git commit of the checkout, `-dirty` when tracked files differ from it;
//! `unknown` outside a starfix checkout or without git. A packager building from a tarball
//! can pass `STARFIX_REV=…` in the environment. Never fails the build.
//!
//! `git rev-parse --short HEAD` plus `git status` rather than `git describe --always --dirty`
//! (the same string without tags): describe's dirty check refreshes and may rewrite the index,
//! which this script watches, and a build script should not write into the checkout;
//! `GIT_OPTIONAL_LOCKS=0` keeps `git status` read-only.

use std::path::{Path, PathBuf};
use std::process::Command;

fn git(dir: &Path, args: &[&str]) -> Option<String> {
    let out = Command::new("git")
        .arg("-C")
        .arg(dir)
        .args(args)
        .env("GIT_OPTIONAL_LOCKS", "0")
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// The revision, and the git files whose change should rerun this script.
fn revision(dir: &Path) -> (String, Vec<PathBuf>) {
    // Only starfix's own repository counts (not one the source tree happens to sit in, as a
    // packaging repository would): this script must be tracked in it.
    if git(dir, &["ls-files", "--error-unmatch", "build.rs"]).is_none() {
        return ("unknown".into(), Vec::new());
    }
    let Some(short) = git(dir, &["rev-parse", "--short", "HEAD"]).filter(|s| !s.is_empty()) else {
        return ("unknown".into(), Vec::new());
    };
    let dirty =
        git(dir, &["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
    let mut watch = Vec::new();
    let path = |args: &[&str]| git(dir, args).map(|p| dir.join(p));
    if let Some(g) = path(&["rev-parse", "--git-dir"]) {
        watch.push(g.join("HEAD"));
        watch.push(g.join("index"));
    }
    if let (Some(c), Some(head_ref)) = (
        path(&["rev-parse", "--git-common-dir"]),
        git(dir, &["symbolic-ref", "-q", "HEAD"]),
    ) {
        watch.push(c.join(head_ref));
        watch.push(c.join("packed-refs"));
    }
    let rev = if dirty {
        format!("{short}-dirty")
    } else {
        short
    };
    (rev, watch)
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=STARFIX_REV");
    let rev = match std::env::var("STARFIX_REV") {
        Ok(r) if !r.trim().is_empty() => r.trim().to_string(),
        _ => {
            let dir = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
            let (rev, watch) = revision(&dir);
            // A path that does not exist would rerun the script on every build.
            for p in watch.iter().filter(|p| p.exists()) {
                println!("cargo:rerun-if-changed={}", p.display());
            }
            // Edits to the daemon's sources can change `-dirty` without touching the index.
            println!("cargo:rerun-if-changed=src");
            rev
        }
    };
    println!("cargo:rustc-env=STARFIX_REV={rev}");
}
