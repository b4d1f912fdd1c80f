//! How thick a solid is: the diameter of the largest ball inside it, from its interior
//! samples' distances to its surface. For a rod or a plate it is the rod's or the plate's
//! thickness whatever way the part lies, where the bounding box's thinnest side is only an
//! upper bound: a bar twisted a half turn about its axis has a bounding box as wide as the
//! bar, not as thick, and a plate laid diagonally one as large as its sides.

use parry3d_f64::math::Point;
use parry3d_f64::query::PointQuery;
use rayon::prelude::*;

use crate::{InteriorSamples, TriMesh};

/// 2 × the largest distance from an interior sample to the surface: the largest inscribed
/// ball's diameter to within the samples' spacing (from below). `None` where the mesh has no
/// triangle parry can index or no sample lies off its surface.
pub fn inscribed_diameter(mesh: &TriMesh, interior: &InteriorSamples) -> Option<f64> {
    let vertices = mesh.vertices.iter().map(|v| Point::from(*v)).collect();
    let surface = parry3d_f64::shape::TriMesh::new(vertices, mesh.faces.clone()).ok()?;
    let radius = interior
        .points
        .par_iter()
        .map(|p| {
            let p = Point::from(*p);
            (surface.project_local_point(&p, false).point - p).norm()
        })
        .reduce(|| 0.0, f64::max);
    (radius > 0.0 && radius.is_finite()).then_some(2.0 * radius)
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;
    use crate::{ProceduralKind, ProceduralShape, Vec3, sample_interior};

    #[test]
    fn a_bar_is_as_thick_as_its_thin_side_however_it_lies() {
        let bar = ProceduralShape::new(ProceduralKind::Box, [0.8, 0.1, 0.05]).mesh();
        let turned = bar.map_vertices(|v| {
            // 45° about the long axis: the bounding box grows to 0.106 × 0.106.
            let (c, s) = (std::f64::consts::FRAC_1_SQRT_2, std::f64::consts::FRAC_1_SQRT_2);
            Vec3::new(v.x, c * v.y - s * v.z, s * v.y + c * v.z)
        });
        for (name, mesh) in [("bar", &bar), ("turned", &turned)] {
            let interior = sample_interior(mesh, 96, Path::new(name)).unwrap();
            let d = inscribed_diameter(mesh, &interior).unwrap();
            // From below, within a sample spacing (0.8 / 96 ≈ 0.008) of the 0.05 side.
            assert!((0.04..=0.05 + 1e-9).contains(&d), "{name}: {d}");
        }
        let (lo, hi) = turned.bounds();
        assert!((hi - lo).min() > 0.1, "the turned bar's box hides its thickness");
    }

    #[test]
    fn a_ball_is_as_thick_as_its_diameter() {
        let ball = ProceduralShape::new(ProceduralKind::Sphere, [0.3; 3]).mesh();
        let interior = sample_interior(&ball, 32, Path::new("ball")).unwrap();
        let d = inscribed_diameter(&ball, &interior).unwrap();
        assert!((0.5..=0.6 + 1e-9).contains(&d), "{d}");
    }
}
