//! Samples on the surface: area-weighted points with face normals, and points along the
//! sharp edges.

use rand::Rng;

use super::SurfaceSamples;
use crate::{TriMesh, Vec3};

/// Area-weighted random surface samples.
pub fn sample_surface(mesh: &TriMesh, count: usize, rng: &mut impl Rng) -> SurfaceSamples {
    let mut cumulative = Vec::with_capacity(mesh.faces.len());
    let mut acc = 0.0;
    for f in 0..mesh.faces.len() {
        acc += mesh.face_cross(f).norm();
        cumulative.push(acc);
    }
    let mut out = SurfaceSamples::default();
    for _ in 0..count {
        let r = rng.random::<f64>() * acc;
        let f = cumulative.partition_point(|&c| c < r).min(mesh.faces.len() - 1);
        let [a, b, c] = mesh.corners(f);
        let (mut u, mut v) = (rng.random::<f64>(), rng.random::<f64>());
        if u + v > 1.0 {
            u = 1.0 - u;
            v = 1.0 - v;
        }
        out.points.push(a + (b - a) * u + (c - a) * v);
        let n = mesh.face_cross(f);
        let len = n.norm();
        out.normals.push(if len > 0.0 { n / len } else { Vec3::zeros() });
    }
    out
}

/// Samples along sharp edges: edges shared by two faces whose normals differ by more than
/// `angle_deg` (PAPER.md §4 uses 15°), placed uniformly by length; the normal of a sample is
/// the mean of the two face normals. Empty for smooth meshes.
pub fn sample_sharp_edges(
    mesh: &TriMesh,
    count: usize,
    angle_deg: f64,
    rng: &mut impl Rng,
) -> SurfaceSamples {
    use std::collections::HashMap;
    let mut faces_of: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
    for (f, tri) in mesh.faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            faces_of.entry((a.min(b), a.max(b))).or_default().push(f);
        }
    }
    let cos_limit = angle_deg.to_radians().cos();
    let unit = |f: usize| {
        let n = mesh.face_cross(f);
        let l = n.norm();
        if l > 0.0 { n / l } else { Vec3::zeros() }
    };
    let mut edges: Vec<(Vec3, Vec3, Vec3)> = faces_of
        .iter()
        .filter(|(_, fs)| fs.len() == 2)
        .filter_map(|(&(a, b), fs)| {
            let (n0, n1) = (unit(fs[0]), unit(fs[1]));
            (n0.dot(&n1) < cos_limit).then(|| {
                let n = n0 + n1;
                let n = if n.norm() > 0.0 { n.normalize() } else { n0 };
                (mesh.vertices[a as usize], mesh.vertices[b as usize], n)
            })
        })
        .collect();
    // HashMap order is random; sort so the same mesh and seed give the same samples.
    edges.sort_by(|x, y| {
        (x.0.x, x.0.y, x.0.z, x.1.x, x.1.y, x.1.z)
            .partial_cmp(&(y.0.x, y.0.y, y.0.z, y.1.x, y.1.y, y.1.z))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let mut out = SurfaceSamples::default();
    let mut cumulative = Vec::with_capacity(edges.len());
    let mut acc = 0.0;
    for (a, b, _) in &edges {
        acc += (b - a).norm();
        cumulative.push(acc);
    }
    if edges.is_empty() || !(acc > 0.0) {
        return out;
    }
    for _ in 0..count {
        let r = rng.random::<f64>() * acc;
        let e = cumulative.partition_point(|&c| c < r).min(edges.len() - 1);
        let (a, b, n) = edges[e];
        out.points.push(a + (b - a) * rng.random::<f64>());
        out.normals.push(n);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ProceduralKind, ProceduralShape};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn surface_samples_lie_on_the_surface_with_unit_normals() {
        let m = ProceduralShape::new(ProceduralKind::Box, [2.0, 2.0, 2.0]).mesh();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let s = sample_surface(&m, 500, &mut rng);
        for (p, n) in s.points.iter().zip(&s.normals) {
            assert!((p.amax() - 1.0).abs() < 1e-9);
            assert!((n.norm() - 1.0).abs() < 1e-9);
            // Outward normal: points along the coordinate that sits on the face.
            assert!(n.dot(p) > 0.0);
        }
    }

    #[test]
    fn sharp_edges_of_a_box_but_not_of_a_sphere() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let b = ProceduralShape::new(ProceduralKind::Box, [2.0, 2.0, 2.0]).mesh();
        let s = sample_sharp_edges(&b, 300, 15.0, &mut rng);
        assert_eq!(s.points.len(), 300);
        // Every sample lies on a cube edge: two coordinates at ±1.
        for p in &s.points {
            assert!(p.iter().filter(|c| (c.abs() - 1.0).abs() < 1e-9).count() >= 2, "{p:?}");
        }
        let sphere = ProceduralShape::new(ProceduralKind::Sphere, [1.0, 1.0, 1.0]).mesh();
        assert!(sample_sharp_edges(&sphere, 300, 15.0, &mut rng).points.is_empty());
    }
}
