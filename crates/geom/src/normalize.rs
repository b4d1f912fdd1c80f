use crate::{TriMesh, Vec3};

/// The similarity that maps a shape into the network's frame, x̂ = (x − center) / scale, so
/// its bounding box fits [-1, 1]^3 (PAPER.md §4). Kept so results go back to input units.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Normalization {
    /// Centre of the bounding box, in input units.
    pub center: [f64; 3],
    /// Half the largest bounding-box side, in input units per normalised unit.
    pub scale: f64,
}

impl Normalization {
    /// The normalisation of a mesh's bounding box.
    pub fn of_mesh(mesh: &TriMesh) -> Normalization {
        let (lo, hi) = mesh.bounds();
        let c = 0.5 * (lo + hi);
        Normalization { center: [c.x, c.y, c.z], scale: 0.5 * (hi - lo).max() }
    }

    /// Input units → normalised frame.
    pub fn to_unit(&self, x: &Vec3) -> Vec3 {
        (x - Vec3::from(self.center)) / self.scale
    }

    /// Normalised frame → input units.
    pub fn from_unit(&self, u: &Vec3) -> Vec3 {
        u * self.scale + Vec3::from(self.center)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_unit_box() {
        let m = crate::ProceduralShape::new(crate::ProceduralKind::Box, [4.0, 2.0, 1.0])
            .mesh()
            .map_vertices(|v| v + Vec3::new(10.0, -3.0, 0.5));
        let n = Normalization::of_mesh(&m);
        let u = m.map_vertices(|v| n.to_unit(v));
        let (lo, hi) = u.bounds();
        assert!((lo.x + 1.0).abs() < 1e-12 && (hi.x - 1.0).abs() < 1e-12);
        assert!(hi.y <= 1.0 && lo.z >= -1.0);
        let back = n.from_unit(&u.vertices[3]);
        assert!((back - m.vertices[3]).norm() < 1e-12);
    }
}
