//! Reads one TOML table key by key, so that every error names its dotted key and whatever is
//! left over is reported as an unknown key.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use toml::{Table, Value};

use crate::ConfigError;

/// Reads one table key by key, so errors name the key and leftovers are caught.
pub(super) struct Reader<'a> {
    file: &'a str,
    pub(super) prefix: String,
    pub(super) table: Table,
}

impl<'a> Reader<'a> {
    pub(super) fn new(file: &'a str, prefix: impl Into<String>, table: Table) -> Self {
        Reader {
            file,
            prefix: prefix.into(),
            table,
        }
    }

    pub(super) fn key(&self, k: &str) -> String {
        if self.prefix.is_empty() {
            k.to_string()
        } else {
            format!("{}.{k}", self.prefix)
        }
    }

    pub(super) fn err(&self, k: &str, reason: impl Into<String>) -> ConfigError {
        ConfigError {
            file: self.file.to_string(),
            key: self.key(k),
            reason: reason.into(),
        }
    }

    pub(super) fn opt<T: DeserializeOwned>(&mut self, k: &str) -> Result<Option<T>, ConfigError> {
        match self.table.remove(k) {
            None => Ok(None),
            Some(v) => {
                let shown = short(&v);
                v.try_into::<T>()
                    .map(Some)
                    .map_err(|e| self.err(k, format!("{} (got {shown})", clean(&e.to_string()))))
            }
        }
    }

    pub(super) fn req<T: DeserializeOwned>(&mut self, k: &str) -> Result<T, ConfigError> {
        self.opt(k)?
            .ok_or_else(|| self.err(k, "missing (required)"))
    }

    pub(super) fn or<T: DeserializeOwned>(
        &mut self,
        k: &str,
        default: T,
    ) -> Result<T, ConfigError> {
        Ok(self.opt(k)?.unwrap_or(default))
    }

    /// A finite float, within `[lo, hi]`.
    pub(super) fn f64_in(
        &mut self,
        k: &str,
        default: f64,
        lo: f64,
        hi: f64,
    ) -> Result<f64, ConfigError> {
        let v: f64 = self.or(k, default)?;
        self.check_range(k, v, lo, hi)
    }

    pub(super) fn check_range(
        &self,
        k: &str,
        v: f64,
        lo: f64,
        hi: f64,
    ) -> Result<f64, ConfigError> {
        if !v.is_finite() || v < lo || v > hi {
            return Err(self.err(k, format!("{v} is out of range [{lo}, {hi}]")));
        }
        Ok(v)
    }

    pub(super) fn path(&mut self, k: &str, dir: &Path) -> Result<Option<PathBuf>, ConfigError> {
        let p: Option<String> = self.opt(k)?;
        match p {
            None => Ok(None),
            Some(s) if s.is_empty() => Err(self.err(k, "empty path")),
            Some(s) => Ok(Some(resolve(dir, &s))),
        }
    }

    pub(super) fn finish(self) -> Result<(), ConfigError> {
        if let Some(k) = self.table.keys().next() {
            return Err(self.err(k, "unknown key"));
        }
        Ok(())
    }
}

pub(super) fn resolve(dir: &Path, s: &str) -> PathBuf {
    let p = PathBuf::from(s);
    if p.is_absolute() {
        p
    } else {
        dir.join(p)
    }
}

/// A value shown in an error message, shortened.
pub(super) fn short(v: &Value) -> String {
    let s = v.to_string();
    if s.len() > 40 {
        let cut = (0..=40).rev().find(|&i| s.is_char_boundary(i)).unwrap_or(0);
        format!("{}…", &s[..cut])
    } else {
        s
    }
}

/// toml's messages sometimes carry a trailing newline.
pub(super) fn clean(s: &str) -> String {
    s.trim().replace('\n', " ")
}
