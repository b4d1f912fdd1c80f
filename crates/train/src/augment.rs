//! Pre-training augmentation (PAPER.md §2's occupancy pre-training, on a corpus of a few
//! hundred shapes): each step the encoder reads a fresh random subset of the shape's
//! surface samples, and the shape, its normals and its labelled queries are mapped by one
//! of the 48 symmetries of the cube. Both keep the labels exact and the normalised frame
//! ([-1, 1]³, largest side touching the box), so the encoder sees the inputs inference
//! gives it, only more of them.

use physskin_geom::{ShapeSamples, Vec3};
use rand::Rng;
use rand::seq::index::sample;

/// An axis permutation with sign flips: x'_i = s_i · x_{p(i)}. Orthogonal, so normals
/// map like points, and the cube [-1, 1]³ maps onto itself.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct CubeSymmetry {
    axes: [usize; 3],
    signs: [f64; 3],
}

impl CubeSymmetry {
    /// The identity.
    pub(crate) const IDENTITY: CubeSymmetry = CubeSymmetry { axes: [0, 1, 2], signs: [1.0; 3] };

    /// One of the 48 symmetries, uniformly.
    pub(crate) fn random(rng: &mut impl Rng) -> Self {
        const PERMUTATIONS: [[usize; 3]; 6] =
            [[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]];
        let axes = PERMUTATIONS[rng.random_range(0..6)];
        let signs = std::array::from_fn(|_| if rng.random::<bool>() { 1.0 } else { -1.0 });
        CubeSymmetry { axes, signs }
    }

    /// The image of `v`.
    pub(crate) fn apply(&self, v: &Vec3) -> Vec3 {
        Vec3::from_fn(|i, _| self.signs[i] * v[self.axes[i]])
    }

    /// The image of an encoder row `[x, y, z, nx, ny, nz]`: point and normal both mapped.
    pub(crate) fn apply_row(&self, r: &[f64; 6]) -> [f64; 6] {
        let (p, q) =
            (self.apply(&Vec3::new(r[0], r[1], r[2])), self.apply(&Vec3::new(r[3], r[4], r[5])));
        [p.x, p.y, p.z, q.x, q.y, q.z]
    }
}

/// `n` encoder rows `[x, y, z, nx, ny, nz]` drawn without replacement, in the proportions
/// of [`ShapeSamples::encoder_input`] (an eighth from the sharp-edge samples when there
/// are any), mapped by `symmetry`.
pub(crate) fn random_encoder_rows(
    samples: &ShapeSamples,
    n: usize,
    symmetry: &CubeSymmetry,
    rng: &mut impl Rng,
) -> Vec<[f64; 6]> {
    let (sharp, surface) = samples.encoder_input_counts(n);
    let mut rows = Vec::with_capacity(sharp + surface);
    for (set, k) in [(&samples.sharp, sharp), (&samples.surface, surface)] {
        for i in sample(rng, set.points.len(), k) {
            let (p, q) = (&set.points[i], &set.normals[i]);
            rows.push(symmetry.apply_row(&[p.x, p.y, p.z, q.x, q.y, q.z]));
        }
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn symmetries_are_orthogonal_cube_maps_and_all_48_occur() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut seen = Vec::new();
        let (a, b) = (Vec3::new(0.3, -0.7, 0.9), Vec3::new(-0.2, 0.5, 0.1));
        for _ in 0..2000 {
            let s = CubeSymmetry::random(&mut rng);
            assert!((s.apply(&a).dot(&s.apply(&b)) - a.dot(&b)).abs() < 1e-15);
            let corner = s.apply(&Vec3::new(1.0, 1.0, 1.0));
            assert!(corner.iter().all(|c| c.abs() == 1.0));
            if !seen.contains(&s) {
                seen.push(s);
            }
        }
        assert_eq!(seen.len(), 48);
        assert_eq!(CubeSymmetry::IDENTITY.apply(&a), a);
    }

    #[test]
    fn random_rows_are_distinct_samples_in_encoder_proportions() {
        let mesh = physskin_geom::ProceduralShape::new(
            physskin_geom::ProceduralKind::Box,
            [1.0, 0.5, 0.3],
        )
        .mesh();
        let samples =
            ShapeSamples::from_mesh(&mesh, &Default::default(), 1, std::path::Path::new("box"))
                .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let rows = random_encoder_rows(&samples, 512, &CubeSymmetry::IDENTITY, &mut rng);
        assert_eq!(rows.len(), 512);
        let is_sharp = |r: &[f64; 6]| {
            samples.sharp.points.iter().any(|p| (p - Vec3::new(r[0], r[1], r[2])).norm() == 0.0)
        };
        assert_eq!(rows.iter().filter(|r| is_sharp(r)).count(), 64);
        let mut keys: Vec<_> = rows.iter().map(|r| r.map(f64::to_bits)).collect();
        keys.sort();
        keys.dedup();
        assert_eq!(keys.len(), 512, "drawn without replacement");
    }
}
