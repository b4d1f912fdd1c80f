use std::io::Write;
use std::path::{Path, PathBuf};

use physskin_geom::write_obj_positions;

use crate::RuntimeError;
use crate::error::io_err;

/// Writes one OBJ per object and frame (`<name>_NNNN.obj`, in the object's file units) and
/// one `frames.csv` row per object and frame.
pub struct FrameWriter {
    dir: PathBuf,
    csv: std::io::BufWriter<std::fs::File>,
    csv_path: PathBuf,
}

impl FrameWriter {
    /// Creates `dir` and `frames.csv` with the given energy columns (one per effect).
    pub fn create(dir: &Path, effect_names: &[&str]) -> Result<FrameWriter, RuntimeError> {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        let csv_path = dir.join("frames.csv");
        let file = std::fs::File::create(&csv_path).map_err(io_err(&csv_path))?;
        let mut csv = std::io::BufWriter::new(file);
        let effects: String = effect_names.iter().map(|n| format!(",{n}_j")).collect();
        writeln!(
            csv,
            "frame,time_s,object,status,newton_iterations,residual,kinetic_j,elastic_j{effects},total_j,min_height_m,step_ms,assemble_ms,solve_ms,line_search_ms"
        )
        .map_err(io_err(&csv_path))?;
        Ok(FrameWriter { dir: dir.to_path_buf(), csv, csv_path })
    }

    /// Writes the surface of one object at one frame; `units` is metres per file unit.
    pub fn write_surface(
        &self,
        name: &str,
        frame: usize,
        positions: &[[f64; 3]],
        faces: &[[u32; 3]],
        units: f64,
    ) -> Result<PathBuf, RuntimeError> {
        let path = self.dir.join(format!("{name}_{frame:04}.obj"));
        write_obj_positions(&path, positions.iter().map(|p| p.map(|c| c / units)), faces)?;
        Ok(path)
    }

    /// Appends one CSV row (already formatted, without newline) and flushes it.
    pub fn write_row(&mut self, row: &str) -> Result<(), RuntimeError> {
        writeln!(self.csv, "{row}").and_then(|_| self.csv.flush()).map_err(io_err(&self.csv_path))
    }
}
