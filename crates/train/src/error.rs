use std::path::PathBuf;

/// Why a training run or an export could not proceed. Variants name the file or key.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A config file could not be read or parsed (syntax, unknown key, wrong type).
    #[error("{path}: {message}")]
    Config {
        /// The config file.
        path: PathBuf,
        /// toml's message, which names the key and its line.
        message: String,
    },
    /// A config value is out of range; `key` is the dotted key path.
    #[error("{path}: {key} = {value}: {reason}")]
    Value {
        /// The config file.
        path: PathBuf,
        /// Dotted key path, e.g. `train.steps`.
        key: String,
        /// The offending value.
        value: String,
        /// What is allowed.
        reason: String,
    },
    /// A training shape could not be loaded.
    #[error(transparent)]
    Geometry(#[from] physskin_geom::GeomError),
    /// The data directory holds too few shapes.
    #[error("{path}: {message}")]
    Data {
        /// The data directory.
        path: PathBuf,
        /// What is missing and how to make it.
        message: String,
    },
    /// Reading or writing run files failed.
    #[error("{path}: {error}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The IO error.
        /// Not an error `source`: the message already says it, and a chain report
        /// (anyhow's `{:#}`) would say it twice.
        error: std::io::Error,
    },
    /// A checkpoint could not be written, found or loaded.
    #[error("{path}: {message}")]
    Checkpoint {
        /// The checkpoint or run directory.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The ranks of a distributed run disagree (config, parameters), or one of them failed
    /// where all must succeed; every rank returns the same error.
    #[error("{message}")]
    Ranks {
        /// Which ranks, which key or file, and what to do.
        message: String,
    },
    /// The losses stopped being finite.
    #[error("training diverged at step {step}: {message}")]
    Diverged {
        /// Optimiser step.
        step: usize,
        /// Which loss and what value.
        message: String,
    },
}

pub(crate) fn io_err(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> TrainError {
    let path = path.into();
    move |source| TrainError::Io { path, error: source }
}
