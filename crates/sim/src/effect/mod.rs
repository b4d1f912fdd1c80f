//! Scene effects as energy terms. A scene builds only the effects it lists; each one adds
//! its energy, gradient and Hessian in z and nothing else runs (the design rule
//! "simulate only the effects a scene calls for"). Every effect here is checked against
//! finite differences of its own energy (tests below).
//!
//! An effect sees the step through a [`StepContext`]: the body's subspace, the state at the
//! start of the step (for damping and lagged friction) and the time at the end of the step
//! (for keyframed pins and kinematic obstacles: implicit Euler evaluates forces there).

mod contact;
mod damping;
mod force;
mod motion;
mod pin;
mod terms;

pub use contact::{
    BodyContact, ContactCloud, ContactLaw, Floor, Obstacle, ObstacleShape, Obstacles,
    contact_spacing,
};
pub use damping::RayleighDamping;
pub use force::{Force, ForceKind};
pub use motion::{Keyframe, Motion};
pub use pin::Pin;
pub use terms::{EffectTerms, PointHessians};

use nalgebra::{DVector, Vector3};

use crate::{Real, Subspace};

/// What an effect may read about the step being solved.
#[derive(Debug, Clone, Copy)]
pub struct StepContext<'a> {
    /// The body's precomputed kinematics.
    pub space: &'a Subspace,
    /// z at the start of the step.
    pub z_start: &'a DVector<Real>,
    /// ż at the start of the step.
    pub zdot_start: &'a DVector<Real>,
    /// Time step h, s.
    pub dt: Real,
    /// Time at the end of the step t_{n+1}, s.
    pub time: Real,
}

/// A term of a scene, evaluated in a body's subspace.
pub trait Effect: Send + Sync + std::fmt::Debug {
    /// Short name, used as the energy column in reports.
    fn name(&self) -> &'static str;
    /// Captures what the term lags over a step (friction normal forces, contact
    /// candidates, wind drag); called once before the Newton iterations.
    fn begin_step(&mut self, _ctx: &StepContext<'_>) {}
    /// Energy at `z` (J); adds the gradient/Hessian to `terms` where requested.
    fn evaluate(
        &self,
        ctx: &StepContext<'_>,
        z: &DVector<Real>,
        terms: &mut EffectTerms<'_>,
    ) -> Real;
    /// Whether the energy is a potential (counted in the total energy of reports); false
    /// for damping, friction and lagged forces, which are per-step pseudo-potentials.
    fn conservative(&self) -> bool {
        true
    }
    /// Called with the state a step ended in; returns true when the term changed its own
    /// parameters and wants the step solved again (adaptive contact stiffening).
    fn after_solve(&mut self, _ctx: &StepContext<'_>, _z: &DVector<Real>) -> bool {
        false
    }
    /// The term's potential energy at `z` (J): the whole energy for conservative terms,
    /// the penalty part for contacts with friction, 0 for damping and lagged forces.
    fn potential(&self, ctx: &StepContext<'_>, z: &DVector<Real>) -> Real {
        if self.conservative() { self.evaluate(ctx, z, &mut EffectTerms::none()) } else { 0.0 }
    }
    /// Whether the Hessian is the same at every z and step (pins, damping; zero for forces
    /// and gravity), so fast mode can factorise it once with the elastic one.
    fn constant_hessian(&self) -> bool {
        false
    }
    /// Whether the term can feed energy into the body (moving pins and obstacles, wind,
    /// other bodies). When no effect of a body can, its total energy must not grow over a
    /// step (implicit Euler only dissipates), and a step where it does is treated as failed.
    fn supplies_energy(&self) -> bool {
        false
    }
    /// Contact proximity queries made since the last call (narrow-phase point tests
    /// against obstacles or other bodies), then resets the count.
    fn take_queries(&self) -> usize {
        0
    }
}

/// Uniform gravity, E = −Σ_p m_p g · x_p over cubature points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gravity {
    /// Acceleration, m/s².
    pub acceleration: [Real; 3],
}

impl Effect for Gravity {
    fn name(&self) -> &'static str {
        "gravity"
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
        let s = ctx.space;
        let g = Vector3::from(self.acceleration);
        let f = s.mass_weighted_q();
        // E = −g · (Σ m_p X_p + Zmat Σ m_p q_p): linear in z.
        let n4 = s.block();
        let mut energy = -g.dot(&s.first_moment());
        for r in 0..3 {
            let zr = &z.as_slice()[r * n4..(r + 1) * n4];
            energy -= g[r] * crate::subspace::dot(zr, f);
        }
        if let Some(grad) = terms.gradient.as_deref_mut() {
            for r in 0..3 {
                for a in 0..n4 {
                    grad[r * n4 + a] -= g[r] * f[a];
                }
            }
        }
        energy
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::test_fixture::{ToyStep, check_effect};

    #[test]
    fn gravity_gradient_matches_finite_differences() {
        let t = ToyStep::random(2);
        let (z, ctx) = (&t.z, t.ctx(0.01));
        check_effect(&Gravity { acceleration: [0.0, -9.81, 0.0] }, &ctx, z, true);
    }

    #[test]
    fn gravity_energy_of_a_translation_is_m_g_h() {
        let t = ToyStep::at_rest();
        let (s, zero, ctx) = (&t.space, &t.z, t.ctx(0.0));
        let mut z = DVector::zeros(s.dim());
        // Raise by 1 m along y: row block 1, rigid column (0.5), offset entry.
        z[s.block() + 15] = 2.0;
        let g = Gravity { acceleration: [0.0, -9.81, 0.0] };
        let e0 = g.evaluate(&ctx, zero, &mut EffectTerms::none());
        let e1 = g.evaluate(&ctx, &z, &mut EffectTerms::none());
        assert!(((e1 - e0) - s.total_mass * 9.81).abs() < 1e-9 * s.total_mass);
    }
}
