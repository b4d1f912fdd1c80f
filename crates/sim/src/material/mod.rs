//! Hyperelastic materials as the triplet energy / first Piola–Kirchhoff stress / Hessian
//! in F, one file per model (STYLE.md habit 12). F is a row-major 3 × 3 array; the 9 × 9
//! Hessian is indexed by 3r + s on both sides.

mod elastic;
mod linear;
mod neohookean;

pub use elastic::ElasticMaterial;
pub use linear::LinearElastic;
pub use neohookean::NeoHookean;

use crate::Real;

/// A deformation gradient, row-major.
pub type Mat3 = [[Real; 3]; 3];
/// A 9 × 9 matrix indexed by (3r + s, 3t + u).
pub type Mat9 = [[Real; 9]; 9];

/// Physical constants of a body, in SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    /// Young's modulus E, Pa.
    pub youngs_modulus: Real,
    /// Poisson ratio ν, dimensionless, in (-1, 0.5).
    pub poisson_ratio: Real,
    /// Density ρ, kg/m³.
    pub density: Real,
}

impl Material {
    /// Lamé parameters (μ, λ) in Pa.
    pub fn lame(&self) -> (Real, Real) {
        let (e, nu) = (self.youngs_modulus, self.poisson_ratio);
        (e / (2.0 * (1.0 + nu)), e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)))
    }

    /// The stable Neo-Hookean model whose small-strain limit is linear elasticity with this
    /// material's (μ, λ): Smith et al. 2018 use λ + μ in the volume term (PAPER.md §6).
    pub fn stable_neohookean(&self) -> NeoHookean {
        let (mu, lambda) = self.lame();
        NeoHookean { mu, lambda: lambda + mu }
    }

    /// Linear elasticity with this material's Lamé parameters (μ, λ), for small-strain
    /// checks such as beam theory.
    pub fn linear_elastic(&self) -> LinearElastic {
        let (mu, lambda) = self.lame();
        LinearElastic { mu, lambda }
    }

    /// Checks that the constants describe a stable isotropic solid; names the bad value.
    pub fn check(&self) -> Result<(), String> {
        if !(self.youngs_modulus > 0.0 && self.youngs_modulus.is_finite()) {
            return Err(format!(
                "youngs_modulus = {} must be a positive number of Pa",
                self.youngs_modulus
            ));
        }
        if !(self.poisson_ratio > -1.0 && self.poisson_ratio < 0.5) {
            return Err(format!("poisson_ratio = {} must lie in (-1, 0.5)", self.poisson_ratio));
        }
        if !(self.density > 0.0 && self.density.is_finite()) {
            return Err(format!("density = {} must be a positive number of kg/m³", self.density));
        }
        Ok(())
    }
}

/// The Levi-Civita symbol ε_ijk for indices in 0..3.
pub fn levi_civita(i: usize, j: usize, k: usize) -> Real {
    if i == j || j == k || i == k {
        0.0
    } else if (i + 1) % 3 == j {
        1.0
    } else {
        -1.0
    }
}

#[cfg(test)]
pub(crate) mod testing {
    use super::*;

    /// Central finite differences of `energy` and of `stress` at `f`, compared with the
    /// analytic stress and Hessian; returns the largest relative errors.
    pub fn fd_errors(
        f: Mat3,
        energy: impl Fn(&Mat3) -> Real,
        stress: impl Fn(&Mat3) -> Mat3,
        hessian: impl Fn(&Mat3) -> Mat9,
    ) -> (Real, Real) {
        let h = 1e-6;
        let p = stress(&f);
        let hh = hessian(&f);
        let (mut ep, mut eh, mut sp, mut sh) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for t in 0..3 {
            for u in 0..3 {
                let mut fp = f;
                let mut fm = f;
                fp[t][u] += h;
                fm[t][u] -= h;
                let d = (energy(&fp) - energy(&fm)) / (2.0 * h);
                ep = ep.max((d - p[t][u]).abs());
                sp = sp.max(p[t][u].abs());
                let (pp, pm) = (stress(&fp), stress(&fm));
                for r in 0..3 {
                    for s in 0..3 {
                        let d = (pp[r][s] - pm[r][s]) / (2.0 * h);
                        eh = eh.max((d - hh[3 * r + s][3 * t + u]).abs());
                        sh = sh.max(hh[3 * r + s][3 * t + u].abs());
                    }
                }
            }
        }
        (ep / sp.max(1.0), eh / sh.max(1.0))
    }

    /// A fixed, clearly non-trivial deformation gradient (stretch, shear, rotation).
    pub fn sample_f() -> Mat3 {
        [[1.1, 0.2, -0.05], [0.03, 0.9, 0.15], [-0.1, 0.07, 1.2]]
    }
}
