//! External forces: a constant force spread by mass, a force at a point, and wind.

use nalgebra::{DVector, Vector3};

use super::{Effect, EffectTerms, StepContext};
use crate::Real;

/// What kind of force.
#[derive(Debug, Clone, PartialEq)]
pub enum ForceKind {
    /// A total force (N) spread over the body by mass, like a uniform field.
    Constant([Real; 3]),
    /// A force (N) at the surface contact point nearest to a rest position (m).
    Point([Real; 3], [Real; 3]),
    /// Wind of this velocity (m/s): linear drag `drag` (N·s/m per m² of surface) on each
    /// contact point's share of the surface, from its velocity at the start of the step.
    Wind([Real; 3], Real),
}

/// One external force on one body.
#[derive(Debug, Clone)]
pub struct Force {
    /// The force.
    pub kind: ForceKind,
    /// For `Point`: the contact point it acts on.
    point: usize,
    /// For `Wind`: the lagged force per contact point, N.
    lagged: Vec<Vector3<Real>>,
}

impl Force {
    /// A force on `space`'s body.
    pub fn new(kind: ForceKind, space: &crate::Subspace) -> Force {
        let point = match &kind {
            ForceKind::Point(_, at) => space
                .contact_rest
                .iter()
                .enumerate()
                .map(|(i, x)| (i, (Vector3::from(*x) - Vector3::from(*at)).norm_squared()))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map_or(0, |p| p.0),
            _ => 0,
        };
        Force { kind, point, lagged: Vec::new() }
    }
}

impl Effect for Force {
    fn name(&self) -> &'static str {
        "forces"
    }

    fn constant_hessian(&self) -> bool {
        true
    }

    fn begin_step(&mut self, ctx: &StepContext<'_>) {
        if let ForceKind::Wind(w, drag) = &self.kind {
            let s = ctx.space;
            let share = s.surface_area / s.contact_rest.len().max(1) as Real;
            let w = Vector3::from(*w);
            self.lagged = (0..s.contact_rest.len())
                .map(|c| (w - s.contact_velocity(c, ctx.zdot_start)) * (drag * share))
                .collect();
        }
    }

    fn evaluate(
        &self,
        ctx: &StepContext<'_>,
        z: &DVector<Real>,
        terms: &mut EffectTerms<'_>,
    ) -> Real {
        let s = ctx.space;
        let n4 = s.block();
        let mut energy = 0.0;
        let mut push =
            |f: &Vector3<Real>, rest: &[Real; 3], q: &[Real], terms: &mut EffectTerms<'_>| {
                energy -= f.dot(&Vector3::from(s.map_point(rest, q, z)));
                terms.add_point(n4, q, &(-f), None);
            };
        match &self.kind {
            ForceKind::Constant(f) => {
                // Σ_p (m_p/M) x_p = (Σ m_p X_p + Zmat Σ m_p q_p) / M, one lifted point.
                let m = s.total_mass;
                let rest = s.first_moment() / m;
                let q: Vec<Real> = s.mass_weighted_q().iter().map(|v| v / m).collect();
                push(&Vector3::from(*f), &[rest.x, rest.y, rest.z], &q, terms);
            }
            ForceKind::Point(f, _) => {
                let c = self.point;
                push(&Vector3::from(*f), &s.contact_rest[c], s.contact_q(c), terms);
            }
            ForceKind::Wind(..) => {
                for (c, f) in self.lagged.iter().enumerate() {
                    push(f, &s.contact_rest[c], s.contact_q(c), terms);
                }
            }
        }
        energy
    }

    fn conservative(&self) -> bool {
        !matches!(self.kind, ForceKind::Wind(..))
    }

    fn supplies_energy(&self) -> bool {
        matches!(self.kind, ForceKind::Wind(..))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_fixture::{ToyStep, check_effect};

    #[test]
    fn forces_match_finite_differences() {
        let t = ToyStep::random(9);
        let (s, z, ctx) = (&t.space, &t.z, t.ctx(0.01));
        for kind in [
            ForceKind::Constant([1.0, 2.0, -3.0]),
            ForceKind::Point([0.0, 5.0, 0.0], [0.2, 0.2, 0.2]),
            ForceKind::Wind([3.0, 0.0, 0.0], 0.8),
        ] {
            let mut f = Force::new(kind, s);
            f.begin_step(&ctx);
            check_effect(&f, &ctx, z, true);
        }
    }

    #[test]
    fn a_constant_force_accelerates_the_centre_of_mass_by_f_over_m() {
        let t = ToyStep::at_rest();
        let (s, zero, ctx) = (&t.space, &t.z, t.ctx(0.0));
        let f = Force::new(ForceKind::Constant([0.0, 0.0, 2.0]), s);
        let mut g = DVector::zeros(s.dim());
        f.evaluate(&ctx, zero, &mut EffectTerms::new(Some(&mut g), None));
        // The generalised force along a uniform z-translation t is −gᵀt = F_z.
        let mut t = DVector::zeros(s.dim());
        let w = s.q[4 * (s.columns - 1) + 3];
        t[2 * s.block() + 4 * (s.columns - 1) + 3] = 1.0 / w;
        assert!((-g.dot(&t) - 2.0).abs() < 1e-9);
    }
}
