//! Rayleigh damping D = α M + β K₀ (K₀ the elastic Hessian at rest), as the per-step
//! pseudo-potential (z − z_n)ᵀ D (z − z_n) / 2h, so implicit Euler solves
//! M a + D v + ∇E = f at the end of the step.

use nalgebra::{DMatrix, DVector};

use super::{Effect, EffectTerms, StepContext};
use crate::Real;

/// Mass- and stiffness-proportional damping of one body.
#[derive(Debug, Clone)]
pub struct RayleighDamping {
    /// α, 1/s.
    pub mass: Real,
    /// β, s.
    pub stiffness: Real,
    /// D = α M + β K₀ (12K × 12K).
    matrix: DMatrix<Real>,
}

impl RayleighDamping {
    /// Builds D from the body's mass block and its rest elastic Hessian `k0`.
    pub fn new(
        space: &crate::Subspace,
        k0: &DMatrix<Real>,
        mass: Real,
        stiffness: Real,
    ) -> RayleighDamping {
        let mut matrix = k0 * stiffness;
        space.add_mass(&mut matrix, mass);
        RayleighDamping { mass, stiffness, matrix }
    }
}

impl Effect for RayleighDamping {
    fn name(&self) -> &'static str {
        "damping"
    }

    fn constant_hessian(&self) -> bool {
        true
    }

    fn evaluate(
        &self,
        ctx: &StepContext<'_>,
        z: &DVector<Real>,
        terms: &mut EffectTerms<'_>,
    ) -> Real {
        let d = z - ctx.z_start;
        let dd = &self.matrix * &d;
        if let Some(g) = terms.gradient.as_deref_mut() {
            g.axpy(1.0 / ctx.dt, &dd, 1.0);
        }
        if let Some(h) = terms.hessian.as_deref_mut() {
            *h += &self.matrix / ctx.dt;
        }
        0.5 * d.dot(&dd) / ctx.dt
    }

    fn conservative(&self) -> bool {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_fixture::{ToyStep, check_effect};

    #[test]
    fn damping_matches_finite_differences() {
        let t = ToyStep::random(8);
        let (s, z, ctx) = (&t.space, &t.z, t.ctx(0.01));
        let k0 = DMatrix::from_fn(s.dim(), s.dim(), |i, j| if i == j { 2.0 } else { 0.0 });
        check_effect(&RayleighDamping::new(s, &k0, 0.5, 0.01), &ctx, z, true);
    }
}
