//! `physskin data inspect`: what a shape file holds and how physskin will treat it.

use std::fmt;
use std::path::Path;

use crate::{GeomError, Shape, occupancy_interior, read_shape, sample_interior, splat_interior};

/// A summary of a shape file.
#[derive(Debug, Clone)]
pub struct Inspection {
    /// Lines of `key: value`.
    pub lines: Vec<(String, String)>,
}

impl fmt::Display for Inspection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let w = self.lines.iter().map(|(k, _)| k.len()).max().unwrap_or(0);
        for (k, v) in &self.lines {
            writeln!(f, "{k:>w$}: {v}")?;
        }
        Ok(())
    }
}

/// Reads `path` and describes it: counts, components, watertightness, bounds, volume and
/// the inside test that applies.
pub fn inspect(path: &Path) -> Result<Inspection, GeomError> {
    let shape = read_shape(path)?;
    let mut lines = vec![
        ("file".to_string(), path.display().to_string()),
        ("holds".into(), shape.kind().into()),
    ];
    let mut add = |k: &str, v: String| lines.push((k.to_string(), v));
    let fmt3 = |v: crate::Vec3| format!("[{:.4}, {:.4}, {:.4}]", v.x, v.y, v.z);
    match shape {
        Shape::Mesh(mut m) => {
            let degenerate = m.remove_degenerate_faces();
            let (lo, hi) = m.bounds();
            let watertight = m.is_watertight();
            add("vertices", m.vertices.len().to_string());
            add("triangles", format!("{} ({degenerate} degenerate dropped)", m.faces.len()));
            add("components", m.components().to_string());
            add(
                "watertight",
                if watertight {
                    "yes (closed, consistently oriented)".into()
                } else {
                    "no (open, non-manifold or inconsistently oriented)".to_string()
                },
            );
            add("bounds", format!("{} … {}", fmt3(lo), fmt3(hi)));
            add("surface area", format!("{:.6}", m.surface_area()));
            if watertight {
                add("volume", format!("{:.6} (divergence theorem)", m.signed_volume()));
            } else {
                let grid = sample_interior(&m, 32, path).map(|s| s.total_volume());
                add(
                    "volume",
                    format!(
                        "{} (winding-number grid, 32 cells on the longest side)",
                        grid.map_or_else(|e| e.to_string(), |v| format!("{v:.6}"))
                    ),
                );
            }
            add("inside test", "generalised winding numbers (hierarchical; exact for closed meshes, ≈ ½ across holes)".into());
        }
        Shape::Points(c) => {
            let (lo, hi) = c.bounds();
            add("points", c.points.len().to_string());
            add("normals", if c.normals.is_some() { "yes".into() } else { "no".to_string() });
            add("bounds", format!("{} … {}", fmt3(lo), fmt3(hi)));
            let v = occupancy_interior(&c.points, None, 32, path).map(|s| s.total_volume());
            add(
                "volume",
                format!(
                    "{} (voxel occupancy, 32 cells)",
                    v.map_or_else(|e| e.to_string(), |v| format!("{v:.6}"))
                ),
            );
            add(
                "inside test",
                "voxel occupancy with closing (points have no surface for winding numbers)".into(),
            );
        }
        Shape::Splats(s) => {
            let centers: Vec<_> = (0..s.len()).map(|i| s.center(i)).collect();
            let (lo, hi) = centers.iter().fold(
                (crate::Vec3::repeat(f64::INFINITY), crate::Vec3::repeat(f64::NEG_INFINITY)),
                |(l, h), p| (l.inf(p), h.sup(p)),
            );
            let rest =
                s.data.vertex_properties.iter().filter(|(n, _)| n.starts_with("f_rest_")).count();
            let degree = [(0, 0), (9, 1), (24, 2), (45, 3)]
                .iter()
                .find(|(n, _)| *n == rest)
                .map_or("?".to_string(), |(_, d)| d.to_string());
            let degenerate = (0..s.len())
                .filter(|&i| s.scales(i).min() <= 0.0 || !s.scales(i).iter().all(|v| v.is_finite()))
                .count();
            add("gaussians", s.len().to_string());
            add(
                "properties",
                format!("{} (spherical-harmonics degree {degree})", s.data.vertex_properties.len()),
            );
            add("degenerate covariances", degenerate.to_string());
            add("bounds", format!("{} … {}", fmt3(lo), fmt3(hi)));
            let v = splat_interior(&s, 32, path).map(|x| x.total_volume());
            add(
                "volume",
                format!(
                    "{} (occupancy of 2σ boxes, opacity ≥ 0.05)",
                    v.map_or_else(|e| e.to_string(), |v| format!("{v:.6}"))
                ),
            );
            add("inside test", "voxel occupancy of splat extents with closing".into());
        }
    }
    Ok(Inspection { lines })
}
