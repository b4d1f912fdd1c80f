//! Regions named in a scene: boxes (world or fractions of an object's bounds) and balls.

use physskin_geom::Vec3;
use serde::Deserialize;

use super::law::finite;

/// An axis-aligned box, m (or fractions of the object's bounds).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxRegion {
    /// Lower corner.
    pub min: [f64; 3],
    /// Upper corner.
    pub max: [f64; 3],
}

/// A ball, m.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphereRegion {
    /// Centre.
    pub center: [f64; 3],
    /// Radius.
    pub radius: f64,
}

impl BoxRegion {
    /// Whether the box is finite with min ≤ max on every axis.
    pub(crate) fn is_valid(&self) -> bool {
        finite(&self.min) && finite(&self.max) && (0..3).all(|d| self.min[d] <= self.max[d])
    }

    /// Whether `x` lies inside (bounds included).
    pub(crate) fn contains(&self, x: &[f64; 3]) -> bool {
        (0..3).all(|d| x[d] >= self.min[d] && x[d] <= self.max[d])
    }

    /// This box read as fractions of `(lo, hi)`, in world coordinates.
    pub(crate) fn of_bounds(&self, (lo, hi): (Vec3, Vec3)) -> BoxRegion {
        BoxRegion {
            min: std::array::from_fn(|d| lo[d] + self.min[d] * (hi[d] - lo[d])),
            max: std::array::from_fn(|d| lo[d] + self.max[d] * (hi[d] - lo[d])),
        }
    }
}
