//! A half-space floor with lagged friction.

use nalgebra::{DVector, Vector3};

use super::{ContactLaw, Lag, Stiffening};
use crate::Real;
use crate::effect::{Effect, EffectTerms, StepContext};

/// A half-space floor along `axis` at `height`.
#[derive(Debug, Clone, PartialEq)]
pub struct Floor {
    /// Floor height along `axis`, m.
    pub height: Real,
    /// 0 = x, 1 = y, 2 = z.
    pub axis: usize,
    /// Penalty and friction.
    pub law: ContactLaw,
    lags: Vec<Lag>,
    /// Each lagged point's position at the start of the step (the slip's origin), beside
    /// `lags`: fixed over the step, so not mapped again at every evaluation.
    lag_starts: Vec<Vector3<Real>>,
    stiffening: Stiffening,
}

impl Floor {
    /// A floor with no friction history.
    pub fn new(height: Real, axis: usize, law: ContactLaw) -> Floor {
        Floor {
            height,
            axis,
            law,
            lags: Vec::new(),
            lag_starts: Vec::new(),
            stiffening: Stiffening::default(),
        }
    }

    /// Deepest penetration among contact points at `positions` (0 when none touches), m.
    fn deepest(&self, positions: &[Vector3<Real>]) -> Real {
        positions.iter().map(|x| self.height - x[self.axis]).fold(0.0, Real::max)
    }

    fn kappa(&self, ctx: &StepContext<'_>) -> Real {
        self.law.point_stiffness(ctx) * self.stiffening.boost
    }
}

impl Effect for Floor {
    fn name(&self) -> &'static str {
        "floor"
    }

    fn begin_step(&mut self, ctx: &StepContext<'_>) {
        self.lags.clear();
        self.lag_starts.clear();
        let s = ctx.space;
        let starts = s.contact_positions(ctx.z_start);
        self.stiffening.relax(self.deepest(&starts), &self.law, s);
        if self.law.friction <= 0.0 {
            return;
        }
        let kappa = self.kappa(ctx);
        let mut normal = Vector3::zeros();
        normal[self.axis] = 1.0;
        for (c, x) in starts.iter().enumerate() {
            let sd = x[self.axis] - self.height;
            if sd < 0.0 {
                self.lags.push(Lag {
                    point: c,
                    lambda: -kappa * sd,
                    normal,
                    shift: Vector3::zeros(),
                });
                self.lag_starts.push(*x);
            }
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
        let kappa = self.kappa(ctx);
        let mut normal = Vector3::zeros();
        normal[self.axis] = 1.0;
        let mut energy = 0.0;
        // The lags are in point order (begin_step): each point's penalty and friction are
        // added one after the other, so its Hessian terms share one entry.
        let mut lags = self.lags.iter().zip(&self.lag_starts).peekable();
        for (c, x) in s.contact_positions(z).iter().enumerate() {
            let q = s.contact_q(c);
            energy += self.law.penalty(kappa, x[self.axis] - self.height, &normal, n4, q, terms);
            if let Some((lag, x0)) = lags.next_if(|(lag, _)| lag.point == c) {
                energy += self.law.friction_term(lag, x, x0, ctx.dt, n4, q, terms);
            }
        }
        energy
    }

    fn conservative(&self) -> bool {
        self.law.friction <= 0.0
    }

    fn after_solve(&mut self, ctx: &StepContext<'_>, z: &DVector<Real>) -> bool {
        let s = ctx.space;
        self.stiffening.stiffen(self.deepest(&s.contact_positions(z)), &self.law, s)
    }

    fn potential(&self, ctx: &StepContext<'_>, z: &DVector<Real>) -> Real {
        let s = ctx.space;
        let kappa = self.kappa(ctx);
        s.contact_positions(z)
            .iter()
            .map(|x| {
                let sd = x[self.axis] - self.height;
                if sd < 0.0 { 0.5 * kappa * sd * sd } else { 0.0 }
            })
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::law;
    use super::*;
    use crate::effect::Effect;
    use crate::test_fixture::{ToyStep, check_effect};

    #[test]
    fn floor_with_friction_matches_finite_differences() {
        let t = ToyStep::random(4);
        let (z, ctx) = (&t.z, t.ctx(0.01));
        let mut floor = Floor::new(0.0, 1, law(0.5));
        floor.begin_step(&ctx);
        assert!(!floor.lags.is_empty(), "the toy cloud straddles the floor");
        check_effect(&floor, &ctx, z, true);
    }
}
