//! A path in a scene: named by the file (taken from the file's folder) or given by the
//! caller (a command-line override, taken as given).

use std::path::{Path, PathBuf};

use physskin_geom::io::paths::resolve_input;
use serde::Deserialize;

/// Who named a path, which decides how it is resolved.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(from = "PathBuf")]
pub(crate) enum NamedPath {
    /// Written in the scene file: relative to the file's folder.
    InFile(PathBuf),
    /// Given by the caller (an override): used as given.
    Given(PathBuf),
}

impl Default for NamedPath {
    fn default() -> Self {
        NamedPath::InFile(PathBuf::new())
    }
}

impl From<PathBuf> for NamedPath {
    fn from(p: PathBuf) -> Self {
        NamedPath::InFile(p)
    }
}

impl NamedPath {
    /// The path to use for the scene file `scene` (an input).
    pub(crate) fn resolve(&self, scene: &Path) -> PathBuf {
        match self {
            NamedPath::InFile(p) => resolve_input(scene, p),
            NamedPath::Given(p) => p.clone(),
        }
    }
}
