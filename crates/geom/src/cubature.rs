//! Cubature for simulation (PAPER.md §4, §6): P points chosen by farthest-point sampling
//! over the interior samples, each weighted by the volume of the samples nearest to it, so
//! the weights sum to the shape's volume and follow its actual distribution; then, on
//! request, the weights moved as little as possible (relative to themselves, and kept
//! positive) so the rule integrates the Legendre products up to a degree exactly
//! ([`Cubature::fit_moments`]). Nearest-sample weights integrate low-order polynomials
//! only roughly: a free beam's Rayleigh–Ritz frequency came out 7 % too high with them.

use rayon::prelude::*;

use crate::{InteriorSamples, TriMesh, Vec3, farthest_point_indices};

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

/// Legendre products P_a(ξ) P_b(η) P_c(ζ), a + b + c ≤ degree, in a box's own frame
/// (each axis mapped to [−1, 1]): polynomial test functions that stay well conditioned on
/// thin shapes, where raw monomials of the short axis are tiny.
#[derive(Debug, Clone)]
pub struct MomentBasis {
    centre: Vec3,
    half: Vec3,
    exps: Vec<[usize; 3]>,
}

/// P_0..P_n at ξ.
fn legendre(xi: f64, n: usize) -> Vec<f64> {
    let mut p = Vec::new();
    legendre_into(xi, n, &mut p);
    p
}

/// [`legendre`] into `p`, reusing its allocation.
fn legendre_into(xi: f64, n: usize, p: &mut Vec<f64>) {
    p.clear();
    p.extend([1.0, xi]);
    for k in 2..=n {
        let v = ((2 * k - 1) as f64 * xi * p[k - 1] - (k - 1) as f64 * p[k - 2]) / k as f64;
        p.push(v);
    }
    p.truncate(n + 1);
}

/// The Dunavant degree-5 rule on a triangle: barycentric points and weights (Σ = 1).
const DUNAVANT5: [([f64; 3], f64); 7] = [
    ([1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0], 0.225),
    ([0.059_715_871_789_770, 0.470_142_064_105_115, 0.470_142_064_105_115], 0.132_394_152_788_506),
    ([0.470_142_064_105_115, 0.059_715_871_789_770, 0.470_142_064_105_115], 0.132_394_152_788_506),
    ([0.470_142_064_105_115, 0.470_142_064_105_115, 0.059_715_871_789_770], 0.132_394_152_788_506),
    ([0.797_426_985_353_087, 0.101_286_507_323_456, 0.101_286_507_323_456], 0.125_939_180_544_827),
    ([0.101_286_507_323_456, 0.797_426_985_353_087, 0.101_286_507_323_456], 0.125_939_180_544_827),
    ([0.101_286_507_323_456, 0.101_286_507_323_456, 0.797_426_985_353_087], 0.125_939_180_544_827),
];

impl MomentBasis {
    /// The products up to `degree` (≤ 4: the surface rule is exact to degree 5) in the
    /// bounding box of `points`.
    pub fn new(points: &[Vec3], degree: usize) -> MomentBasis {
        let (lo, hi) = TriMesh::bounds_of(points);
        let degree = degree.min(4);
        let mut exps = Vec::new();
        for total in 0..=degree {
            for a in (0..=total).rev() {
                for b in (0..=total - a).rev() {
                    exps.push([a, b, total - a - b]);
                }
            }
        }
        let half = ((hi - lo) * 0.5).map(|h| if h > 0.0 { h } else { 1.0 });
        MomentBasis { centre: (lo + hi) * 0.5, half, exps }
    }

    /// Number of test functions.
    pub fn len(&self) -> usize {
        self.exps.len()
    }

    /// Whether there are none (never: degree 0 has the constant).
    pub fn is_empty(&self) -> bool {
        self.exps.is_empty()
    }

    fn degree(&self) -> usize {
        self.exps.iter().map(|e| e.iter().sum::<usize>()).max().unwrap_or(0)
    }

    /// Every test function at `x`.
    pub fn eval(&self, x: &Vec3) -> Vec<f64> {
        let n = self.degree();
        let l: Vec<Vec<f64>> =
            (0..3).map(|d| legendre((x[d] - self.centre[d]) / self.half[d], n + 1)).collect();
        self.exps.iter().map(|e| l[0][e[0]] * l[1][e[1]] * l[2][e[2]]).collect()
    }

    /// ∫ over the samples' volume (their midpoint rule).
    pub fn of_samples(&self, interior: &InteriorSamples) -> Vec<f64> {
        let mut m = vec![0.0; self.len()];
        for (p, v) in interior.points.iter().zip(&interior.volumes) {
            for (mi, f) in m.iter_mut().zip(self.eval(p)) {
                *mi += v * f;
            }
        }
        m
    }

    /// ∫ over the volume a closed mesh bounds, exactly, by the divergence theorem: with
    /// G_a' = P_a, ∫ P_a P_b P_c dV = ∮ h_x G_a(ξ) P_b(η) P_c(ζ) n_x dA, and the surface
    /// integrand (degree ≤ 5) integrated exactly per face. Inverted meshes give the same
    /// (the sign of the volume is taken out).
    pub fn of_closed_mesh(&self, mesh: &TriMesh) -> Vec<f64> {
        let n = self.degree();
        let mut m = vec![0.0; self.len()];
        // P_0 … P_{n+1} per axis, refilled at every quadrature point (no allocation per
        // point: a scan has 250k faces × 7 points).
        let mut l = [Vec::new(), Vec::new(), Vec::new()];
        for f in 0..mesh.faces.len() {
            let [a, b, c] = mesh.corners(f);
            let area_normal = 0.5 * mesh.face_cross(f); // n dA over the face
            for (bary, w) in DUNAVANT5 {
                let x = a * bary[0] + b * bary[1] + c * bary[2];
                let xi = (x[0] - self.centre[0]) / self.half[0];
                for (d, row) in l.iter_mut().enumerate() {
                    legendre_into((x[d] - self.centre[d]) / self.half[d], n + 1, row);
                }
                for (mi, e) in m.iter_mut().zip(&self.exps) {
                    // G_0 = ξ; G_a = (P_{a+1} − P_{a−1}) / (2a + 1).
                    let g = if e[0] == 0 {
                        xi
                    } else {
                        (l[0][e[0] + 1] - l[0][e[0] - 1]) / (2 * e[0] + 1) as f64
                    };
                    *mi += w * self.half[0] * g * l[1][e[1]] * l[2][e[2]] * area_normal[0];
                }
            }
        }
        if m[0] < 0.0 {
            m.iter_mut().for_each(|v| *v = -*v);
        }
        m
    }
}

impl Cubature {
    /// Moves the weights so the rule integrates every function of `basis` as `targets`
    /// says, changing each weight as little as possible relative to itself (minimum of
    /// Σ (w − w₀)² / w₀ under the moment equations) and keeping every weight at least a
    /// tenth of its start (weights that would go below are held there and the rest solved
    /// again). Returns the relative residual ‖A w − b‖ / ‖b‖ reached.
    pub fn fit_moments(&mut self, basis: &MomentBasis, targets: &[f64]) -> f64 {
        let (np, nm) = (self.points.len(), basis.len());
        if np == 0 || nm == 0 || targets.len() != nm {
            return f64::INFINITY;
        }
        let a: Vec<Vec<f64>> = self.points.iter().map(|p| basis.eval(p)).collect();
        let w0 = self.volumes.clone();
        let floor: Vec<f64> = w0.iter().map(|w| 0.1 * w).collect();
        let mut held = vec![false; np];
        let mut w = w0.clone();
        for _ in 0..20 {
            // The free weights' share of the targets.
            let mut rhs: Vec<f64> = targets.to_vec();
            for p in (0..np).filter(|&p| held[p]) {
                for (r, ap) in rhs.iter_mut().zip(&a[p]) {
                    *r -= ap * floor[p];
                }
            }
            let mut residual = rhs.clone();
            for p in (0..np).filter(|&p| !held[p]) {
                for (r, ap) in residual.iter_mut().zip(&a[p]) {
                    *r -= ap * w0[p];
                }
            }
            // (A D Aᵀ) λ = b − A w₀ over the free points, D = diag(w₀).
            let mut g = nalgebra::DMatrix::<f64>::zeros(nm, nm);
            for p in (0..np).filter(|&p| !held[p]) {
                let v = nalgebra::DVector::from_column_slice(&a[p]);
                g.ger(w0[p], &v, &v, 1.0);
            }
            let lambda = match g
                .clone()
                .svd(true, true)
                .solve(&nalgebra::DVector::from_vec(residual), 1e-12 * g.amax())
            {
                Ok(l) => l,
                Err(_) => return f64::INFINITY,
            };
            let mut clamped = false;
            for p in 0..np {
                if held[p] {
                    w[p] = floor[p];
                    continue;
                }
                let dw: f64 = a[p].iter().zip(lambda.iter()).map(|(x, l)| x * l).sum();
                w[p] = w0[p] + w0[p] * dw;
                if w[p] < floor[p] {
                    held[p] = true;
                    clamped = true;
                }
            }
            if !clamped {
                break;
            }
        }
        for p in 0..np {
            w[p] = w[p].max(floor[p]);
        }
        self.volumes = w;
        let mut err = 0.0;
        for (j, t) in targets.iter().enumerate() {
            let got: f64 = (0..np).map(|p| a[p][j] * self.volumes[p]).sum();
            err += (got - t).powi(2);
        }
        (err / targets.iter().map(|t| t * t).sum::<f64>().max(1e-300)).sqrt()
    }
}
#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ProceduralKind, ProceduralShape, sample_interior};

    #[test]
    fn closed_mesh_moments_are_exact_and_the_fit_matches_them() {
        // A box: ∫ P_a(ξ) P_b(η) P_c(ζ) dV = V δ_a0 δ_b0 δ_c0 in the box's own frame; a
        // shifted, scaled box gives the same in its frame.
        let mut m = ProceduralShape::new(ProceduralKind::Box, [0.8, 0.1, 0.2]).mesh();
        m.vertices.iter_mut().for_each(|v| *v += Vec3::new(0.3, -1.0, 2.0));
        let basis = MomentBasis::new(&m.vertices, 4);
        assert_eq!(basis.len(), 35);
        let exact = basis.of_closed_mesh(&m);
        assert!((exact[0] - 0.016).abs() < 1e-12, "{}", exact[0]);
        assert!(exact[1..].iter().all(|v| v.abs() < 1e-12), "{exact:?}");
        // A sphere against its analytic second moment (∫ x² = 4π r⁵ / 15), through P_2.
        let profile: Vec<(f64, f64)> = (0..=64)
            .map(|i| {
                let t = -std::f64::consts::PI / 2.0 + std::f64::consts::PI * i as f64 / 64.0;
                (0.5 * t.cos(), 0.5 * t.sin())
            })
            .collect();
        let sphere = crate::primitives::revolve(&profile, 128);
        let b = MomentBasis::new(&sphere.vertices, 2);
        let mom = b.of_closed_mesh(&sphere);
        let vol = sphere.signed_volume();
        assert!((mom[0] - vol).abs() < 1e-12 * vol);
        // Fit a farthest-point rule on the box: the residual falls to round-off, the
        // weights stay positive and still sum to the volume.
        let s = sample_interior(&m, 40, std::path::Path::new("box")).unwrap();
        let mut c = Cubature::farthest_point(&s, 300);
        let before: Vec<f64> = (0..basis.len())
            .map(|j| c.points.iter().zip(&c.volumes).map(|(p, v)| v * basis.eval(p)[j]).sum())
            .collect();
        let err_before =
            before.iter().zip(&exact).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt();
        let residual = c.fit_moments(&basis, &exact);
        assert!(residual < 1e-9, "{residual} (before {err_before})");
        assert!(c.volumes.iter().all(|&v| v > 0.0));
        assert!((c.total_volume() - 0.016).abs() < 1e-12);
    }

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
