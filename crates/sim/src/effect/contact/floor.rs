//! A half-space floor with lagged friction.

use nalgebra::{DVector, Vector3};

use super::{ContactLaw, Lag, PositionsMemo, Stiffening};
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
    positions: PositionsMemo,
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
            positions: PositionsMemo::default(),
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
        let starts = self.positions.positions(s, ctx.z_start);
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
        for (c, x) in self.positions.positions(s, z).iter().enumerate() {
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
        let deepest = self.deepest(&self.positions.positions(s, z));
        self.stiffening.stiffen(deepest, &self.law, s)
    }

    fn potential(&self, ctx: &StepContext<'_>, z: &DVector<Real>) -> Real {
        let s = ctx.space;
        let kappa = self.kappa(ctx);
        self.positions
            .positions(s, z)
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

    /// The remembered positions never stand in for another z or another subspace: a floor
    /// evaluated at z₁, z₂, z₁ again, and then on a second body, agrees with fresh floors
    /// there, bit for bit.
    #[test]
    fn remembered_positions_follow_z_and_the_subspace() {
        let (a, mut b) = (ToyStep::random(4), ToyStep::random(4));
        // The same body 3 cm lower: the same z maps to other positions.
        b.space.contact_rest.iter_mut().for_each(|x| x[1] -= 0.03);
        let mut floor = Floor::new(0.0, 1, law(0.0));
        floor.begin_step(&a.ctx(0.01));
        let energy = |f: &Floor, t: &ToyStep, z: &DVector<Real>| {
            f.evaluate(&t.ctx(0.01), z, &mut EffectTerms::none())
        };
        let fresh = |t: &ToyStep, z: &DVector<Real>| {
            let mut f = Floor::new(0.0, 1, law(0.0));
            f.begin_step(&a.ctx(0.01));
            energy(&f, t, z)
        };
        for (t, z) in [(&a, &a.z), (&a, &a.z0), (&a, &a.z), (&b, &a.z), (&b, &b.z0)] {
            let (remembered, expected) = (energy(&floor, t, z), fresh(t, z));
            assert_eq!(remembered.to_bits(), expected.to_bits());
        }
        assert_ne!(fresh(&a, &a.z), fresh(&b, &a.z), "the lower body sinks deeper");
        assert!(fresh(&a, &a.z) > 0.0, "the toy cloud straddles the floor");
    }
}
