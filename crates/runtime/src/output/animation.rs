use std::path::Path;

use crate::RuntimeError;

/// One object's triangle surface over a simulation, the common input of every animated output
/// (glTF, USD, PNG previews), so each writer needs no knowledge of the simulator.
///
/// Positions are already in output units (the input file's own units); frame 0 is the rest
/// (initial) pose and every frame has one position per vertex.
#[derive(Debug, Clone, PartialEq)]
pub struct AnimatedSurface {
    /// Object name as the user gave it; writers sanitise it where a format needs to.
    pub name: String,
    /// Triangles as vertex indices, counter-clockwise seen from outside.
    pub faces: Vec<[u32; 3]>,
    /// Vertex positions per frame, in output units; `frames[0]` is the rest pose.
    pub frames: Vec<Vec<[f32; 3]>>,
}

impl AnimatedSurface {
    /// Number of vertices (that of frame 0), so writers size their buffers once.
    pub fn vertex_count(&self) -> usize {
        self.frames.first().map_or(0, Vec::len)
    }

    /// Axis-aligned bounds `(min, max)` over all frames, so a camera or a USD extent covers
    /// the whole motion; `None` when there is no vertex.
    pub fn bounds(&self) -> Option<([f32; 3], [f32; 3])> {
        bounds_of(self.frames.iter().flatten())
    }

    /// Bounds `(min, max)` over every frame of every surface, to frame a whole scene at once;
    /// `None` when there is no vertex at all.
    pub fn bounds_of_all(surfaces: &[AnimatedSurface]) -> Option<([f32; 3], [f32; 3])> {
        bounds_of(surfaces.iter().flat_map(|s| s.frames.iter().flatten()))
    }

    /// Checks what every writer relies on: at least one frame, vertex and face; the same
    /// vertex count in every frame; face indices in range; finite positions. `path` is the
    /// file about to be written, named in the error (`RuntimeError::Io`, `InvalidData`).
    pub fn validate(&self, path: &Path) -> Result<(), RuntimeError> {
        let n = self.vertex_count();
        let fail = |message: String| invalid(path, format!("surface '{}': {message}", self.name));
        if self.frames.is_empty() {
            return Err(fail("has no frame".into()));
        }
        if n == 0 {
            return Err(fail("has no vertex".into()));
        }
        if self.faces.is_empty() {
            return Err(fail("has no face".into()));
        }
        if u32::try_from(n).is_err() {
            return Err(fail(format!("has {n} vertices, more than 32-bit indices address")));
        }
        for (f, frame) in self.frames.iter().enumerate() {
            if frame.len() != n {
                return Err(fail(format!(
                    "frame {f} has {} vertices, frame 0 has {n}",
                    frame.len()
                )));
            }
            if let Some(v) = frame.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
                return Err(fail(format!("frame {f}, vertex {v} is not finite: {:?}", frame[v])));
            }
        }
        if let Some((t, face)) =
            self.faces.iter().enumerate().find(|(_, f)| f.iter().any(|&i| i as usize >= n))
        {
            return Err(fail(format!("face {t} {face:?} indexes past the {n} vertices")));
        }
        Ok(())
    }
}

/// Validates every surface and that they share one frame count (one timeline per file);
/// returns that frame count.
pub(crate) fn validate_scene(
    path: &Path,
    surfaces: &[AnimatedSurface],
) -> Result<usize, RuntimeError> {
    let Some(first) = surfaces.first() else {
        return Err(invalid(path, "no surface to write".into()));
    };
    for s in surfaces {
        s.validate(path)?;
        if s.frames.len() != first.frames.len() {
            return Err(invalid(
                path,
                format!(
                    "surface '{}' has {} frames, surface '{}' has {}; all must share one timeline",
                    s.name,
                    s.frames.len(),
                    first.name,
                    first.frames.len()
                ),
            ));
        }
    }
    Ok(first.frames.len())
}

/// Rejects a frame rate that would make times non-finite or non-increasing.
pub(crate) fn validate_fps(path: &Path, fps: f64) -> Result<(), RuntimeError> {
    if !(fps > 0.0) || !fps.is_finite() {
        return Err(invalid(path, format!("frames per second must be finite and > 0, got {fps}")));
    }
    Ok(())
}

/// The house way to report bad data about a file without a new error variant.
pub(crate) fn invalid(path: &Path, message: String) -> RuntimeError {
    RuntimeError::Io {
        path: path.to_path_buf(),
        error: std::io::Error::new(std::io::ErrorKind::InvalidData, message),
    }
}

/// Bounds `(min, max)` of any points; `None` when there is none.
pub(crate) fn bounds_of<'a>(
    points: impl Iterator<Item = &'a [f32; 3]>,
) -> Option<([f32; 3], [f32; 3])> {
    let mut out: Option<([f32; 3], [f32; 3])> = None;
    for p in points {
        let (lo, hi) = out.get_or_insert((*p, *p));
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    out
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A unit tetrahedron sliding along +x and rising, `frames` frames; shared by the writers'
    /// tests.
    pub(crate) fn moving_tetrahedron(name: &str, frames: usize) -> AnimatedSurface {
        let rest = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        AnimatedSurface {
            name: name.into(),
            faces: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
            frames: (0..frames)
                .map(|f| {
                    let t = f as f32;
                    rest.iter().map(|p| [p[0] + 0.5 * t, p[1] + 0.25 * t * t, p[2]]).collect()
                })
                .collect(),
        }
    }

    #[test]
    fn bounds_cover_all_frames() {
        let s = moving_tetrahedron("t", 3);
        let (lo, hi) = s.bounds().unwrap();
        assert_eq!(lo, [0.0, 0.0, 0.0]);
        assert_eq!(hi, [2.0, 2.0, 1.0]);
        let two = [s.clone(), moving_tetrahedron("u", 5)];
        assert_eq!(AnimatedSurface::bounds_of_all(&two).unwrap().1, [3.0, 5.0, 1.0]);
    }

    #[test]
    fn validation_names_the_problem() {
        let p = Path::new("out.glb");
        let good = moving_tetrahedron("t", 3);
        good.validate(p).unwrap();
        let mut s = good.clone();
        s.frames[2].pop();
        let e = s.validate(p).unwrap_err().to_string();
        assert!(e.contains("out.glb") && e.contains("frame 2 has 3 vertices"), "{e}");
        let mut s = good.clone();
        s.faces[1] = [0, 1, 4];
        assert!(s.validate(p).unwrap_err().to_string().contains("face 1"));
        let mut s = good.clone();
        s.frames[1][2][1] = f32::NAN;
        assert!(s.validate(p).unwrap_err().to_string().contains("not finite"));
        let e = validate_scene(p, &[good.clone(), moving_tetrahedron("u", 4)]).unwrap_err();
        assert!(e.to_string().contains("one timeline"), "{e}");
        assert_eq!(validate_scene(p, &[good]).unwrap(), 3);
        assert!(validate_fps(p, 0.0).is_err() && validate_fps(p, f64::NAN).is_err());
    }
}
