use std::path::Path;

use crate::{GeomError, Vec3};

/// A triangle soup with shared vertices: the one mesh type of the project.
///
/// Nothing is assumed about closedness or orientation; consumers that need an inside test
/// use winding numbers, which tolerate open and multi-part meshes.
#[derive(Debug, Clone, PartialEq)]
pub struct TriMesh {
    /// Vertex positions, in the file's own units.
    pub vertices: Vec<Vec3>,
    /// Triangles as indices into `vertices`, counter-clockwise seen from outside when the
    /// source is oriented.
    pub faces: Vec<[u32; 3]>,
}

impl TriMesh {
    /// Checks what every later stage relies on: at least one face, every index in range,
    /// every coordinate finite, non-zero extent and non-zero total area. `source` names the
    /// file in the error.
    pub fn validate(&self, source: &Path) -> Result<(), GeomError> {
        if self.faces.is_empty() {
            return Err(GeomError::invalid(
                source,
                "the mesh has no triangles; physskin needs a surface mesh (point clouds are \
                 not supported by this reader)",
            ));
        }
        let n = self.vertices.len();
        if let Some((i, v)) =
            self.vertices.iter().enumerate().find(|(_, v)| !v.iter().all(|c| c.is_finite()))
        {
            return Err(GeomError::invalid(
                source,
                format!("vertex {} has a non-finite coordinate {:?}", i + 1, v.as_slice()),
            ));
        }
        if let Some((i, f)) =
            self.faces.iter().enumerate().find(|(_, f)| f.iter().any(|&k| k as usize >= n))
        {
            return Err(GeomError::invalid(
                source,
                format!("face {} refers to vertex {:?} but the mesh has {n} vertices", i + 1, f),
            ));
        }
        let (lo, hi) = self.bounds();
        let extent = (hi - lo).max();
        if !(extent > 0.0) {
            return Err(GeomError::invalid(
                source,
                "the mesh has zero extent (all vertices coincide)",
            ));
        }
        if !(self.surface_area() > extent * extent * 1e-12) {
            return Err(GeomError::invalid(
                source,
                "every triangle is degenerate (zero total area)",
            ));
        }
        Ok(())
    }

    /// Drops faces with a repeated vertex or zero area (they carry no surface and break
    /// normals); returns how many were dropped so callers can warn.
    pub fn remove_degenerate_faces(&mut self) -> usize {
        let before = self.faces.len();
        let vertices = &self.vertices;
        self.faces.retain(|f| {
            if f[0] == f[1] || f[1] == f[2] || f[0] == f[2] {
                return false;
            }
            let [a, b, c] = f.map(|k| vertices[k as usize]);
            (b - a).cross(&(c - a)).norm_squared() > 0.0
        });
        before - self.faces.len()
    }

    /// Connected components (faces sharing a vertex are connected).
    pub fn components(&self) -> usize {
        let mut parent: Vec<usize> = (0..self.vertices.len()).collect();
        fn find(p: &mut [usize], mut i: usize) -> usize {
            while p[i] != i {
                p[i] = p[p[i]];
                i = p[i];
            }
            i
        }
        for f in &self.faces {
            let a = find(&mut parent, f[0] as usize);
            for &k in &f[1..] {
                let b = find(&mut parent, k as usize);
                parent[b] = a;
            }
        }
        let mut roots: Vec<usize> =
            self.faces.iter().map(|f| find(&mut parent, f[0] as usize)).collect();
        roots.sort_unstable();
        roots.dedup();
        roots.len()
    }

    /// Whether every edge is shared by exactly two faces with opposite orientation
    /// (closed, consistently oriented, edge-manifold).
    pub fn is_watertight(&self) -> bool {
        // Every directed edge once, and its reverse once: the sorted directed edges equal
        // the sorted reversed ones, without repeats (a sort, not a hash map: 127k-vertex
        // scans are checked on every bake).
        let key = |a: u32, b: u32| (u64::from(a) << 32) | u64::from(b);
        let mut forward: Vec<u64> = Vec::with_capacity(3 * self.faces.len());
        let mut reverse: Vec<u64> = Vec::with_capacity(3 * self.faces.len());
        for f in &self.faces {
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                forward.push(key(a, b));
                reverse.push(key(b, a));
            }
        }
        forward.sort_unstable();
        reverse.sort_unstable();
        forward.windows(2).all(|w| w[0] != w[1]) && forward == reverse
    }

    /// Axis-aligned bounds `(min, max)` of a set of points (infinite for none).
    pub fn bounds_of(points: &[Vec3]) -> (Vec3, Vec3) {
        points
            .iter()
            .fold((Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY)), |(lo, hi), p| {
                (lo.inf(p), hi.sup(p))
            })
    }

    /// Axis-aligned bounds `(min, max)` over the vertices that faces use.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        let mut lo = Vec3::repeat(f64::INFINITY);
        let mut hi = Vec3::repeat(f64::NEG_INFINITY);
        for f in &self.faces {
            for &k in f {
                let v = self.vertices[k as usize];
                lo = lo.inf(&v);
                hi = hi.sup(&v);
            }
        }
        (lo, hi)
    }

    /// The three corners of face `f`.
    pub fn corners(&self, f: usize) -> [Vec3; 3] {
        let [a, b, c] = self.faces[f];
        [self.vertices[a as usize], self.vertices[b as usize], self.vertices[c as usize]]
    }

    /// Area-weighted normal of face `f` (length = 2 × area).
    pub fn face_cross(&self, f: usize) -> Vec3 {
        let [a, b, c] = self.corners(f);
        (b - a).cross(&(c - a))
    }

    /// Total surface area, in squared file units.
    pub fn surface_area(&self) -> f64 {
        (0..self.faces.len()).map(|f| 0.5 * self.face_cross(f).norm()).sum()
    }

    /// Signed enclosed volume by the divergence theorem; meaningful for closed, oriented
    /// meshes only (used by tests and procedural shapes, not by the inside test).
    pub fn signed_volume(&self) -> f64 {
        (0..self.faces.len())
            .map(|f| {
                let [a, b, c] = self.corners(f);
                a.dot(&b.cross(&c)) / 6.0
            })
            .sum()
    }

    /// Returns the mesh with every vertex mapped by `f`.
    pub fn map_vertices(&self, f: impl Fn(&Vec3) -> Vec3) -> TriMesh {
        TriMesh { vertices: self.vertices.iter().map(f).collect(), faces: self.faces.clone() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ProceduralKind, ProceduralShape};

    #[test]
    fn box_volume_and_area_are_exact() {
        let m = ProceduralShape::new(ProceduralKind::Box, [2.0, 1.0, 0.5]).mesh();
        assert!((m.signed_volume() - 1.0).abs() < 1e-12);
        assert!((m.surface_area() - 2.0 * (2.0 + 1.0 + 0.5)).abs() < 1e-12);
    }

    #[test]
    fn degenerate_faces_are_dropped_and_counted() {
        let mut m = ProceduralShape::new(ProceduralKind::Box, [1.0, 1.0, 1.0]).mesh();
        let n = m.faces.len();
        m.faces.push([0, 0, 1]);
        m.vertices.push(m.vertices[0]);
        let dup = (m.vertices.len() - 1) as u32;
        m.faces.push([0, dup, 1]); // zero area: two corners coincide
        assert_eq!(m.remove_degenerate_faces(), 2);
        assert_eq!(m.faces.len(), n);
        assert!(m.is_watertight());
        assert_eq!(m.components(), 1);
    }

    #[test]
    fn validation_names_the_problem() {
        let mut m = ProceduralShape::new(ProceduralKind::Box, [1.0, 1.0, 1.0]).mesh();
        m.vertices[0].x = f64::NAN;
        let e = m.validate(Path::new("x.obj")).unwrap_err().to_string();
        assert!(e.contains("x.obj") && e.contains("non-finite"), "{e}");
        let m = TriMesh { vertices: vec![Vec3::zeros()], faces: vec![[0, 0, 3]] };
        let e = m.validate(Path::new("y.obj")).unwrap_err().to_string();
        assert!(e.contains("refers to vertex"), "{e}");
    }
}
