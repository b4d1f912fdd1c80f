//! The trait every hyperelastic model implements, so a body (the subspace [`crate::Body`]
//! or the reference FEM's) is written once and monomorphised per model: static dispatch,
//! no cost over calling the model directly.

use super::{Mat3, Mat9};
use crate::Real;

/// A hyperelastic energy density as the triplet energy / first Piola–Kirchhoff stress /
/// Hessian in F (STYLE.md habit 12; PAPER.md §3), F row-major, the Hessian indexed by
/// 3r + s on both sides. Implemented by [`super::NeoHookean`] and [`super::LinearElastic`].
///
/// `Send + Sync` because bodies evaluate their points in parallel; `Copy` because a body
/// keeps one per cubature point where the material varies by region.
pub trait ElasticMaterial: std::fmt::Debug + Clone + Copy + Send + Sync {
    /// Energy density ψ(F), J/m³.
    fn energy(&self, f: &Mat3) -> Real;

    /// ψ(I + D), J/m³, from the displacement gradient D. A model whose F form loses the
    /// small-strain terms to round-off overrides it with a form written in D; the default
    /// forms F = I + D and calls [`ElasticMaterial::energy`].
    fn energy_of_displacement_gradient(&self, d: &Mat3) -> Real {
        let f = std::array::from_fn(|r| std::array::from_fn(|c| d[r][c] + Real::from(r == c)));
        self.energy(&f)
    }

    /// First Piola–Kirchhoff stress P = ∂ψ/∂F, Pa.
    fn stress(&self, f: &Mat3) -> Mat3;

    /// ∂²ψ/∂F², Pa (9 × 9, indexed by (3r + s, 3t + u)); may be indefinite.
    fn hessian(&self, f: &Mat3) -> Mat9;
}
