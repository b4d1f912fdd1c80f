//! Contact: penalties on the body's surface contact points against a floor, obstacles and
//! other bodies, with lagged friction (IPC-style, Li et al. 2020: the normal force and the
//! tangent plane are frozen at the start of the step, the tangential slip is smoothed below
//! `friction_velocity · dt`).
//!
//! The penalty per contact point is ½ κ s² for a signed distance s < 0, with
//! κ = `stiffness` · (M / C) / dt² for a body of mass M with C contact points: each point
//! resists like its share of the mass stopped within dt/√stiffness, so an object arriving at
//! speed v sinks about v·dt/stiffness · C/C_touching before it is stopped, whatever its
//! mass or size.

use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::{DVector, Isometry3, Matrix3, Point3, Vector3};
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::partitioning::{Bvh, BvhBuildStrategy};
use parry3d_f64::query::PointQuery;
use parry3d_f64::shape::{SharedShape, TriMeshFlags};

use super::{Effect, EffectTerms, Motion, StepContext};
use crate::{Real, Subspace};

/// Penalty and friction constants shared by every kind of contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactLaw {
    /// Dimensionless penalty stiffness (module docs).
    pub stiffness: Real,
    /// Coulomb friction coefficient μ (0 = frictionless).
    pub friction: Real,
    /// Slip speed below which friction is smoothed into a stiff spring, m/s.
    pub friction_velocity: Real,
    /// Deepest impact penetration aimed for, as a fraction of the body size: κ is raised
    /// so that a contact point's share of the kinetic energy, ½ (M/C) v², is absorbed
    /// within this depth (v the body's RMS speed at the start of the step). This keeps
    /// impacts shallow whatever the speed, time step or scale.
    pub penetration: Real,
}

impl Default for ContactLaw {
    fn default() -> Self {
        ContactLaw { stiffness: 3e3, friction: 0.0, friction_velocity: 1e-3, penetration: 2.5e-3 }
    }
}

impl ContactLaw {
    /// κ per contact point for the step of `ctx`, N/m:
    /// (M / C) · max(stiffness / dt², v² / (penetration · size)²).
    pub fn point_stiffness(&self, ctx: &StepContext<'_>) -> Real {
        let s = ctx.space;
        let c = s.contact_rest.len().max(1) as Real;
        let v2 = s.mass_inner(ctx.zdot_start, ctx.zdot_start) / s.total_mass.max(1e-300);
        let depth = (self.penetration * s.size).max(1e-300);
        s.total_mass / c * (self.stiffness / (ctx.dt * ctx.dt)).max(v2 / (depth * depth))
    }

    /// Penalty ½ κ s² at a point with signed distance `sd` < 0 and outward normal `n`;
    /// Gauss–Newton Hessian κ n nᵀ (exact for flat surfaces, PSD always). Returns the
    /// energy and the point's ∂E/∂x and ∂²E/∂x², or `None` when not in contact.
    fn penalty_x(
        &self,
        kappa: Real,
        sd: Real,
        n: &Vector3<Real>,
    ) -> Option<(Real, Vector3<Real>, Matrix3<Real>)> {
        (sd < 0.0).then(|| (0.5 * kappa * sd * sd, n * (kappa * sd), n * n.transpose() * kappa))
    }

    /// [`Self::penalty_x`] added through the point's q.
    fn penalty(
        &self,
        kappa: Real,
        sd: Real,
        n: &Vector3<Real>,
        n4: usize,
        q: &[Real],
        terms: &mut EffectTerms<'_>,
    ) -> Real {
        self.penalty_x(kappa, sd, n).map_or(0.0, |(e, g, h)| {
            terms.add_point(n4, q, &g, Some(&h));
            e
        })
    }

    /// Lagged friction μ λ f₀(‖u_T‖) for slip u = x − x_start − `shift` (the surface's own
    /// motion) in the tangent plane of `n`; f₀(y) = y²/2ε below ε = friction_velocity·dt,
    /// y − ε/2 above. Exact Hessian, PSD. Returns energy, ∂E/∂x, ∂²E/∂x².
    fn friction_x(
        &self,
        lag: &Lag,
        x: &Vector3<Real>,
        x_start: &Vector3<Real>,
        dt: Real,
    ) -> Option<(Real, Vector3<Real>, Matrix3<Real>)> {
        let c = self.friction * lag.lambda;
        if c <= 0.0 {
            return None;
        }
        let eps = (self.friction_velocity * dt).max(1e-12);
        let u = x - x_start - lag.shift;
        let ut = u - lag.normal * lag.normal.dot(&u);
        let y = ut.norm();
        let p = Matrix3::identity() - lag.normal * lag.normal.transpose();
        Some(if y < eps {
            (c * y * y / (2.0 * eps), ut * (c / eps), p * (c / eps))
        } else {
            let uh = ut / y;
            (c * (y - 0.5 * eps), uh * c, (p - uh * uh.transpose()) * (c / y))
        })
    }

    /// [`Self::friction_x`] added through the point's q.
    #[allow(clippy::too_many_arguments)]
    fn friction_term(
        &self,
        lag: &Lag,
        x: &Vector3<Real>,
        x_start: &Vector3<Real>,
        dt: Real,
        n4: usize,
        q: &[Real],
        terms: &mut EffectTerms<'_>,
    ) -> Real {
        self.friction_x(lag, x, x_start, dt).map_or(0.0, |(e, g, h)| {
            terms.add_point(n4, q, &g, Some(&h));
            e
        })
    }
}

/// Adaptive penalty stiffening (after IPC's adaptive barrier stiffness): when a contact
/// starts a step deeper than `penetration · size` (a resting load the penalty cannot carry
/// shallowly, e.g. a tiny object under gravity, or a heavy one on top), κ is doubled for
/// the following steps; once contacts are shallower than half that, it relaxes by 20 % a
/// step back towards the law's own κ. Fixed within a step, so each solve stays consistent.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Stiffening {
    boost: Real,
}

impl Default for Stiffening {
    fn default() -> Self {
        Stiffening { boost: 1.0 }
    }
}

impl Stiffening {
    /// Relaxes the boost when the deepest penetration at the start of a step (m) is well
    /// within the target.
    fn relax(&mut self, deepest: Real, law: &ContactLaw, s: &Subspace) {
        if deepest < 0.5 * law.penetration * s.size {
            self.boost = (self.boost * 0.8).max(1.0);
        }
    }

    /// After a solve: when a contact ended deeper than twice the target, stiffens in
    /// proportion (penalty depth ∝ 1/κ) and asks for the step again.
    fn stiffen(&mut self, deepest: Real, law: &ContactLaw, s: &Subspace) -> bool {
        let target = law.penetration * s.size;
        if deepest > 2.0 * target && self.boost < 1e8 {
            self.boost = (self.boost * (deepest / target).clamp(2.0, 1e3)).min(1e8);
            return true;
        }
        false
    }
}

/// Friction state of one contact frozen at the start of a step.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Lag {
    /// Contact point index (or candidate pair index).
    point: usize,
    /// Normal force magnitude κ |s|, N.
    lambda: Real,
    /// Outward normal of the other surface.
    normal: Vector3<Real>,
    /// How far the other surface moves at this point over the step, m.
    shift: Vector3<Real>,
}

fn contact_point<'a>(s: &'a Subspace, c: usize, z: &DVector<Real>) -> (Vector3<Real>, &'a [Real]) {
    let n4 = s.block();
    let q = &s.contact_q[c * n4..(c + 1) * n4];
    (Vector3::from(s.map_point(&s.contact_rest[c], q, z)), q)
}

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
    stiffening: Stiffening,
}

impl Floor {
    /// A floor with no friction history.
    pub fn new(height: Real, axis: usize, law: ContactLaw) -> Floor {
        Floor { height, axis, law, lags: Vec::new(), stiffening: Stiffening::default() }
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
        let s = ctx.space;
        let deepest = (0..s.contact_rest.len())
            .map(|c| self.height - contact_point(s, c, ctx.z_start).0[self.axis])
            .fold(0.0, Real::max);
        self.stiffening.relax(deepest, &self.law, s);
        if self.law.friction <= 0.0 {
            return;
        }
        let kappa = self.kappa(ctx);
        let mut normal = Vector3::zeros();
        normal[self.axis] = 1.0;
        for c in 0..s.contact_rest.len() {
            let (x, _) = contact_point(s, c, ctx.z_start);
            let sd = x[self.axis] - self.height;
            if sd < 0.0 {
                self.lags.push(Lag {
                    point: c,
                    lambda: -kappa * sd,
                    normal,
                    shift: Vector3::zeros(),
                });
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
        for c in 0..s.contact_rest.len() {
            let (x, q) = contact_point(s, c, z);
            energy += self.law.penalty(kappa, x[self.axis] - self.height, &normal, n4, q, terms);
        }
        for lag in &self.lags {
            let (x, q) = contact_point(s, lag.point, z);
            let (x0, _) = contact_point(s, lag.point, ctx.z_start);
            energy += self.law.friction_term(lag, &x, &x0, ctx.dt, n4, q, terms);
        }
        energy
    }

    fn conservative(&self) -> bool {
        self.law.friction <= 0.0
    }

    fn after_solve(&mut self, ctx: &StepContext<'_>, z: &DVector<Real>) -> bool {
        let s = ctx.space;
        let deepest = (0..s.contact_rest.len())
            .map(|c| self.height - contact_point(s, c, z).0[self.axis])
            .fold(0.0, Real::max);
        self.stiffening.stiffen(deepest, &self.law, s)
    }

    fn potential(&self, ctx: &StepContext<'_>, z: &DVector<Real>) -> Real {
        let s = ctx.space;
        let kappa = self.kappa(ctx);
        (0..s.contact_rest.len())
            .map(|c| {
                let sd = contact_point(s, c, z).0[self.axis] - self.height;
                if sd < 0.0 { 0.5 * kappa * sd * sd } else { 0.0 }
            })
            .sum()
    }
}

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
        let n4 = s.block();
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
                let q = &s.contact_q[c * n4..(c + 1) * n4];
                let x = Vector3::from(s.map_point(&s.contact_rest[c], q, ctx.z_start));
                let v = Vector3::from(s.map_point(&[0.0; 3], q, ctx.zdot_start));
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
            let normal = pose.transform_vector(&cand.normal);
            let sd = normal.dot(&(x - pose.transform_point(&cand.anchor).coords));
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
                let x = contact_point(s, cand.point, z).0;
                let normal = pose.transform_vector(&cand.normal);
                let sd = normal.dot(&(x - pose.transform_point(&cand.anchor).coords));
                if sd < 0.0 { 0.5 * kappa * sd * sd } else { 0.0 }
            })
            .sum()
    }

    fn take_queries(&self) -> usize {
        self.queries.swap(0, Ordering::Relaxed)
    }
}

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
            let (x0, q) = contact_point(s, c, ctx.z_start);
            let v = Vector3::from(s.map_point(&[0.0; 3], q, ctx.zdot_start));
            // Reach: own radius plus twice the predicted travel and a margin of one radius.
            let reach = 2.0 * self.radius + 2.0 * v.norm() * ctx.dt;
            let probe = Aabb::from_half_extents(Point3::from(x0), Vector3::repeat(reach));
            n += 1;
            for j in bvh.intersect_aabb(&probe) {
                let j = j as usize;
                let d = x0 - self.cloud.positions[j];
                let dist = d.norm();
                let sd = dist - self.radius - self.cloud.radii[j];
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
                let d = x - self.cloud.positions[*j];
                let dist = d.norm();
                let sd = dist - self.radius - self.cloud.radii[*j];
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
                let dist = (contact_point(s, *c, z).0 - self.cloud.positions[*j]).norm();
                let sd = dist - self.radius - self.cloud.radii[*j];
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
    use super::super::tests::{check_effect, toy_step};
    use super::*;

    fn law(friction: Real) -> ContactLaw {
        ContactLaw { stiffness: 10.0, friction, friction_velocity: 0.5, penetration: 0.05 }
    }

    #[test]
    fn floor_with_friction_matches_finite_differences() {
        let (s, z, z0, v0) = toy_step(4);
        let ctx = StepContext { space: &s, z_start: &z0, zdot_start: &v0, dt: 0.01, time: 0.01 };
        let mut floor = Floor::new(0.0, 1, law(0.5));
        floor.begin_step(&ctx);
        assert!(!floor.lags.is_empty(), "the toy cloud straddles the floor");
        check_effect(&floor, &ctx, &z, true);
    }

    #[test]
    fn obstacles_match_finite_differences_and_count_queries() {
        let (s, z, z0, v0) = toy_step(5);
        let ctx = StepContext { space: &s, z_start: &z0, zdot_start: &v0, dt: 0.01, time: 0.02 };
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
        check_effect(&obs, &ctx, &z, true);
        assert!(obs.take_queries() > 0);
        assert_eq!(obs.take_queries(), 0, "the counter resets");
    }

    #[test]
    fn body_contact_matches_finite_differences() {
        let (s, z, z0, v0) = toy_step(6);
        let ctx = StepContext { space: &s, z_start: &z0, zdot_start: &v0, dt: 0.01, time: 0.01 };
        let spacing = contact_spacing(&s);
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
        check_effect(&bc, &ctx, &z, false);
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
