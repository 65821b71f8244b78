//! Typed TOML configuration, one struct per stage, validated on load.
//!
//! A config file is parsed with serde into a typed struct; unknown keys are rejected
//! (`deny_unknown_fields` on every struct), `--set key.path=value` overrides are applied to the
//! TOML tree before it is typed, and [`Validate`] checks ranges. Every error names the file, the
//! key and what was expected.

mod runtime;

pub use runtime::{BackendKind, RuntimeConfig};

use serde::Serialize;
use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

/// Errors from loading or validating a configuration.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{}: cannot read config: {error}", path.display())]
    Read {
        path: PathBuf,
        error: std::io::Error,
    },
    /// TOML syntax errors, unknown keys and type mismatches (the message names the key).
    #[error("{}: {message}", path.display())]
    Parse { path: PathBuf, message: String },
    /// A malformed `--set` argument.
    #[error("--set {arg}: {why}")]
    Override { arg: String, why: String },
    /// A value outside its allowed range.
    #[error("{}: key `{key}`: expected {expected}, got {got}", path.display())]
    Invalid {
        path: PathBuf,
        key: String,
        expected: String,
        got: String,
    },
}

/// Range checks run after parsing. `key_prefix` is the dotted path of this table in the file.
pub trait Validate {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError>;
}

/// Helper handed to [`Validate::validate`]; builds errors that name the file and the key.
pub struct Checker {
    path: PathBuf,
    prefix: Vec<String>,
}

impl Checker {
    pub fn new(path: impl AsRef<Path>) -> Self {
        Self {
            path: path.as_ref().to_path_buf(),
            prefix: Vec::new(),
        }
    }

    /// Validates a nested table under `key`.
    pub fn nested<T: Validate>(&mut self, key: &str, value: &T) -> Result<(), ConfigError> {
        self.prefix.push(key.to_string());
        let r = value.validate(self);
        self.prefix.pop();
        r
    }

    fn full_key(&self, key: &str) -> String {
        let mut parts = self.prefix.clone();
        parts.push(key.to_string());
        parts.join(".")
    }

    /// The error for `key` having value `got` where `expected` was required.
    pub fn error(&self, key: &str, expected: impl Into<String>, got: impl ToString) -> ConfigError {
        ConfigError::Invalid {
            path: self.path.clone(),
            key: self.full_key(key),
            expected: expected.into(),
            got: got.to_string(),
        }
    }

    /// Requires `lo <= v <= hi`.
    pub fn range<T: PartialOrd + std::fmt::Display + Copy>(
        &self,
        key: &str,
        v: T,
        lo: T,
        hi: T,
    ) -> Result<(), ConfigError> {
        // `!(a <= b)` rather than `a > b` so that NaN is rejected.
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        if !(lo <= v && v <= hi) {
            return Err(self.error(key, format!("a value in [{lo}, {hi}]"), v));
        }
        Ok(())
    }

    /// Requires `v > 0` (and finite for floats).
    pub fn positive(&self, key: &str, v: f64) -> Result<(), ConfigError> {
        if !(v.is_finite() && v > 0.0) {
            return Err(self.error(key, "a finite value > 0", v));
        }
        Ok(())
    }
}

/// Applies one `key.path=value` override to a TOML table. The value is parsed as a TOML value
/// (`3`, `0.5`, `true`, `"text"`, `[1, 2]`); anything that does not parse is taken as a string.
pub fn apply_override(table: &mut toml::Table, arg: &str) -> Result<(), ConfigError> {
    let err = |why: &str| ConfigError::Override {
        arg: arg.to_string(),
        why: why.to_string(),
    };
    let (key, raw) = arg
        .split_once('=')
        .ok_or_else(|| err("expected key.path=value"))?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(|p| p.is_empty()) {
        return Err(err("empty key segment"));
    }
    let raw = raw.trim();
    let value: toml::Value = toml::from_str::<toml::Table>(&format!("v = {raw}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.to_string()));
    let parts: Vec<&str> = key.split('.').collect();
    let mut cur = table;
    for p in &parts[..parts.len() - 1] {
        let entry = cur
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        cur = entry
            .as_table_mut()
            .ok_or_else(|| err(&format!("`{p}` is not a table")))?;
    }
    cur.insert(parts[parts.len() - 1].to_string(), value);
    Ok(())
}

/// The dotted key on the line of byte `at` in `text`: the `[table]` header above it and the
/// key before its `=` (`None` off a `key = value` line).
fn key_at(text: &str, at: usize) -> Option<String> {
    let before = &text[..at.min(text.len())];
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let line_end = text[line_start..]
        .find('\n')
        .map_or(text.len(), |i| line_start + i);
    let key = text[line_start..line_end].split_once('=')?.0.trim();
    if key.is_empty() || key.starts_with('[') || key.starts_with('#') {
        return None;
    }
    let table = text[..line_start].lines().rev().find_map(|l| {
        let l = l.trim();
        (l.starts_with('[') && l.ends_with(']'))
            .then(|| l.trim_matches(|c| c == '[' || c == ']').trim().to_string())
    });
    Some(match table {
        Some(t) if !t.is_empty() => format!("{t}.{key}"),
        _ => key.to_string(),
    })
}

/// A TOML error as one line: `line L, column C: key `k`: message` (position and key when the
/// error has a span in `text`; the position only when `text` is the user's file), the message's
/// own line breaks (e.g. before "in `table`") folded to spaces.
fn one_line_toml_error(e: &toml::de::Error, text: &str, user_text: bool) -> String {
    let message = e.message().split_whitespace().collect::<Vec<_>>().join(" ");
    let Some(span) = e.span().filter(|s| s.start <= text.len()) else {
        return message;
    };
    let key = key_at(text, span.start)
        .map(|k| format!("key `{k}`: "))
        .unwrap_or_default();
    if user_text {
        let before = &text[..span.start];
        let line = before.matches('\n').count() + 1;
        let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
        format!("line {line}, column {column}: {key}{message}")
    } else {
        format!("{key}{message}")
    }
}

/// Parses `text` (the content of `path`) into `T`, applies `overrides`, and validates.
pub fn parse_config<T: DeserializeOwned + Validate>(
    path: &Path,
    text: &str,
    overrides: &[String],
) -> Result<T, ConfigError> {
    let parse_err = |e: &toml::de::Error, text: &str, user_text: bool| ConfigError::Parse {
        path: path.to_path_buf(),
        message: one_line_toml_error(e, text, user_text),
    };
    let value: T = if overrides.is_empty() {
        // Parsing the text directly keeps line/column information in the error.
        toml::from_str(text).map_err(|e| parse_err(&e, text, true))?
    } else {
        let mut table: toml::Table = toml::from_str(text).map_err(|e| parse_err(&e, text, true))?;
        for o in overrides {
            apply_override(&mut table, o)?;
        }
        // Typed from the merged table's TOML text, so a type error still has a span (and so
        // names its key, which a deserialisation from the bare table cannot).
        let merged = toml::to_string(&table).map_err(|e| ConfigError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        toml::from_str(&merged).map_err(|e| parse_err(&e, &merged, false))?
    };
    value.validate(&mut Checker::new(path))?;
    Ok(value)
}

/// Reads and parses the config file at `path`.
pub fn load_config<T: DeserializeOwned + Validate>(
    path: &Path,
    overrides: &[String],
) -> Result<T, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|error| ConfigError::Read {
        path: path.to_path_buf(),
        error,
    })?;
    parse_config(path, &text, overrides)
}

/// Writes the resolved config as `config.resolved.toml` in `dir` (every run records what it ran).
pub fn save_resolved<T: Serialize>(config: &T, dir: &Path) -> crate::Result<PathBuf> {
    let path = dir.join("config.resolved.toml");
    let text = toml::to_string_pretty(config)
        .map_err(|e| crate::Error::invalid("config", format!("cannot serialise: {e}")))?;
    crate::io::write_atomic(&path, text.as_bytes())?;
    Ok(path)
}
