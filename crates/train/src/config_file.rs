//! The three ways a config is read, written once for every config type: a file from
//! anyone, TOML built by the caller's own code, and the resolved `config.toml` of a run.
//! They differ only in how paths are treated ([`PathMode`]).

use std::path::Path;

use crate::TrainError;
use crate::model_config::{PathMode, read_config};

/// A config type that parses TOML given how its paths are taken; the reading around it
/// comes with the trait.
pub(crate) trait ConfigFile: Sized {
    /// Parses, resolves and validates `text`, read from (or named) `path`.
    fn parse(text: &str, path: &Path, mode: PathMode) -> Result<Self, TrainError>;

    /// Reads a config file, which may come from anyone: its `run.out_dir` must stay below
    /// the file's folder.
    fn read_file(path: &Path) -> Result<Self, TrainError> {
        let text = read_config(path)?;
        Self::parse(&text, path, PathMode::File)
    }

    /// Parses TOML built by the caller's own code (`run.out_dir` taken as given).
    fn read_toml(text: &str, path: &Path) -> Result<Self, TrainError> {
        Self::parse(text, path, PathMode::Code)
    }

    /// Reads the resolved `config.toml` of a run directory, paths as written.
    fn read_run(run_dir: &Path) -> Result<Self, TrainError> {
        let path = run_dir.join("config.toml");
        let text = read_config(&path)?;
        Self::parse(&text, &path, PathMode::Resolved)
    }
}
