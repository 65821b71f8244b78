//! The library's error type.
//!
//! Every error that comes from user input names the file (or argument), the field, and what was
//! expected, so a user can fix the input without reading the source.

use std::path::{Path, PathBuf};

/// Result alias used throughout the library.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Errors raised by the pica library.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An operating-system level I/O failure on a named file.
    #[error("{}: {error}", path.display())]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    /// A file was read but its content is not of the expected form.
    #[error("{}: {field}: {expected}", path.display())]
    Format {
        path: PathBuf,
        /// The array, key, column or element that is wrong.
        field: String,
        /// What was expected, and what was found.
        expected: String,
    },
    /// A configuration file or `--set` override is invalid.
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// An in-memory argument is invalid (shapes, ranges, indices).
    #[error("invalid {what}: {why}")]
    Invalid { what: String, why: String },
    /// The requested compute backend cannot be used.
    #[error("backend: {0}")]
    Backend(String),
}

impl Error {
    /// An I/O error on `path`.
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.as_ref().to_path_buf(),
            error: source,
        }
    }

    /// A content error in `path`: `field` is not `expected`.
    pub fn format(
        path: impl AsRef<Path>,
        field: impl Into<String>,
        expected: impl Into<String>,
    ) -> Self {
        Error::Format {
            path: path.as_ref().to_path_buf(),
            field: field.into(),
            expected: expected.into(),
        }
    }

    /// An invalid in-memory argument.
    pub fn invalid(what: impl Into<String>, why: impl Into<String>) -> Self {
        Error::Invalid {
            what: what.into(),
            why: why.into(),
        }
    }
}
