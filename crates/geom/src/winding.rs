//! Generalised winding numbers (Jacobson et al. 2013): w(p) = Σ_f Ω_f(p) / 4π, which is 1
//! inside and 0 outside a closed oriented mesh and degrades gracefully (≈ 0.5 across holes)
//! for open, multi-part or non-manifold ones. Exact O(faces) per query; the hierarchical
//! approximation of Barill et al. 2018 is the upgrade for large meshes.

use rayon::prelude::*;

use crate::{TriMesh, Vec3};

/// The winding number of `mesh` at each query point, in parallel over queries.
pub fn winding_numbers(mesh: &TriMesh, queries: &[Vec3]) -> Vec<f64> {
    let tris: Vec<[Vec3; 3]> = (0..mesh.faces.len()).map(|f| mesh.corners(f)).collect();
    queries
        .par_iter()
        .map(|p| {
            let total: f64 = tris.iter().map(|t| solid_angle(t, p)).sum();
            total / (4.0 * std::f64::consts::PI)
        })
        .collect()
}

/// Signed solid angle of triangle `t` seen from `p` (Van Oosterom & Strackee 1983).
fn solid_angle(t: &[Vec3; 3], p: &Vec3) -> f64 {
    let a = t[0] - p;
    let b = t[1] - p;
    let c = t[2] - p;
    let (la, lb, lc) = (a.norm(), b.norm(), c.norm());
    let num = a.dot(&b.cross(&c));
    let den = la * lb * lc + a.dot(&b) * lc + b.dot(&c) * la + c.dot(&a) * lb;
    2.0 * num.atan2(den)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ProceduralKind, ProceduralShape};

    #[test]
    fn inside_one_outside_zero_open_half() {
        let m = ProceduralShape::new(ProceduralKind::Sphere, [1.0, 1.0, 1.0]).mesh();
        let w = winding_numbers(&m, &[Vec3::zeros(), Vec3::new(2.0, 0.3, 0.0)]);
        assert!((w[0] - 1.0).abs() < 1e-9, "{w:?}");
        assert!(w[1].abs() < 1e-9, "{w:?}");
        // Remove the upper half of the triangles: the centre sees about half a sphere.
        let mut open = m.clone();
        open.faces.retain(|f| {
            let c =
                (m.vertices[f[0] as usize] + m.vertices[f[1] as usize] + m.vertices[f[2] as usize])
                    / 3.0;
            c.y < 0.0
        });
        let w = winding_numbers(&open, &[Vec3::zeros()]);
        assert!((w[0] - 0.5).abs() < 0.05, "{w:?}");
    }
}
