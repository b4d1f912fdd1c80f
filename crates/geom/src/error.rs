use std::path::PathBuf;

/// Errors from reading, validating or sampling geometry. Every variant names the file (where
/// there is one) and what is wrong, so a user can fix the input.
#[derive(Debug, thiserror::Error)]
pub enum GeomError {
    /// The file could not be read or written at all (missing, permissions, disk full).
    #[error("{path}: {error}")]
    Io {
        /// The file that failed.
        path: PathBuf,
        /// The underlying IO error.
        /// Not an error `source`: the message already says it, and a chain report
        /// (anyhow's `{:#}`) would say it twice.
        error: std::io::Error,
    },
    /// A line of a text format could not be parsed.
    #[error("{path}:{line}: {message}")]
    Parse {
        /// The file being parsed.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What was wrong on that line.
        message: String,
    },
    /// The file parsed but the geometry cannot be used (no faces, NaN, zero size, ...).
    #[error("{path}: {message}")]
    Invalid {
        /// The file (or a description of the source) holding the geometry.
        path: PathBuf,
        /// What is wrong and, where possible, what to do.
        message: String,
    },
}

impl GeomError {
    pub(crate) fn invalid(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        GeomError::Invalid { path: path.into(), message: message.into() }
    }
}
