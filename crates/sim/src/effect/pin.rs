//! Pins: a region of the body held to a prescribed (static or keyframed) rigid motion by
//! a stiff zero-length spring per point, E = Σ_i ½ κ_i ‖x_i(z) − T(t) X_i‖² with
//! κ_i = `stiffness` · m_i / dt² (each point's share of the mass stopped within
//! dt/√stiffness; a pinned point under gravity g sags g·dt²/stiffness).

use nalgebra::{DVector, Matrix3, Point3, Vector3};

use super::{Effect, EffectTerms, Motion, StepContext};
use crate::Real;

/// Which points a pin holds, in rest (t = 0 world) coordinates.
#[derive(Debug, Clone, PartialEq)]
pub enum PinRegion {
    /// An axis-aligned box (min, max corners), m.
    Box([Real; 3], [Real; 3]),
    /// A ball (centre, radius), m.
    Sphere([Real; 3], Real),
    /// Surface vertices by index (a vertex group).
    Vertices(Vec<u32>),
}

/// A pinned region of one body.
#[derive(Debug, Clone)]
pub struct Pin {
    /// Name in reports and errors.
    pub name: String,
    /// Dimensionless stiffness (module docs).
    pub stiffness: Real,
    motion: Motion,
    pivot: Vector3<Real>,
    /// (rest position, q, mass share in kg) per pinned point.
    points: Vec<([Real; 3], Vec<Real>, Real)>,
}

impl Pin {
    /// Pins the cubature points and surface vertices of `space` inside `region` (or the
    /// listed vertices). Fails when the region holds no point, naming the region.
    pub fn new(
        name: impl Into<String>,
        space: &crate::Subspace,
        region: &PinRegion,
        motion: Motion,
        stiffness: Real,
    ) -> Result<Pin, String> {
        let name = name.into();
        motion.check().map_err(|e| format!("{name}: {e}"))?;
        let n4 = space.block();
        let mut points = Vec::new();
        let inside = |x: &[Real; 3]| match region {
            PinRegion::Box(lo, hi) => (0..3).all(|d| x[d] >= lo[d] && x[d] <= hi[d]),
            PinRegion::Sphere(c, r) => (Vector3::from(*x) - Vector3::from(*c)).norm() <= *r,
            PinRegion::Vertices(_) => false,
        };
        for (p, x) in space.rest.iter().enumerate() {
            if inside(x) {
                points.push((*x, space.q[p * n4..(p + 1) * n4].to_vec(), space.masses[p]));
            }
        }
        let nv = space.surface_rest.len().max(1) as Real;
        let vertex_mass = space.total_mass / nv;
        let mut add_vertex = |v: usize| {
            let x = space.surface_rest[v];
            points.push((x, space.surface_q[v * n4..(v + 1) * n4].to_vec(), vertex_mass));
        };
        match region {
            PinRegion::Vertices(list) => {
                for &v in list {
                    if v as usize >= space.surface_rest.len() {
                        return Err(format!(
                            "{name}: vertex {v} does not exist (the surface has {} vertices)",
                            space.surface_rest.len()
                        ));
                    }
                    add_vertex(v as usize);
                }
            }
            _ => {
                for v in 0..space.surface_rest.len() {
                    if inside(&space.surface_rest[v]) {
                        add_vertex(v);
                    }
                }
            }
        }
        if points.is_empty() {
            return Err(format!("{name}: the region {region:?} contains no point of the object"));
        }
        let wsum: Real = points.iter().map(|p| p.2).sum();
        let pivot = points.iter().map(|p| Vector3::from(p.0) * p.2).sum::<Vector3<Real>>() / wsum;
        Ok(Pin { name, stiffness, motion, pivot, points })
    }

    /// Number of pinned points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether no point is pinned (never true for a constructed pin).
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Largest distance of a pinned point from its target at `time` for state `z`, m.
    pub fn max_error(&self, space: &crate::Subspace, z: &DVector<Real>, time: Real) -> Real {
        let pose = self.motion.at(time, &self.pivot);
        self.points
            .iter()
            .map(|(x, q, _)| {
                let target = pose.transform_point(&Point3::from(*x)).coords;
                (Vector3::from(space.map_point(x, q, z)) - target).norm()
            })
            .fold(0.0, Real::max)
    }
}

impl Effect for Pin {
    fn name(&self) -> &'static str {
        "pins"
    }

    fn evaluate(
        &self,
        ctx: &StepContext<'_>,
        z: &DVector<Real>,
        terms: &mut EffectTerms<'_>,
    ) -> Real {
        let s = ctx.space;
        let n4 = s.block();
        let pose = self.motion.at(ctx.time, &self.pivot);
        let mut energy = 0.0;
        for (x, q, m) in &self.points {
            let kappa = self.stiffness * m / (ctx.dt * ctx.dt);
            let target = pose.transform_point(&Point3::from(*x)).coords;
            let d = Vector3::from(s.map_point(x, q, z)) - target;
            energy += 0.5 * kappa * d.norm_squared();
            terms.add_point(n4, q, &(d * kappa), Some(&(Matrix3::identity() * kappa)));
        }
        energy
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::{check_effect, toy_step};
    use super::*;
    use crate::Keyframe;

    #[test]
    fn pin_matches_finite_differences_and_names_empty_regions() {
        let (s, z, z0, v0) = toy_step(7);
        let ctx = StepContext { space: &s, z_start: &z0, zdot_start: &v0, dt: 0.01, time: 0.5 };
        let motion = Motion::Keyframes(vec![
            Keyframe { time: 0.0, translation: [0.0; 3], rotation: [0.0; 3] },
            Keyframe { time: 1.0, translation: [0.0, 0.1, 0.0], rotation: [0.5, 0.0, 0.0] },
        ]);
        let pin = Pin::new("left", &s, &PinRegion::Box([-1.0; 3], [-0.1, 1.0, 1.0]), motion, 1e3)
            .unwrap();
        assert!(!pin.is_empty());
        check_effect(&pin, &ctx, &z, true);
        let e = Pin::new("far", &s, &PinRegion::Sphere([5.0; 3], 0.1), Motion::Static, 1e3)
            .unwrap_err();
        assert!(e.contains("far") && e.contains("no point"), "{e}");
        let e =
            Pin::new("v", &s, &PinRegion::Vertices(vec![9999]), Motion::Static, 1e3).unwrap_err();
        assert!(e.contains("9999"), "{e}");
    }
}
