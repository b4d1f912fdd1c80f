//! Static and kinematic obstacles through parry3d, linearised per step.

use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::{DVector, Isometry3, Point3, Vector3};
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::query::PointQuery;
use parry3d_f64::shape::{SharedShape, TriMeshFlags};

use super::{ContactLaw, Lag, contact_point};
use crate::Real;
use crate::effect::{Effect, EffectTerms, Motion, StepContext};

/// The geometry of an obstacle, in its own frame (m).
#[derive(Debug, Clone, PartialEq)]
pub enum ObstacleShape {
    /// A sphere of this radius.
    Sphere(Real),
    /// A box with these half extents.
    Box([Real; 3]),
    /// A capsule along y: half height of the segment, radius.
    Capsule(Real, Real),
    /// A cylinder along y: half height, radius.
    Cylinder(Real, Real),
    /// A closed, consistently oriented triangle mesh (vertices, triangles). Inside is
    /// decided by parry's pseudo-normals, exact only for closed meshes.
    Mesh(Vec<[Real; 3]>, Vec<[u32; 3]>),
}

impl ObstacleShape {
    fn build(&self) -> Result<SharedShape, String> {
        let positive = |v: &[Real]| v.iter().all(|x| *x > 0.0 && x.is_finite());
        Ok(match self {
            ObstacleShape::Sphere(r) if positive(&[*r]) => SharedShape::ball(*r),
            ObstacleShape::Box(h) if positive(h) => SharedShape::cuboid(h[0], h[1], h[2]),
            ObstacleShape::Capsule(hh, r) if positive(&[*hh, *r]) => {
                SharedShape::capsule_y(*hh, *r)
            }
            ObstacleShape::Cylinder(hh, r) if positive(&[*hh, *r]) => {
                SharedShape::cylinder(*hh, *r)
            }
            ObstacleShape::Mesh(v, f) => {
                let pts = v.iter().map(|p| Point3::from(*p)).collect();
                SharedShape::trimesh_with_flags(
                    pts,
                    f.clone(),
                    TriMeshFlags::ORIENTED | TriMeshFlags::MERGE_DUPLICATE_VERTICES,
                )
                .map_err(|e| format!("the obstacle mesh is unusable: {e}"))?
            }
            other => return Err(format!("{other:?} needs positive, finite sizes")),
        })
    }
}

/// One static or kinematic obstacle.
#[derive(Clone)]
pub struct Obstacle {
    /// Name in errors.
    pub name: String,
    shape: SharedShape,
    /// Placement at t = 0 (rotation about and translation to `position`).
    rest: Isometry3<Real>,
    /// Motion about the obstacle's position.
    motion: Motion,
    /// Penalty and friction against this obstacle.
    pub law: ContactLaw,
}

impl std::fmt::Debug for Obstacle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Obstacle").field("name", &self.name).field("motion", &self.motion).finish()
    }
}

impl Obstacle {
    /// An obstacle placed at `position` (m) with `rotation` (axis × angle, rad), moving by
    /// `motion`. Fails with the reason when the shape is degenerate.
    pub fn new(
        name: impl Into<String>,
        shape: &ObstacleShape,
        position: [Real; 3],
        rotation: [Real; 3],
        motion: Motion,
        law: ContactLaw,
    ) -> Result<Obstacle, String> {
        motion.check()?;
        Ok(Obstacle {
            name: name.into(),
            shape: shape.build()?,
            rest: Isometry3::new(Vector3::from(position), Vector3::from(rotation)),
            motion,
            law,
        })
    }

    /// World pose at `time`.
    pub fn pose(&self, time: Real) -> Isometry3<Real> {
        self.motion.at(time, &self.rest.translation.vector) * self.rest
    }

    /// Signed distance (negative inside) and outward normal of world point `x` at pose
    /// `pose`; `None` when `x` is exactly on the surface.
    pub fn signed_distance(
        &self,
        pose: &Isometry3<Real>,
        x: &Vector3<Real>,
    ) -> Option<(Real, Vector3<Real>)> {
        let p = Point3::from(*x);
        let proj = self.shape.project_point(pose, &p, false);
        let d = proj.point - p;
        let len = d.norm();
        if len < 1e-15 {
            return None;
        }
        Some(if proj.is_inside { (-len, d / len) } else { (len, -d / len) })
    }

    /// The obstacle's surface as triangles in its own frame (for previews and animation
    /// files; spheres and capsules tessellated at 24 × 12).
    pub fn local_surface(&self) -> (Vec<[Real; 3]>, Vec<[u32; 3]>) {
        let (pts, faces) = if let Some(b) = self.shape.as_cuboid() {
            b.to_trimesh()
        } else if let Some(b) = self.shape.as_ball() {
            b.to_trimesh(24, 12)
        } else if let Some(c) = self.shape.as_capsule() {
            c.to_trimesh(24, 12)
        } else if let Some(c) = self.shape.as_cylinder() {
            c.to_trimesh(24)
        } else if let Some(m) = self.shape.as_trimesh() {
            (m.vertices().to_vec(), m.indices().to_vec())
        } else {
            (Vec::new(), Vec::new())
        };
        (pts.iter().map(|p| [p.x, p.y, p.z]).collect(), faces)
    }

    /// World bounding box at `pose`.
    pub fn aabb(&self, pose: &Isometry3<Real>) -> Aabb {
        self.shape.compute_aabb(pose)
    }
}

/// A contact point near an obstacle at the start of a step, with the obstacle's tangent
/// plane there (in the obstacle's frame, so it moves with a kinematic obstacle).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Candidate {
    obstacle: usize,
    point: usize,
    /// Closest obstacle point at the start of the step, obstacle frame.
    anchor: Point3<Real>,
    /// Outward normal there, obstacle frame.
    normal: Vector3<Real>,
    /// Lagged friction, when the point was already pressing at the start.
    lag: Option<Lag>,
}

impl Candidate {
    /// Signed distance of `x` (m) from the candidate's tangent plane carried to the
    /// obstacle's `pose`, and the plane's outward normal.
    fn signed_distance(&self, pose: &Isometry3<Real>, x: &Vector3<Real>) -> (Real, Vector3<Real>) {
        let normal = pose.transform_vector(&self.normal);
        (normal.dot(&(x - pose.transform_point(&self.anchor).coords)), normal)
    }
}

/// Every obstacle of a scene against one body.
///
/// Once per step, every contact point within reach of an obstacle (its travel over the
/// step plus a margin) is projected onto it with parry3d; during the Newton iterations the
/// point is held on the outer side of the obstacle's tangent plane at that projection,
/// carried along with the obstacle's motion. Linearising the obstacle per step is what keeps
/// a fast point from tunnelling through a thin obstacle: the side is decided where the
/// point was, not where the predictor threw it.
#[derive(Debug)]
pub struct Obstacles {
    /// The obstacles.
    pub list: Vec<Obstacle>,
    candidates: Vec<Candidate>,
    queries: AtomicUsize,
}

impl Obstacles {
    /// The obstacles with no contact history.
    pub fn new(list: Vec<Obstacle>) -> Obstacles {
        Obstacles { list, candidates: Vec::new(), queries: AtomicUsize::new(0) }
    }
}

impl Effect for Obstacles {
    fn name(&self) -> &'static str {
        "obstacles"
    }

    fn begin_step(&mut self, ctx: &StepContext<'_>) {
        self.candidates.clear();
        let s = ctx.space;
        let mut n = 0;
        let margin = 0.02 * s.size;
        for (o, obs) in self.list.iter().enumerate() {
            let kappa = obs.law.point_stiffness(ctx);
            let (before, after) = (obs.pose(ctx.time - ctx.dt), obs.pose(ctx.time));
            let obstacle_travel = (after.translation.vector - before.translation.vector).norm()
                + after.rotation.angle_to(&before.rotation)
                    * obs.aabb(&before).half_extents().norm();
            let aabb = obs.aabb(&before);
            for c in 0..s.contact_rest.len() {
                let x = s.contact_position(c, ctx.z_start);
                let v = s.contact_velocity(c, ctx.zdot_start);
                let reach = 2.0 * v.norm() * ctx.dt + obstacle_travel + margin;
                if aabb.distance_to_local_point(&Point3::from(x), true) > reach {
                    continue;
                }
                n += 1;
                let Some((sd, normal)) = obs.signed_distance(&before, &x) else { continue };
                if sd > reach {
                    continue;
                }
                let on_surface = Point3::from(x - normal * sd);
                let lag = (sd < 0.0 && obs.law.friction > 0.0).then(|| Lag {
                    point: c,
                    lambda: -kappa * sd,
                    normal: after.rotation * before.rotation.inverse() * normal,
                    shift: (after * before.inverse()).transform_point(&on_surface).coords
                        - on_surface.coords,
                });
                self.candidates.push(Candidate {
                    obstacle: o,
                    point: c,
                    anchor: before.inverse_transform_point(&on_surface),
                    normal: before.inverse_transform_vector(&normal),
                    lag,
                });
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
        let mut energy = 0.0;
        let poses: Vec<Isometry3<Real>> = self.list.iter().map(|o| o.pose(ctx.time)).collect();
        for cand in &self.candidates {
            let obs = &self.list[cand.obstacle];
            let pose = &poses[cand.obstacle];
            let kappa = obs.law.point_stiffness(ctx);
            let (x, q) = contact_point(s, cand.point, z);
            let (sd, normal) = cand.signed_distance(pose, &x);
            energy += obs.law.penalty(kappa, sd, &normal, n4, q, terms);
            if let Some(lag) = &cand.lag {
                let (x0, _) = contact_point(s, cand.point, ctx.z_start);
                energy += obs.law.friction_term(lag, &x, &x0, ctx.dt, n4, q, terms);
            }
        }
        energy
    }

    fn conservative(&self) -> bool {
        self.list.iter().all(|o| o.law.friction <= 0.0)
    }

    fn supplies_energy(&self) -> bool {
        self.list.iter().any(|o| !o.motion.is_static())
    }

    fn potential(&self, ctx: &StepContext<'_>, z: &DVector<Real>) -> Real {
        let s = ctx.space;
        let poses: Vec<Isometry3<Real>> = self.list.iter().map(|o| o.pose(ctx.time)).collect();
        self.candidates
            .iter()
            .map(|cand| {
                let (obs, pose) = (&self.list[cand.obstacle], &poses[cand.obstacle]);
                let kappa = obs.law.point_stiffness(ctx);
                let sd = cand.signed_distance(pose, &s.contact_position(cand.point, z)).0;
                if sd < 0.0 { 0.5 * kappa * sd * sd } else { 0.0 }
            })
            .sum()
    }

    fn take_queries(&self) -> usize {
        self.queries.swap(0, Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::law;
    use super::*;
    use crate::effect::Effect;
    use crate::test_fixture::{ToyStep, check_effect};

    #[test]
    fn obstacles_match_finite_differences_and_count_queries() {
        let t = ToyStep::random(5);
        let (z, ctx) = (&t.z, t.ctx(0.02));
        let shapes = [
            ObstacleShape::Sphere(0.15),
            ObstacleShape::Box([0.1, 0.3, 0.1]),
            ObstacleShape::Capsule(0.1, 0.08),
        ];
        let list = shapes
            .iter()
            .enumerate()
            .map(|(i, sh)| {
                let motion = Motion::Velocity { linear: [0.5, 0.0, 0.0], angular: [0.0, 1.0, 0.0] };
                Obstacle::new(
                    format!("o{i}"),
                    sh,
                    [0.05 * i as Real, 0.0, 0.0],
                    [0.0, 0.3, 0.0],
                    motion,
                    law(0.4),
                )
                .unwrap()
            })
            .collect();
        let mut obs = Obstacles::new(list);
        obs.begin_step(&ctx);
        assert!(obs.candidates.iter().any(|c| c.lag.is_some()));
        // Within a step each obstacle is its tangent plane: the Hessian is exact.
        check_effect(&obs, &ctx, z, true);
        assert!(obs.take_queries() > 0);
        assert_eq!(obs.take_queries(), 0, "the counter resets");
    }

    #[test]
    fn an_obstacle_reports_inside_and_outside() {
        let o = Obstacle::new(
            "b",
            &ObstacleShape::Box([1.0; 3]),
            [0.0; 3],
            [0.0; 3],
            Motion::Static,
            ContactLaw::default(),
        )
        .unwrap();
        let pose = o.pose(0.0);
        let (sd, n) = o.signed_distance(&pose, &Vector3::new(0.0, 0.9, 0.0)).unwrap();
        assert!((sd + 0.1).abs() < 1e-12 && (n - Vector3::y()).norm() < 1e-12);
        let (sd, _) = o.signed_distance(&pose, &Vector3::new(0.0, 1.5, 0.0)).unwrap();
        assert!((sd - 0.5).abs() < 1e-12);
        assert!(
            Obstacle::new(
                "bad",
                &ObstacleShape::Sphere(-1.0),
                [0.0; 3],
                [0.0; 3],
                Motion::Static,
                ContactLaw::default()
            )
            .is_err()
        );
    }
}
