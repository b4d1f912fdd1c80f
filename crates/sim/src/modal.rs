//! Free vibration of a baked body: Rayleigh–Ritz in its subspace. The frequencies solve
//! K₀ v = ω² M v with K₀ the elastic Hessian at rest and M the reduced mass matrix, so
//! they are upper bounds of the continuum's (the subspace is a Ritz space), and their
//! ratio to full-space FEM's says how much too stiff the basis is: the measure a
//! bending-capable subspace must pass, whatever its training losses say.
//!
//! K₀ is assembled in f64 (the solver's Hessian GEMM is f32, good for Newton directions but
//! not for eigenvalues 10⁴ below the largest). Prescribed (clamped) coordinates are left
//! out, so a clamped body gets its clamped modes.

use nalgebra::{DMatrix, SymmetricEigen};

use crate::{Body, ElasticMaterial, Real};

/// Frequencies of a body's subspace.
#[derive(Debug, Clone, PartialEq)]
pub struct ModalReport {
    /// Every eigenfrequency of the subspace, ascending, Hz (rigid modes near 0).
    pub frequencies: Vec<Real>,
    /// Reduced coordinates the problem had (free ones, after dropping M's null space).
    pub dofs: usize,
}

impl ModalReport {
    /// The `count` lowest frequencies after the `rigid` lowest (the rigid-body modes of a
    /// free body: 6 per connected part).
    pub fn elastic(&self, rigid: usize, count: usize) -> Vec<Real> {
        self.frequencies.iter().skip(rigid).take(count).copied().collect()
    }
}

/// The subspace's eigenfrequencies at rest (module docs). Fails when the body has no free
/// coordinate or the matrices are not finite.
pub fn rayleigh_ritz<M: ElasticMaterial>(body: &Body<M>) -> Result<ModalReport, String> {
    let s = &body.space;
    let (n4, dim) = (s.block(), s.dim());
    let fixed = body.fixed_dofs();
    let free: Vec<usize> = (0..dim).filter(|i| fixed.binary_search(i).is_err()).collect();
    if free.is_empty() {
        return Err("the body has no free coordinate (it is clamped everywhere)".into());
    }
    let k0 = rest_hessian(body);
    let mut m = DMatrix::zeros(dim, dim);
    s.add_mass(&mut m, 1.0);
    let pick =
        |a: &DMatrix<Real>| DMatrix::from_fn(free.len(), free.len(), |i, j| a[(free[i], free[j])]);
    let (k0, m) = (pick(&k0), pick(&m));
    if !k0.iter().chain(m.iter()).all(|v| v.is_finite()) {
        return Err("the rest Hessian or the mass matrix is not finite".into());
    }
    // M = U Λ Uᵀ; the coordinates with Λ above round-off, scaled to unit mass.
    let me = SymmetricEigen::new(m);
    let top = me.eigenvalues.iter().copied().fold(0.0, Real::max);
    let keep: Vec<usize> =
        (0..me.eigenvalues.len()).filter(|&i| me.eigenvalues[i] > 1e-12 * top).collect();
    let t = DMatrix::from_fn(free.len(), keep.len(), |r, c| {
        me.eigenvectors[(r, keep[c])] / me.eigenvalues[keep[c]].sqrt()
    });
    let a = t.transpose() * k0 * &t;
    let a = (&a + a.transpose()) * 0.5;
    let mut lambda: Vec<Real> = SymmetricEigen::new(a).eigenvalues.iter().copied().collect();
    lambda.sort_by(Real::total_cmp);
    let _ = n4;
    Ok(ModalReport {
        frequencies: lambda
            .iter()
            .map(|l| l.max(0.0).sqrt() / (2.0 * std::f64::consts::PI))
            .collect(),
        dofs: keep.len(),
    })
}

/// K₀ = Σ_p v_p B_pᵀ C_p B_p in f64, with C_p = ∂²ψ/∂F² at F = I and B_p z = vec(Zmat A_p):
/// C_p = L Lᵀ (its eigen-decomposition, negative parts clipped), then K₀ = Yᵀ Y with the
/// 9P × 12K matrix Y whose rows for point p are √v_p Lᵀ B_p.
fn rest_hessian<M: ElasticMaterial>(body: &Body<M>) -> DMatrix<Real> {
    let s = &body.space;
    let (n4, dim) = (s.block(), s.dim());
    let np = s.rest.len();
    let identity = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let mut y = DMatrix::<Real>::zeros(9 * np, dim);
    for p in 0..np {
        let material = body.point_materials.as_ref().map_or(&body.material, |m| &m[p]);
        let g = material.hessian(&identity);
        let c = DMatrix::from_fn(9, 9, |i, j| 0.5 * (g[i][j] + g[j][i]));
        let e = SymmetricEigen::new(c);
        let ap = s.a_p(p);
        let v = s.volumes[p];
        // Row (r, s) of B_p: z_{r, a} ↦ A_p[a][s], at columns r·4K + a.
        for (l, &lam) in e.eigenvalues.iter().enumerate() {
            let w = (lam.max(0.0) * v).sqrt();
            if w == 0.0 {
                continue;
            }
            let row = 9 * p + l;
            for r in 0..3 {
                for sc in 0..3 {
                    let coef = w * e.eigenvectors[(3 * r + sc, l)];
                    if coef == 0.0 {
                        continue;
                    }
                    for a in 0..n4 {
                        y[(row, r * n4 + a)] += coef * ap[sc * n4 + a];
                    }
                }
            }
        }
    }
    y.transpose() * y
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_fixture::toy_bake;
    use crate::{Material, Subspace};
    use nalgebra::DVector;

    #[test]
    fn the_f64_rest_hessian_matches_the_solvers_and_rigid_modes_are_free() {
        let b = toy_bake();
        let material = Material { youngs_modulus: 1e5, poisson_ratio: 0.3, density: 1000.0 };
        let body = Body::new("toy", Subspace::new(&b, 1000.0), material.stable_neohookean());
        let k = rest_hessian(&body);
        let (_, _, solver) = body.elastic(&DVector::zeros(body.space.dim()), false, true);
        let solver = solver.unwrap();
        let scale = k.amax();
        assert!((&k - &solver).amax() < 1e-5 * scale, "{}", (&k - &solver).amax() / scale);
        let report = rayleigh_ritz(&body).unwrap();
        // The toy's columns make some q entries dependent (x + 0.3y against 0.5 · [x; 1]):
        // M's null space is dropped, not inverted.
        assert!(report.dofs > 12 && report.dofs < body.space.dim(), "{}", report.dofs);
        // Translations and rotations cost nothing; the seventh mode does.
        let f = &report.frequencies;
        assert!(f[5] < 1e-4 * f[6], "{:?}", &f[..8]);
        assert!(f[6] > 0.0);
    }
}
