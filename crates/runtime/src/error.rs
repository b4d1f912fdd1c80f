use std::path::PathBuf;

/// Why the runtime could not load, bake or simulate. Every variant names the file or key.
#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    /// A file could not be read or written. The IO error is part of the message and not
    /// also reported as the error's source, so a report of the whole chain (`{:#}`) says it
    /// once.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The IO error.
        error: std::io::Error,
    },
    /// The exported model is not usable (wrong file, version, corruption, architecture).
    #[error("{path}: {message}")]
    Model {
        /// The model file.
        path: PathBuf,
        /// What is wrong and what to do.
        message: String,
    },
    /// The scene file is malformed or has an impossible value; `key` is the dotted path.
    #[error("{path}: {message}")]
    Scene {
        /// The scene file.
        path: PathBuf,
        /// Names the key and the problem.
        message: String,
    },
    /// A shape could not be read or sampled.
    #[error(transparent)]
    Geometry(#[from] physskin_geom::GeomError),
    /// Baking produced unusable data (e.g. non-finite weights from the network).
    #[error("baking {object}: {message}")]
    Bake {
        /// The object's name.
        object: String,
        /// What is wrong.
        message: String,
    },
}

pub(crate) fn io_err(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> RuntimeError {
    let path = path.into();
    move |error| RuntimeError::Io { path, error }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn io_errors_say_their_cause_once() {
        // A chain report (anyhow's `{:#}`) prints the message, then each source: the cause
        // must be in one of them only ("frame 40 asked …: frame 40 asked …" before).
        let cause = std::io::Error::new(std::io::ErrorKind::InvalidData, "frame 40 asked");
        let e = io_err("sheet.png")(cause);
        assert!(std::error::Error::source(&e).is_none());
        assert_eq!(e.to_string(), "sheet.png: frame 40 asked");
    }
}
