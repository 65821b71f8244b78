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

/// Parses `text` (the content of `path`) into `T`, applies `overrides`, and validates.
pub fn parse_config<T: DeserializeOwned + Validate>(
    path: &Path,
    text: &str,
    overrides: &[String],
) -> Result<T, ConfigError> {
    let parse_err = |e: &dyn std::fmt::Display| ConfigError::Parse {
        path: path.to_path_buf(),
        message: e.to_string().trim_end().to_string(),
    };
    let value: T = if overrides.is_empty() {
        // Parsing the text directly keeps line/column information in the error.
        toml::from_str(text).map_err(|e| parse_err(&e))?
    } else {
        let mut table: toml::Table = toml::from_str(text).map_err(|e| parse_err(&e))?;
        for o in overrides {
            apply_override(&mut table, o)?;
        }
        T::deserialize(toml::Value::Table(table)).map_err(|e| parse_err(&e))?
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
