use super::{ElasticMaterial, Mat3, Mat9, levi_civita};
use crate::Real;

/// Neo-Hookean energy in the stable form (Smith et al. 2018; PAPER.md §3):
/// ψ(F) = μ/2 (tr FᵀF − 3) + λ/2 (J − 1)² − μ (J − 1), J = det F.
///
/// Zero energy and stress at rest and under rotations; defined for inverted elements
/// (no log J), so the solver never sees NaN from J ≤ 0. Use
/// [`Material::stable_neohookean`](super::Material::stable_neohookean) for the λ that matches
/// linear elasticity; the training loss uses the coefficients as written.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NeoHookean {
    /// Shear coefficient μ, Pa.
    pub mu: Real,
    /// Volume coefficient λ, Pa.
    pub lambda: Real,
}

impl NeoHookean {
    /// Energy density ψ(F), J/m³.
    pub fn energy(&self, f: &Mat3) -> Real {
        let d = std::array::from_fn(|r| std::array::from_fn(|c| f[r][c] - Real::from(r == c)));
        self.energy_of_displacement_gradient(&d)
    }

    /// ψ(I + D), J/m³, written in D so that nothing cancels at small strain: with
    /// J − 1 = tr D + e₂ + det D (e₂ the sum of D's principal 2 × 2 minors),
    /// ψ = μ/2 ‖D‖² − μ (e₂ + det D) + λ/2 (J − 1)². The form in F loses the first-order
    /// terms μ tr D − μ (J − 1) to round-off: near rest its error is ~1e-16 μ per point, far
    /// above the energy changes a converging Newton solve has to see.
    pub fn energy_of_displacement_gradient(&self, d: &Mat3) -> Real {
        let norm2: Real = d.iter().flatten().map(|x| x * x).sum();
        let e2 = d[0][0] * d[1][1] - d[0][1] * d[1][0] + d[0][0] * d[2][2] - d[0][2] * d[2][0]
            + d[1][1] * d[2][2]
            - d[1][2] * d[2][1];
        let e3 = det(d);
        let j1 = d[0][0] + d[1][1] + d[2][2] + e2 + e3;
        0.5 * self.mu * norm2 - self.mu * (e2 + e3) + 0.5 * self.lambda * j1 * j1
    }

    /// First Piola–Kirchhoff stress P = ∂ψ/∂F = μ F + (λ (J − 1) − μ) cof F, Pa.
    pub fn stress(&self, f: &Mat3) -> Mat3 {
        let c = cofactor(f);
        let k = self.lambda * (det(f) - 1.0) - self.mu;
        let mut p = [[0.0; 3]; 3];
        for r in 0..3 {
            for s in 0..3 {
                p[r][s] = self.mu * f[r][s] + k * c[r][s];
            }
        }
        p
    }

    /// ∂²ψ/∂F² = μ I + λ vec(cof F) vec(cof F)ᵀ + (λ (J − 1) − μ) ∂²J/∂F², Pa. Indefinite in
    /// general; the solver projects it to SPD.
    pub fn hessian(&self, f: &Mat3) -> Mat9 {
        let c = cofactor(f);
        let k = self.lambda * (det(f) - 1.0) - self.mu;
        let mut h = [[0.0; 9]; 9];
        for i in 0..3 {
            for a in 0..3 {
                for j in 0..3 {
                    for b in 0..3 {
                        // ∂²J/∂F_ia ∂F_jb = ε_ijk ε_abc F_kc, with k and c the remaining indices.
                        let hj = if i != j && a != b {
                            let (kk, cc) = (3 - i - j, 3 - a - b);
                            levi_civita(i, j, kk) * levi_civita(a, b, cc) * f[kk][cc]
                        } else {
                            0.0
                        };
                        let mut v = self.lambda * c[i][a] * c[j][b] + k * hj;
                        if i == j && a == b {
                            v += self.mu;
                        }
                        h[3 * i + a][3 * j + b] = v;
                    }
                }
            }
        }
        h
    }
}

impl ElasticMaterial for NeoHookean {
    fn energy(&self, f: &Mat3) -> Real {
        NeoHookean::energy(self, f)
    }

    fn energy_of_displacement_gradient(&self, d: &Mat3) -> Real {
        NeoHookean::energy_of_displacement_gradient(self, d)
    }

    fn stress(&self, f: &Mat3) -> Mat3 {
        NeoHookean::stress(self, f)
    }

    fn hessian(&self, f: &Mat3) -> Mat9 {
        NeoHookean::hessian(self, f)
    }
}

/// det F.
pub(crate) fn det(f: &Mat3) -> Real {
    f[0][0] * (f[1][1] * f[2][2] - f[1][2] * f[2][1])
        - f[0][1] * (f[1][0] * f[2][2] - f[1][2] * f[2][0])
        + f[0][2] * (f[1][0] * f[2][1] - f[1][1] * f[2][0])
}

/// cof F = ∂ det F / ∂F: row r is the cross product of the other two rows.
pub(crate) fn cofactor(f: &Mat3) -> Mat3 {
    let cross = |a: &[Real; 3], b: &[Real; 3]| {
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    };
    [cross(&f[1], &f[2]), cross(&f[2], &f[0]), cross(&f[0], &f[1])]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::testing::{fd_errors, sample_f};

    fn nh() -> NeoHookean {
        crate::Material { youngs_modulus: 1e5, poisson_ratio: 0.4, density: 1000.0 }
            .stable_neohookean()
    }

    #[test]
    fn stress_and_hessian_match_finite_differences() {
        let m = nh();
        for f in [sample_f(), [[0.5, 0.0, 0.0], [0.0, -0.3, 0.1], [0.0, 0.2, 0.8]]] {
            let (ep, eh) = fd_errors(f, |f| m.energy(f), |f| m.stress(f), |f| m.hessian(f));
            assert!(ep < 1e-6 && eh < 1e-6, "stress err {ep}, hessian err {eh}");
        }
    }

    #[test]
    fn displacement_form_equals_the_f_form_and_keeps_small_strains() {
        let m = nh();
        let (mu, lambda) = (m.mu, m.lambda);
        let f = sample_f();
        let ic: Real = f.iter().flatten().map(|x| x * x).sum();
        let j = det(&f);
        let direct = 0.5 * mu * (ic - 3.0) + 0.5 * lambda * (j - 1.0) * (j - 1.0) - mu * (j - 1.0);
        assert!((m.energy(&f) - direct).abs() < 1e-12 * direct.abs());
        // A 1e-9 shear: ‖D‖² = 2ε², e₂ = −ε², J − 1 = −ε², so ψ = 2με² + O(ε⁴) ≈ 1e-18 μ,
        // which the F form returns as round-off and the D form to full precision.
        let eps = 1e-9;
        let d = [[0.0, eps, 0.0], [eps, 0.0, 0.0], [0.0, 0.0, 0.0]];
        let expected = 2.0 * mu * eps * eps;
        let got = m.energy_of_displacement_gradient(&d);
        assert!((got - expected).abs() < 1e-6 * expected, "{got} vs {expected}");
    }

    #[test]
    fn zero_at_rest_and_under_rotation() {
        let m = nh();
        let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        assert_eq!(m.energy(&id), 0.0);
        assert!(m.stress(&id).iter().flatten().all(|x| x.abs() < 1e-9));
        // Rotation by 0.7 rad about (1, 2, 3)/|.| via Rodrigues.
        let (a, th) = ([1.0f64, 2.0, 3.0], 0.7f64);
        let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        let k = [a[0] / n, a[1] / n, a[2] / n];
        let kx = [[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]];
        let mut r = id;
        for i in 0..3 {
            for j in 0..3 {
                let kk: f64 = (0..3).map(|l| kx[i][l] * kx[l][j]).sum();
                r[i][j] += th.sin() * kx[i][j] + (1.0 - th.cos()) * kk;
            }
        }
        assert!(m.energy(&r).abs() < 1e-6 * m.mu, "{}", m.energy(&r));
        assert!(m.stress(&r).iter().flatten().all(|x| x.abs() < 1e-6 * m.mu));
        // ...and positive for a stretch.
        assert!(m.energy(&[[1.1, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]) > 0.0);
    }

    #[test]
    fn small_strain_limit_is_linear_elasticity() {
        let mat = crate::Material { youngs_modulus: 1e5, poisson_ratio: 0.4, density: 1000.0 };
        let (mu, lambda) = mat.lame();
        let le = crate::LinearElastic { mu, lambda };
        let nh = mat.stable_neohookean();
        let eps = 1e-4;
        let s = sample_f();
        let f: Mat3 = std::array::from_fn(|r| {
            std::array::from_fn(|c| f64::from(r == c) + eps * (s[r][c] - f64::from(r == c)))
        });
        let rel = (nh.energy(&f) - le.energy(&f)).abs() / le.energy(&f);
        assert!(rel < 1e-3, "relative difference {rel}");
    }
}
