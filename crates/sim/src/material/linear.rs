use super::{ElasticMaterial, Mat3, Mat9};
use crate::Real;

/// Linear elasticity, ψ = μ ε:ε + λ/2 (tr ε)², ε = (F + Fᵀ)/2 − I (PAPER.md §3). The
/// training loss starts from it; in the simulator it is only valid for small rotations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearElastic {
    /// Shear modulus μ, Pa.
    pub mu: Real,
    /// Lamé λ, Pa.
    pub lambda: Real,
}

impl LinearElastic {
    fn strain(f: &Mat3) -> Mat3 {
        std::array::from_fn(|r| {
            std::array::from_fn(|s| 0.5 * (f[r][s] + f[s][r]) - f64::from(r == s))
        })
    }

    /// Energy density, J/m³.
    pub fn energy(&self, f: &Mat3) -> Real {
        let e = Self::strain(f);
        let tr = e[0][0] + e[1][1] + e[2][2];
        self.mu * e.iter().flatten().map(|x| x * x).sum::<Real>() + 0.5 * self.lambda * tr * tr
    }

    /// P = 2μ ε + λ tr(ε) I, Pa.
    pub fn stress(&self, f: &Mat3) -> Mat3 {
        let e = Self::strain(f);
        let tr = e[0][0] + e[1][1] + e[2][2];
        std::array::from_fn(|r| {
            std::array::from_fn(|s| 2.0 * self.mu * e[r][s] + self.lambda * tr * f64::from(r == s))
        })
    }

    /// Constant Hessian μ(δ_rt δ_su + δ_ru δ_st) + λ δ_rs δ_tu, Pa.
    pub fn hessian(&self, _f: &Mat3) -> Mat9 {
        let mut h = [[0.0; 9]; 9];
        let d = |a: usize, b: usize| f64::from(a == b);
        for r in 0..3 {
            for s in 0..3 {
                for t in 0..3 {
                    for u in 0..3 {
                        h[3 * r + s][3 * t + u] = self.mu * (d(r, t) * d(s, u) + d(r, u) * d(s, t))
                            + self.lambda * d(r, s) * d(t, u);
                    }
                }
            }
        }
        h
    }
}

impl ElasticMaterial for LinearElastic {
    fn energy(&self, f: &Mat3) -> Real {
        LinearElastic::energy(self, f)
    }

    fn stress(&self, f: &Mat3) -> Mat3 {
        LinearElastic::stress(self, f)
    }

    fn hessian(&self, f: &Mat3) -> Mat9 {
        LinearElastic::hessian(self, f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::testing::{fd_errors, sample_f};

    #[test]
    fn stress_and_hessian_match_finite_differences() {
        let m = LinearElastic { mu: 3e4, lambda: 8e4 };
        let (ep, eh) = fd_errors(sample_f(), |f| m.energy(f), |f| m.stress(f), |f| m.hessian(f));
        assert!(ep < 1e-6 && eh < 1e-6, "{ep} {eh}");
    }
}
