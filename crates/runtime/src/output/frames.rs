//! Per-frame files (OBJ / PLY meshes, point clouds, 3DGS splats) and the per-step CSV.

use std::io::Write;
use std::path::{Path, PathBuf};

use physskin_geom::{PlyData, PlyScalar, write_obj_positions, write_ply};

use crate::RuntimeError;
use crate::error::io_err;

/// Writes per-frame files into one directory and one `frames.csv` row per object and
/// frame.
pub struct FrameWriter {
    dir: PathBuf,
    csv: std::io::BufWriter<std::fs::File>,
    csv_path: PathBuf,
}

impl FrameWriter {
    /// Creates `dir` and `frames.csv` with one energy column per effect name.
    pub fn create(dir: &Path, effect_names: &[&str]) -> Result<FrameWriter, RuntimeError> {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        let csv_path = dir.join("frames.csv");
        let file = std::fs::File::create(&csv_path).map_err(io_err(&csv_path))?;
        let mut csv = std::io::BufWriter::new(file);
        let effects: String = effect_names.iter().map(|n| format!(",{n}_j")).collect();
        writeln!(
            csv,
            "frame,time_s,object,status,newton_iterations,residual,kinetic_j,elastic_j{effects},total_j,contact_queries,substeps,min_height_m,step_ms,assemble_ms,solve_ms,line_search_ms"
        )
        .map_err(io_err(&csv_path))?;
        Ok(FrameWriter { dir: dir.to_path_buf(), csv, csv_path })
    }

    /// The output directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// `<name>_NNNN.<ext>` in the output directory.
    pub fn frame_path(&self, name: &str, frame: usize, ext: &str) -> PathBuf {
        self.dir.join(format!("{name}_{frame:04}.{ext}"))
    }

    /// Writes an OBJ of one object at one frame (positions already in file units).
    pub fn write_obj(
        &self,
        name: &str,
        frame: usize,
        positions: &[[f64; 3]],
        faces: &[[u32; 3]],
    ) -> Result<PathBuf, RuntimeError> {
        let path = self.frame_path(name, frame, "obj");
        write_obj_positions(&path, positions.iter().copied(), faces)?;
        Ok(path)
    }

    /// Writes a binary PLY (mesh, or point cloud without faces) of one object at one frame.
    pub fn write_ply(
        &self,
        name: &str,
        frame: usize,
        positions: &[[f64; 3]],
        faces: &[[u32; 3]],
    ) -> Result<PathBuf, RuntimeError> {
        let path = self.frame_path(name, frame, "ply");
        let data = PlyData {
            vertex_properties: ["x", "y", "z"]
                .iter()
                .map(|n| (n.to_string(), PlyScalar::F32))
                .collect(),
            vertex_values: positions.iter().flatten().copied().collect(),
            faces: faces.iter().map(|f| f.to_vec()).collect(),
        };
        write_ply(&path, &data)?;
        Ok(path)
    }

    /// Appends one CSV row (already formatted, without newline) and flushes it.
    pub fn write_row(&mut self, row: &str) -> Result<(), RuntimeError> {
        writeln!(self.csv, "{row}").and_then(|_| self.csv.flush()).map_err(io_err(&self.csv_path))
    }
}
