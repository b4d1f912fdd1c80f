//! Object–object contact: surface samples as spheres, a parry3d BVH broad phase.

use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::{DVector, Matrix3, Point3, Vector3};
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::partitioning::{Bvh, BvhBuildStrategy};

use super::{ContactLaw, Lag, contact_point};
use crate::effect::{Effect, EffectTerms, StepContext};
use crate::{Real, Subspace};

/// The contact points of the other bodies, as one body sees them during its solve.
#[derive(Debug, Clone, Default)]
pub struct ContactCloud {
    /// World positions (latest state), m.
    pub positions: Vec<Vector3<Real>>,
    /// Each point's displacement over its latest step (its surface motion), m.
    pub shifts: Vec<Vector3<Real>>,
    /// Contact radius of each point (half its sample spacing × the radius scale), m.
    pub radii: Vec<Real>,
}

/// Object–object contact of one body against the others' contact points: each point is a
/// sphere of radius `radius_scale` × the body's contact-point spacing; pairs closer than
/// the sum of radii repel by the penalty. A parry3d BVH over the others' points finds the
/// candidate pairs once per step (within the distance the body can travel in the step).
///
/// Coupling is lagged (Gauss–Seidel): bodies are solved in order, each against the others'
/// latest positions, so the solve of each stays 12K-dimensional.
#[derive(Debug)]
pub struct BodyContact {
    /// Penalty and friction.
    pub law: ContactLaw,
    /// Own contact radius, m.
    pub radius: Real,
    cloud: ContactCloud,
    /// Candidate (own point, other point) pairs with lagged friction.
    pairs: Vec<(usize, usize, Option<Lag>)>,
    queries: AtomicUsize,
}

impl BodyContact {
    /// Contact for a body whose contact points are spaced `spacing` apart (m).
    pub fn new(law: ContactLaw, spacing: Real, radius_scale: Real) -> BodyContact {
        BodyContact {
            law,
            radius: spacing * radius_scale,
            cloud: ContactCloud::default(),
            pairs: Vec::new(),
            queries: AtomicUsize::new(0),
        }
    }

    /// From other point `j` to `x`: the offset, its length and the signed separation of
    /// the two contact spheres (negative when they overlap), m.
    fn separation(&self, x: &Vector3<Real>, j: usize) -> (Vector3<Real>, Real, Real) {
        let d = x - self.cloud.positions[j];
        let dist = d.norm();
        (d, dist, dist - self.radius - self.cloud.radii[j])
    }

    /// Sets the other bodies' points for the next step.
    pub fn set_others(&mut self, cloud: ContactCloud) {
        self.cloud = cloud;
    }
}

impl Effect for BodyContact {
    fn name(&self) -> &'static str {
        "contact"
    }

    fn begin_step(&mut self, ctx: &StepContext<'_>) {
        self.pairs.clear();
        let s = ctx.space;
        if self.cloud.positions.is_empty() {
            return;
        }
        let leaves: Vec<Aabb> = self
            .cloud
            .positions
            .iter()
            .zip(&self.cloud.radii)
            .map(|(p, r)| Aabb::from_half_extents(Point3::from(*p), Vector3::repeat(*r)))
            .collect();
        let bvh = Bvh::from_leaves(BvhBuildStrategy::default(), &leaves);
        let kappa = self.law.point_stiffness(ctx);
        let mut n = 0;
        for c in 0..s.contact_rest.len() {
            let x0 = s.contact_position(c, ctx.z_start);
            let v = s.contact_velocity(c, ctx.zdot_start);
            // Reach: own radius plus twice the predicted travel and a margin of one radius.
            let reach = 2.0 * self.radius + 2.0 * v.norm() * ctx.dt;
            let probe = Aabb::from_half_extents(Point3::from(x0), Vector3::repeat(reach));
            n += 1;
            for j in bvh.intersect_aabb(&probe) {
                let j = j as usize;
                let (d, dist, sd) = self.separation(&x0, j);
                let lag = (sd < 0.0 && dist > 0.0).then(|| Lag {
                    point: c,
                    lambda: -kappa * sd,
                    normal: d / dist,
                    shift: self.cloud.shifts[j],
                });
                self.pairs.push((c, j, lag));
            }
        }
        self.queries.fetch_add(n, Ordering::Relaxed);
    }

    fn evaluate(
        &self,
        ctx: &StepContext<'_>,
        z: &DVector<Real>,
        terms: &mut EffectTerms<'_>,
    ) -> Real {
        let s = ctx.space;
        let n4 = s.block();
        let kappa = self.law.point_stiffness(ctx);
        let mut energy = 0.0;
        // Pairs are grouped by own point (begin_step pushes them in point order): sum each
        // point's ∂E/∂x and ∂²E/∂x² over its pairs, then lift once through q.
        let mut start = 0;
        while start < self.pairs.len() {
            let c = self.pairs[start].0;
            let end = start + self.pairs[start..].iter().take_while(|p| p.0 == c).count();
            let (x, q) = contact_point(s, c, z);
            let x0 = contact_point(s, c, ctx.z_start).0;
            let (mut g, mut h) = (Vector3::zeros(), Matrix3::zeros());
            for (_, j, lag) in &self.pairs[start..end] {
                let (d, dist, sd) = self.separation(&x, *j);
                let terms_x = [
                    (dist > 0.0).then(|| self.law.penalty_x(kappa, sd, &(d / dist))).flatten(),
                    lag.as_ref().and_then(|lag| self.law.friction_x(lag, &x, &x0, ctx.dt)),
                ];
                for (e, gx, hx) in terms_x.into_iter().flatten() {
                    energy += e;
                    g += gx;
                    h += hx;
                }
            }
            if g != Vector3::zeros() || h != Matrix3::zeros() {
                terms.add_point(n4, q, &g, Some(&h));
            }
            start = end;
        }
        self.queries.fetch_add(self.pairs.len(), Ordering::Relaxed);
        energy
    }

    fn conservative(&self) -> bool {
        self.law.friction <= 0.0
    }

    fn supplies_energy(&self) -> bool {
        true
    }

    fn potential(&self, ctx: &StepContext<'_>, z: &DVector<Real>) -> Real {
        let s = ctx.space;
        let kappa = self.law.point_stiffness(ctx);
        self.pairs
            .iter()
            .map(|(c, j, _)| {
                let sd = self.separation(&s.contact_position(*c, z), *j).2;
                if sd < 0.0 { 0.5 * kappa * sd * sd } else { 0.0 }
            })
            .sum()
    }

    fn take_queries(&self) -> usize {
        self.queries.swap(0, Ordering::Relaxed)
    }
}

/// Mean distance from each contact point to its nearest neighbour at rest, m: the sample
/// spacing that sets a body's contact radius.
pub fn contact_spacing(s: &Subspace) -> Real {
    let pts: Vec<Vector3<Real>> = s.contact_rest.iter().map(|p| Vector3::from(*p)).collect();
    if pts.len() < 2 {
        return 0.01 * s.size;
    }
    let leaves: Vec<Aabb> =
        pts.iter().map(|p| Aabb::new(Point3::from(*p), Point3::from(*p))).collect();
    let bvh = Bvh::from_leaves(BvhBuildStrategy::default(), &leaves);
    let mut total = 0.0;
    for (i, p) in pts.iter().enumerate() {
        let mut reach = 0.02 * s.size.max(1e-9);
        loop {
            let probe = Aabb::from_half_extents(Point3::from(*p), Vector3::repeat(reach));
            let best = bvh
                .intersect_aabb(&probe)
                .filter(|&j| j as usize != i)
                .map(|j| (pts[j as usize] - p).norm())
                .fold(Real::INFINITY, Real::min);
            if best <= reach || reach > 4.0 * s.size {
                total += best.min(s.size);
                break;
            }
            reach *= 2.0;
        }
    }
    total / pts.len() as Real
}

#[cfg(test)]
mod tests {
    use super::super::tests::law;
    use super::*;
    use crate::effect::Effect;
    use crate::test_fixture::{ToyStep, check_effect};

    #[test]
    fn body_contact_matches_finite_differences() {
        let t = ToyStep::random(6);
        let (s, z, ctx) = (&t.space, &t.z, t.ctx(0.01));
        let spacing = contact_spacing(s);
        assert!(spacing > 0.0 && spacing < s.size);
        let mut bc = BodyContact::new(law(0.3), spacing, 0.6);
        let positions: Vec<Vector3<Real>> =
            (0..30).map(|i| Vector3::new(-0.2 + 0.013 * i as Real, 0.01, 0.0)).collect();
        bc.set_others(ContactCloud {
            shifts: vec![Vector3::new(0.001, 0.0, 0.0); positions.len()],
            radii: vec![0.05; positions.len()],
            positions,
        });
        bc.begin_step(&ctx);
        assert!(bc.pairs.iter().any(|p| p.2.is_some()));
        check_effect(&bc, &ctx, z, false);
    }
}
