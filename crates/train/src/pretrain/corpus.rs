//! The prepared corpus pre-training reads: `index.tsv` and its `.samples` files, split
//! into training and validation shapes.

use std::path::PathBuf;

use physskin_geom::{PreparedShape, decode_prepared};

use crate::error::io_err;
use crate::{PretrainData, TrainError};

/// A prepared shape with its name.
pub(super) struct Entry {
    /// The samples file's stem.
    pub name: String,
    /// Surface samples and occupancy queries with labels.
    pub shape: PreparedShape,
}

/// Reads `index.tsv` of a prepared directory; returns (train, validation) shapes.
pub(super) fn load_prepared(data: &PretrainData) -> Result<(Vec<Entry>, Vec<Entry>), TrainError> {
    let index = data.prepared.join("index.tsv");
    let text = std::fs::read_to_string(&index).map_err(|e| TrainError::Data {
        path: data.prepared.clone(),
        message: format!("cannot read index.tsv ({e}); make it with `physskin data prepare --manifest <manifest.tsv> --out {}`", data.prepared.display()),
    })?;
    let (mut train, mut val) = (Vec::new(), Vec::new());
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split('\t').collect();
        if f.len() < 4 || f[2].is_empty() {
            continue; // a shape that failed to prepare; index.tsv says why
        }
        // The samples sit beside index.tsv (prepare writes them there); the path as written
        // is relative to wherever prepare ran, so another working directory or a moved
        // folder would miss it.
        let written = PathBuf::from(f[2]);
        let path = written
            .file_name()
            .map(|n| data.prepared.join(n))
            .filter(|p| p.is_file())
            .unwrap_or(written);
        let bytes = std::fs::read(&path).map_err(io_err(&path))?;
        let (shape, _, _) = decode_prepared(&bytes, &path)?;
        let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        if f[1] == "train" {
            train.push(Entry { name, shape });
        } else {
            val.push(Entry { name, shape });
        }
    }
    if data.max_shapes > 0 {
        train.truncate(data.max_shapes);
    }
    if train.is_empty() {
        return Err(TrainError::Data {
            path: index,
            message: "no prepared training shapes (split = train)".into(),
        });
    }
    if val.is_empty() {
        // No val split: hold out the last training shape rather than report nothing.
        val.extend(train.pop());
        if train.is_empty() {
            return Err(TrainError::Data {
                path: index,
                message: "need at least two prepared shapes".into(),
            });
        }
    }
    Ok((train, val))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_prepared_folder_is_read_from_anywhere_and_after_a_move() {
        let dir = physskin_testkit::temp_dir("prepared-move");
        let shapes = dir.join("shapes");
        physskin_geom::write_procedural_corpus(&shapes, 3, 1).unwrap();
        let first = dir.join("prepared");
        let prep = physskin_geom::PrepareConfig { occupancy_points: 50, ..Default::default() };
        physskin_geom::prepare_corpus(&shapes.join("manifest.tsv"), &first, &prep, &|_, _, _| {})
            .unwrap();
        let moved = dir.join("elsewhere");
        std::fs::rename(&first, &moved).unwrap();
        let data = PretrainData { prepared: moved, max_shapes: 0 };
        let (train, val) = load_prepared(&data).unwrap();
        assert_eq!(train.len() + val.len(), 3);
        assert!(train.iter().chain(&val).all(|e| e.shape.occupancy_points.len() == 50));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
