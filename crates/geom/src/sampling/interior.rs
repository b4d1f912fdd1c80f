//! Samples inside a closed mesh: the centres of a regular grid's cells whose winding
//! number says inside, each with its share of the volume.

use std::path::Path;

use super::InteriorSamples;
use crate::{GeomError, TriMesh, Vec3, winding_numbers};

/// Winding-number threshold for "inside". Points exactly on a surface have |w| = 1/2, so a
/// hair above it keeps grid centres that happen to lie on a sheet from counting as volume.
const INSIDE: f64 = 0.5 + 1e-9;

/// Cell centres of a regular grid over the bounding box whose |winding number| is ≥ 0.5,
/// each with an equal share of the volume (the exact volume for closed meshes)
/// (the absolute value, so a mesh with consistently inverted faces still has an inside;
/// see `INSIDE`).
/// `resolution` cells span the longest side; thin shapes get a finer grid until at least 64
/// cells are inside (up to 4× finer), else this is an error naming `source`.
pub fn sample_interior(
    mesh: &TriMesh,
    resolution: usize,
    source: &Path,
) -> Result<InteriorSamples, GeomError> {
    let (lo, hi) = mesh.bounds();
    let extent = hi - lo;
    for refine in [1usize, 2, 4] {
        let res = resolution.max(2) * refine;
        let h = extent.max() / res as f64;
        let dims = extent.map(|e| grid_cells(e, h));
        let origin = 0.5 * (lo + hi) - 0.5 * h * dims.map(|d| d as f64);
        let mut queries = Vec::with_capacity(dims.x * dims.y * dims.z);
        for i in 0..dims.x {
            for j in 0..dims.y {
                for k in 0..dims.z {
                    queries.push(
                        origin + h * Vec3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5),
                    );
                }
            }
        }
        let w = winding_numbers(mesh, &queries);
        let points: Vec<Vec3> =
            queries.into_iter().zip(&w).filter(|(_, w)| w.abs() > INSIDE).map(|(p, _)| p).collect();
        if points.len() >= 64 || refine == 4 && !points.is_empty() {
            let mut cell = h * h * h;
            // A closed mesh knows its volume exactly (divergence theorem); rescale the cells
            // to it when the grid is merely coarse (within 10 %). A larger gap means
            // overlapping parts, whose doubly counted volume must not leak in.
            let grid = cell * points.len() as f64;
            if mesh.is_watertight() {
                let exact = mesh.signed_volume().abs();
                if (grid - exact).abs() < 0.1 * exact {
                    cell *= exact / grid;
                }
            }
            return Ok(InteriorSamples { volumes: vec![cell; points.len()], points });
        }
    }
    Err(GeomError::invalid(
        source,
        "the mesh encloses no volume (no grid point has |winding number| ≥ 0.5); \
         is it a single open sheet? Close it or give it thickness",
    ))
}

/// Cells of side `h` that cover an extent `e`: ⌈e/h⌉, except that a ratio within round-off
/// of a whole number counts as that number. 0.25 / (2/24) evaluates to 3.0000000000000004;
/// a plain ceiling then adds a fourth row whose centres lie exactly on the two faces, where
/// the winding number is ½ ± round-off, and the volume and second moment come out too large.
pub fn grid_cells(e: f64, h: f64) -> usize {
    let ratio = e / h;
    let whole = ratio.round();
    let cells = if (ratio - whole).abs() <= 1e-9 * whole.max(1.0) { whole } else { ratio.ceil() };
    (cells as usize).max(1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ProceduralKind, ProceduralShape};

    #[test]
    fn interior_volumes_match_analytic_volumes_within_two_percent() {
        use std::f64::consts::PI;
        // Fine tessellations, so the polygonal error of the meshes stays well below 2 %.
        let profile: Vec<(f64, f64)> = (0..=64)
            .map(|i| {
                let t = -PI / 2.0 + PI * i as f64 / 64.0;
                (0.5 * t.cos(), 0.5 * t.sin())
            })
            .collect();
        let sphere = crate::primitives::revolve(&profile, 128);
        let torus = crate::primitives::torus_mesh(0.3, 0.1, 128, 64);
        let cube = ProceduralShape::new(ProceduralKind::Box, [0.6, 0.4, 0.5]).mesh();
        for (name, mesh, exact) in [
            ("sphere", sphere, 4.0 / 3.0 * PI * 0.125),
            ("torus", torus, 2.0 * PI * PI * 0.3 * 0.01),
            ("box", cube, 0.6 * 0.4 * 0.5),
        ] {
            let s = sample_interior(&mesh, 32, Path::new(name)).unwrap();
            let rel = (s.total_volume() - exact).abs() / exact;
            assert!(
                rel < 0.02,
                "{name}: sampled {} vs analytic {exact} ({:.2} %)",
                s.total_volume(),
                100.0 * rel
            );
        }
    }

    #[test]
    fn boxes_of_whole_cells_get_their_exact_volume_and_second_moment() {
        // The sides are whole numbers of cells at each resolution (the longest side has
        // `res` cells), at offsets that make e/h come out a hair above or below the whole
        // number in floating point. The midpoint rule's second moment is low by 1/n² for n
        // cells across a side, so every side has at least 8.
        let cases = [
            ([2.0, 2.0 / 3.0, 1.0], 24usize),
            ([2.0, 2.0 / 3.0, 1.0], 48),
            ([2.0, 0.25, 0.25], 64),
            ([0.8, 0.1, 0.1], 64), // the accuracy study's beam, in metres
            ([0.3, 0.6, 0.45], 40),
        ];
        for (dims, res) in cases {
            for offset in [[0.0, 0.0, 0.0], [0.37, -1.3, 2.9], [1e3, 0.1, -7.7]] {
                let mut m = ProceduralShape::new(ProceduralKind::Box, dims).mesh();
                m.vertices.iter_mut().for_each(|v| *v += Vec3::from(offset));
                let s = sample_interior(&m, res, Path::new("box")).unwrap();
                let exact = dims[0] * dims[1] * dims[2];
                let v = s.total_volume();
                assert!((v - exact).abs() < 1e-9 * exact, "res {res} {offset:?}: {v} vs {exact}");
                // No rescaling hid a wrong count: the cells alone give the volume.
                let h = dims.iter().copied().fold(0.0, f64::max) / res as f64;
                let cells = dims.map(|d| (d / h).round() as usize);
                assert_eq!(s.points.len(), cells[0] * cells[1] * cells[2], "res {res} {offset:?}");
                for axis in 0..3 {
                    let c = offset[axis];
                    let second: f64 = s
                        .points
                        .iter()
                        .zip(&s.volumes)
                        .map(|(p, w)| w * (p[axis] - c).powi(2))
                        .sum();
                    let exact2 = exact * dims[axis] * dims[axis] / 12.0;
                    let rel = (second - exact2).abs() / exact2;
                    assert!(rel < 0.02, "res {res} {offset:?} axis {axis}: {:.2} %", 100.0 * rel);
                }
            }
        }
    }

    #[test]
    fn grid_cells_forgives_round_off_only() {
        assert_eq!(grid_cells(0.25, 2.0 / 24.0), 3);
        assert_eq!(grid_cells(0.6000000000000001, 0.2), 3);
        assert_eq!(grid_cells(0.61, 0.2), 4);
        assert_eq!(grid_cells(0.59, 0.2), 3);
        assert_eq!(grid_cells(0.0, 0.2), 1);
    }

    #[test]
    fn interior_volume_matches_sphere() {
        let m = ProceduralShape::new(ProceduralKind::Sphere, [1.0, 1.0, 1.0]).mesh();
        let s = sample_interior(&m, 24, Path::new("sphere")).unwrap();
        let exact = m.signed_volume();
        let rel = (s.total_volume() - exact).abs() / exact;
        assert!(rel < 0.03, "grid volume {} vs mesh volume {exact}", s.total_volume());
    }

    #[test]
    fn inverted_orientation_still_has_an_inside() {
        let mut m = ProceduralShape::new(ProceduralKind::Sphere, [1.0, 1.0, 1.0]).mesh();
        m.faces.iter_mut().for_each(|f| f.swap(1, 2));
        let s = sample_interior(&m, 12, Path::new("inverted")).unwrap();
        assert!(s.total_volume() > 3.5, "{}", s.total_volume());
    }

    #[test]
    fn open_sheet_is_refused_with_a_reason() {
        let m = TriMesh {
            vertices: vec![
                Vec3::new(0.0, 0.0, 0.0),
                Vec3::new(1.0, 0.0, 0.3),
                Vec3::new(0.0, 1.0, 0.7),
            ],
            faces: vec![[0, 1, 2]],
        };
        let e = sample_interior(&m, 8, Path::new("sheet.obj")).unwrap_err().to_string();
        assert!(e.contains("sheet.obj") && e.contains("encloses no volume"), "{e}");
    }

    #[test]
    fn thin_plate_gets_refined_grid() {
        let m = ProceduralShape::new(ProceduralKind::Plate, [1.0, 0.02, 1.0]).mesh();
        let s = sample_interior(&m, 16, Path::new("plate")).unwrap();
        assert!(s.points.len() >= 64, "{}", s.points.len());
    }
}
