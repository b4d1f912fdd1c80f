//! A tet-meshed elastic body: per-tet F = D_s D_m⁻¹, the elastic energy Σ_e V_e ψ(F_e) with
//! the simulator's own materials (one implementation of each, in `physskin-sim`), its
//! gradient and its SPD-projected Hessian, and lumped masses.
//!
//! With g_v the gradient of the linear shape function of tet vertex v (rows of D_m⁻ᵀ, and
//! g_0 = −Σ g_k), ∂F_ia/∂x_vj = δ_ij g_va, so
//! ∂E/∂x_vj = V Σ_a P_ja g_va and ∂²E/∂x_vj ∂x_wl = V Σ_ab H_(ja),(lb) g_va g_wb.

use physskin_geom::Vec3;
use physskin_sim::{ElasticMaterial, LinearElastic, Mat3, Mat9, Material, NeoHookean, project_spd};
use rayon::prelude::*;

use crate::{FemError, TetMesh};

/// The materials a [`FemBody`] is built with, by the names fem's callers use: each
/// constructor returns the simulator's own model (one implementation, in `physskin-sim`),
/// which [`FemBody`] takes through [`ElasticMaterial`] (static dispatch). A namespace, not
/// a value: the body's type names its model instead.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FemMaterial {}

impl FemMaterial {
    /// The runtime's model for `m`: stable Neo-Hookean with matching small-strain limit.
    pub fn neohookean(m: &Material) -> NeoHookean {
        m.stable_neohookean()
    }

    /// Linear elasticity with `m`'s Lamé parameters (for the beam-theory check).
    pub fn linear(m: &Material) -> LinearElastic {
        m.linear_elastic()
    }
}

/// A model's energy, stress and (with `hessian`) Hessian at `f`, in that order.
fn eval<M: ElasticMaterial>(m: &M, f: &Mat3, hessian: bool) -> (f64, Mat3, Option<Mat9>) {
    (m.energy(f), m.stress(f), hessian.then(|| m.hessian(f)))
}

/// The elastic body: mesh, material, rest geometry per tet and lumped masses. Generic over
/// its energy density `M` (static dispatch); `FemBody` alone is the stable Neo-Hookean
/// body the runtime's subspace simulation is measured against.
#[derive(Debug, Clone)]
pub struct FemBody<M: ElasticMaterial = NeoHookean> {
    /// The mesh (rest positions in `mesh.vertices`).
    pub mesh: TetMesh,
    /// Energy density.
    pub material: M,
    /// Density, kg/m³.
    pub density: f64,
    /// Lumped mass per vertex, kg.
    pub mass: Vec<f64>,
    /// Points of the object's own surface embedded in tets (tet, barycentric weights) that
    /// touch a floor, instead of the voxel boundary's nodes: the staircase lies up to half a
    /// cell away from the surface the subspace simulates, which shifts where a dropped body
    /// rests by that much.
    pub contact: Option<Vec<(usize, [f64; 4])>>,
    /// Constant forces (N) on points embedded in tets (tet, barycentric weights): a scene's
    /// point forces, on the same surface points the subspace loads.
    pub loads: Vec<((usize, [f64; 4]), Vec3)>,
    /// Rayleigh damping D = α M + β K₀ as (row, col, value) triplets over the vertex DOFs
    /// ([`FemBody::set_rayleigh_damping`]); dynamics only.
    pub(crate) damping: Option<Vec<(usize, usize, f64)>>,
    grads: Vec<[[f64; 3]; 4]>,
    volumes: Vec<f64>,
    pub(crate) pattern: crate::solver::PatternCache,
}

/// One tet's energy, gradient and (projected) 12 × 12 Hessian.
type TetTerms = (f64, [f64; 12], Option<Box<[[f64; 12]; 12]>>);

/// Energy, gradient (3 per vertex) and Hessian triplets (row, col, value) at one state.
pub(crate) struct Evaluation {
    pub energy: f64,
    pub gradient: Vec<f64>,
    pub hessian: Vec<(usize, usize, f64)>,
}

impl<M: ElasticMaterial> FemBody<M> {
    /// Precomputes shape-function gradients, volumes and lumped masses.
    pub fn new(mesh: TetMesh, material: M, density: f64) -> Result<FemBody<M>, FemError> {
        if !(density > 0.0 && density.is_finite()) {
            return Err(FemError::Mesh(format!("density = {density} must be positive")));
        }
        let x = &mesh.vertices;
        let mut grads = Vec::with_capacity(mesh.tets.len());
        let mut volumes = Vec::with_capacity(mesh.tets.len());
        let mut mass = vec![0.0; x.len()];
        for t in &mesh.tets {
            let dm = nalgebra_mat(x, t);
            let inv = dm.try_inverse().ok_or_else(|| FemError::Mesh("a degenerate tet".into()))?;
            let v = dm.determinant() / 6.0;
            if !(v > 0.0) {
                return Err(FemError::Mesh("a tet with non-positive volume".into()));
            }
            // g_k (k = 1..3) is row k−1 of D_m⁻¹; g_0 = −Σ g_k.
            let mut g = [[0.0; 3]; 4];
            for k in 0..3 {
                for a in 0..3 {
                    g[k + 1][a] = inv[(k, a)];
                    g[0][a] -= inv[(k, a)];
                }
            }
            grads.push(g);
            volumes.push(v);
            for &i in t {
                mass[i] += density * v / 4.0;
            }
        }
        Ok(FemBody {
            mesh,
            material,
            density,
            mass,
            contact: None,
            loads: Vec::new(),
            damping: None,
            grads,
            volumes,
            pattern: Default::default(),
        })
    }

    /// Damps every step by D = α M + β K₀ (K₀ the elastic Hessian at rest), as the
    /// subspace's `RayleighDamping` does: the pseudo-potential (x − x_n)ᵀ D (x − x_n) / 2h.
    pub fn set_rayleigh_damping(&mut self, alpha: f64, beta: f64) {
        let mut d: Vec<(usize, usize, f64)> = if beta != 0.0 {
            let rest = self.evaluate(&self.mesh.vertices, true);
            rest.hessian.into_iter().map(|(r, c, v)| (r, c, beta * v)).collect()
        } else {
            Vec::new()
        };
        for (i, m) in self.mass.iter().enumerate() {
            for a in 0..3 {
                d.push((3 * i + a, 3 * i + a, alpha * m));
            }
        }
        self.damping = Some(d);
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.mesh.vertices.len()
    }

    /// Total mass, kg.
    pub fn total_mass(&self) -> f64 {
        self.mass.iter().sum()
    }

    /// F of tet `e` at positions `x`.
    pub fn deformation_gradient(&self, x: &[Vec3], e: usize) -> Mat3 {
        let t = &self.mesh.tets[e];
        let g = &self.grads[e];
        let mut f = [[0.0; 3]; 3];
        for (v, &i) in t.iter().enumerate() {
            for r in 0..3 {
                for a in 0..3 {
                    f[r][a] += x[i][r] * g[v][a];
                }
            }
        }
        f
    }

    /// Elastic energy, J.
    pub fn elastic_energy(&self, x: &[Vec3]) -> f64 {
        (0..self.mesh.tets.len())
            .into_par_iter()
            .map(|e| {
                self.volumes[e] * eval(&self.material, &self.deformation_gradient(x, e), false).0
            })
            .sum()
    }

    /// Energy, gradient and (with `hessian`) the SPD-projected Hessian as triplets.
    pub(crate) fn evaluate(&self, x: &[Vec3], hessian: bool) -> Evaluation {
        let per_tet: Vec<TetTerms> = (0..self.mesh.tets.len())
            .into_par_iter()
            .map(|e| {
                let f = self.deformation_gradient(x, e);
                let (psi, p, h) = eval(&self.material, &f, hessian);
                let (v, g) = (self.volumes[e], &self.grads[e]);
                let mut grad = [0.0; 12];
                for w in 0..4 {
                    for j in 0..3 {
                        grad[3 * w + j] = v * (0..3).map(|a| p[j][a] * g[w][a]).sum::<f64>();
                    }
                }
                let local = h.map(|h| {
                    let h = project_spd(&h);
                    let mut k = Box::new([[0.0; 12]; 12]);
                    for w1 in 0..4 {
                        for j in 0..3 {
                            for w2 in 0..4 {
                                for l in 0..3 {
                                    let mut s = 0.0;
                                    for a in 0..3 {
                                        for b in 0..3 {
                                            s += h[3 * j + a][3 * l + b] * g[w1][a] * g[w2][b];
                                        }
                                    }
                                    k[3 * w1 + j][3 * w2 + l] = v * s;
                                }
                            }
                        }
                    }
                    k
                });
                (v * psi, grad, local)
            })
            .collect();
        let mut energy = 0.0;
        let mut gradient = vec![0.0; 3 * x.len()];
        let mut triplets = Vec::with_capacity(if hessian { 144 * per_tet.len() } else { 0 });
        for (e, (psi, grad, local)) in per_tet.into_iter().enumerate() {
            energy += psi;
            let t = &self.mesh.tets[e];
            for w in 0..4 {
                for j in 0..3 {
                    gradient[3 * t[w] + j] += grad[3 * w + j];
                }
            }
            if let Some(k) = local {
                for r in 0..12 {
                    for c in 0..12 {
                        triplets.push((3 * t[r / 3] + r % 3, 3 * t[c / 3] + c % 3, k[r][c]));
                    }
                }
            }
        }
        Evaluation { energy, gradient, hessian: triplets }
    }
}

fn nalgebra_mat(x: &[Vec3], t: &[usize; 4]) -> physskin_sim::nalgebra::Matrix3<f64> {
    physskin_sim::nalgebra::Matrix3::from_columns(&[
        x[t[1]] - x[t[0]],
        x[t[2]] - x[t[0]],
        x[t[3]] - x[t[0]],
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn body<M: ElasticMaterial>(material: M) -> (FemBody<M>, Vec<Vec3>) {
        let inside = |p: &Vec3| p.norm() < 0.5;
        let mesh = TetMesh::voxelize(&inside, Vec3::repeat(-0.5), Vec3::repeat(0.5), 0.25).unwrap();
        let b = FemBody::new(mesh, material, 1000.0).unwrap();
        // A smooth, large deformation with some compression.
        let x: Vec<Vec3> = b
            .mesh
            .vertices
            .iter()
            .map(|p| {
                Vec3::new(p.x + 0.2 * p.y * p.y, 0.8 * p.y + 0.1 * p.z, p.z - 0.15 * p.x * p.y)
            })
            .collect();
        (b, x)
    }

    #[test]
    fn gradient_and_hessian_match_finite_differences() {
        let m = Material { youngs_modulus: 1e5, poisson_ratio: 0.3, density: 1000.0 };
        check_derivatives(FemMaterial::neohookean(&m), false);
        check_derivatives(FemMaterial::linear(&m), true);
    }

    /// `x` with coordinate `d` (vertex d / 3, axis d % 3) moved by +h and by −h.
    fn perturbed(x: &[Vec3], d: usize, h: f64) -> (Vec<Vec3>, Vec<Vec3>) {
        let mut xp = x.to_vec();
        let mut xm = x.to_vec();
        xp[d / 3][d % 3] += h;
        xm[d / 3][d % 3] -= h;
        (xp, xm)
    }

    /// The gradient against finite differences of the energy; with `psd_model` (the linear
    /// model, whose Hessian needs no projection) the Hessian against finite differences of
    /// the gradient; and the (projected) Hessian PSD along a fixed direction.
    fn check_derivatives<M: ElasticMaterial>(material: M, psd_model: bool) {
        let (b, x) = body(material);
        let ev = b.evaluate(&x, true);
        assert!((ev.energy - b.elastic_energy(&x)).abs() < 1e-9 * ev.energy.abs().max(1.0));
        let n = 3 * x.len();
        let mut dense = vec![0.0; n * n];
        for &(r, c, v) in &ev.hessian {
            dense[r * n + c] += v;
        }
        let h = 1e-6;
        let (mut worst_g, mut scale_g) = (0.0f64, 0.0f64);
        for d in (0..n).step_by(7) {
            let (xp, xm) = perturbed(&x, d, h);
            let fd = (b.elastic_energy(&xp) - b.elastic_energy(&xm)) / (2.0 * h);
            worst_g = worst_g.max((fd - ev.gradient[d]).abs());
            scale_g = scale_g.max(ev.gradient[d].abs());
        }
        assert!(worst_g < 1e-5 * scale_g, "gradient: {worst_g} vs {scale_g}");
        // The unprojected Hessian is what FD sees; the linear model's is already PSD,
        // so compare there and check the NH one is PSD-consistent (xᵀHx ≥ 0).
        if psd_model {
            let (mut worst, mut scale) = (0.0f64, 0.0f64);
            for d in (0..n).step_by(5) {
                let (xp, xm) = perturbed(&x, d, h);
                let (gp, gm) = (b.evaluate(&xp, false).gradient, b.evaluate(&xm, false).gradient);
                for r in 0..n {
                    let fd = (gp[r] - gm[r]) / (2.0 * h);
                    worst = worst.max((fd - dense[r * n + d]).abs());
                    scale = scale.max(fd.abs());
                }
            }
            assert!(worst < 1e-5 * scale, "hessian: {worst} vs {scale}");
        }
        let v: Vec<f64> = (0..n).map(|i| ((i * 37 % 11) as f64 - 5.0) / 5.0).collect();
        let quad: f64 =
            (0..n).map(|r| v[r] * (0..n).map(|c| dense[r * n + c] * v[c]).sum::<f64>()).sum();
        assert!(quad >= -1e-9 * quad.abs().max(1.0));
    }

    #[test]
    fn rest_state_is_free_of_energy_and_force_and_rigid_motions_too_for_neohookean() {
        let m = Material { youngs_modulus: 1e5, poisson_ratio: 0.45, density: 1000.0 };
        let (b, _) = body(FemMaterial::neohookean(&m));
        let ev = b.evaluate(&b.mesh.vertices, false);
        assert!(ev.energy.abs() < 1e-9 && ev.gradient.iter().all(|g| g.abs() < 1e-9));
        let r = physskin_sim::nalgebra::Rotation3::from_euler_angles(0.3, -0.7, 1.1);
        let moved: Vec<Vec3> =
            b.mesh.vertices.iter().map(|p| r * p + Vec3::new(1.0, 2.0, 3.0)).collect();
        assert!(b.elastic_energy(&moved).abs() < 1e-8);
        assert!((b.total_mass() - 1000.0 * b.mesh.volume()).abs() < 1e-9);
    }
}
