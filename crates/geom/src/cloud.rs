use std::path::Path;

use crate::{GeomError, Vec3};

/// A bare point cloud (scans, `.xyz`, PLY without faces).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    /// Positions, file units.
    pub points: Vec<Vec3>,
    /// Normals, when the file has them (not necessarily unit length).
    pub normals: Option<Vec<Vec3>>,
}

impl PointCloud {
    /// At least 4 points, all finite; normals (if any) one per point.
    pub fn validate(&self, source: &Path) -> Result<(), GeomError> {
        if self.points.len() < 4 {
            return Err(GeomError::invalid(
                source,
                format!("the point cloud has {} points; at least 4 are needed", self.points.len()),
            ));
        }
        if let Some(i) = self.points.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
            return Err(GeomError::invalid(
                source,
                format!("point {} has a non-finite coordinate", i + 1),
            ));
        }
        if let Some(n) = &self.normals
            && n.len() != self.points.len()
        {
            return Err(GeomError::invalid(
                source,
                format!("{} normals for {} points", n.len(), self.points.len()),
            ));
        }
        Ok(())
    }

    /// Axis-aligned bounds.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        self.points
            .iter()
            .fold((Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY)), |(lo, hi), p| {
                (lo.inf(p), hi.sup(p))
            })
    }
}
