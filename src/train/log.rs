//! `metrics.jsonl`: one JSON object per logged iteration (`{"iteration": …, "loss": …, …}`).
//! On resume the lines past the checkpoint's iteration are dropped (rewritten atomically), so the
//! log always describes the run that the checkpoint continues.

use crate::{Error, Result};
use serde_json::{Map, Value};
use std::io::Write;
use std::path::{Path, PathBuf};

/// An append-only JSON-lines log.
#[derive(Debug)]
pub struct MetricsLog {
    path: PathBuf,
    file: std::fs::File,
}

impl MetricsLog {
    /// Opens `path` for appending, first dropping records whose `iteration` is ≥ `resume_from`
    /// (all of them for a fresh run, `resume_from = 0`).
    pub fn open(path: &Path, resume_from: usize) -> Result<Self> {
        let kept = if path.exists() {
            let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
            let kept: Vec<&str> = text
                .lines()
                .filter(|l| {
                    serde_json::from_str::<Value>(l)
                        .ok()
                        .and_then(|v| v.get("iteration").and_then(Value::as_u64))
                        .is_some_and(|it| (it as usize) < resume_from)
                })
                .collect();
            let mut out = kept.join("\n");
            if !out.is_empty() {
                out.push('\n');
            }
            crate::io::write_atomic(path, out.as_bytes())?;
            kept.len()
        } else {
            0
        };
        let _ = kept;
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|e| Error::io(path, e))?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
        })
    }

    /// Appends one record.
    pub fn write(&mut self, record: &Map<String, Value>) -> Result<()> {
        let mut line = serde_json::to_string(record)
            .map_err(|e| Error::invalid("metrics record", e.to_string()))?;
        line.push('\n');
        self.file
            .write_all(line.as_bytes())
            .and_then(|_| self.file.flush())
            .map_err(|e| Error::io(&self.path, e))
    }
}

/// Reads every record of a JSON-lines file (skipping lines that do not parse).
pub fn read_records(path: &Path) -> Result<Vec<Map<String, Value>>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    Ok(text
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter_map(|v| v.as_object().cloned())
        .collect())
}

/// The series `(iteration, value)` of `key` in `records`.
pub fn series(records: &[Map<String, Value>], key: &str) -> Vec<(f64, f64)> {
    records
        .iter()
        .filter_map(|r| {
            let x = r.get("iteration")?.as_f64()?;
            let y = r.get(key)?.as_f64()?;
            y.is_finite().then_some((x, y))
        })
        .collect()
}
