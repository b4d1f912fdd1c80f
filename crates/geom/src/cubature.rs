//! Cubature for simulation (PAPER.md §4, §6): P points chosen by farthest-point sampling
//! over the interior samples, each weighted by the volume of the samples nearest to it, so
//! the weights sum to the shape's volume and follow its actual distribution.

use rayon::prelude::*;

use crate::{InteriorSamples, Vec3, farthest_point_indices};

/// A cubature rule: points and their volumes.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Cubature {
    /// Cubature points (a subset of the interior samples).
    pub points: Vec<Vec3>,
    /// Volume each stands for; Σ = the interior samples' total volume.
    pub volumes: Vec<f64>,
}

impl Cubature {
    /// Chooses `count` points (all samples when there are fewer) and assigns every interior
    /// sample's volume to its nearest chosen point.
    pub fn farthest_point(interior: &InteriorSamples, count: usize) -> Cubature {
        let idx = farthest_point_indices(&interior.points, count);
        let points: Vec<Vec3> = idx.iter().map(|&i| interior.points[i]).collect();
        let owner: Vec<usize> = interior
            .points
            .par_iter()
            .map(|s| {
                let mut best = (0, f64::INFINITY);
                for (j, p) in points.iter().enumerate() {
                    let d = (s - p).norm_squared();
                    if d < best.1 {
                        best = (j, d);
                    }
                }
                best.0
            })
            .collect();
        let mut volumes = vec![0.0; points.len()];
        for (o, v) in owner.iter().zip(&interior.volumes) {
            volumes[*o] += v;
        }
        Cubature { points, volumes }
    }

    /// Σ volumes.
    pub fn total_volume(&self) -> f64 {
        self.volumes.iter().sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ProceduralKind, ProceduralShape, sample_interior};

    #[test]
    fn weights_sum_to_the_volume_and_are_positive() {
        let m = ProceduralShape::new(ProceduralKind::Capsule, [0.2, 0.6, 0.0]).mesh();
        let s = sample_interior(&m, 20, std::path::Path::new("capsule")).unwrap();
        let c = Cubature::farthest_point(&s, 100);
        assert_eq!(c.points.len(), 100);
        assert!((c.total_volume() - s.total_volume()).abs() < 1e-12 * s.total_volume());
        assert!(c.volumes.iter().all(|&v| v > 0.0));
        let all = Cubature::farthest_point(&s, 1_000_000);
        assert_eq!(all.points.len(), s.points.len());
    }
}
