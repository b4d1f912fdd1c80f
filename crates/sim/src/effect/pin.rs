//! Spring pins (a scene's `kind = "spring"`): a soft attachment that pulls a region of the
//! body towards a prescribed (static or keyframed) rigid motion by a zero-length spring
//! per point. A clamp, the default, holds its region exactly through the basis instead
//! (`basis::clamp`): smooth global weights cannot vanish on an open set, so a stiff spring
//! on every point of a region stiffens the whole body (pin locking). The spring energy is
//! E = Σ_i ½ κ_i ‖x_i(z) − T(t) X_i‖² with κ_i = `stiffness` · m_i / dt² (each point's share of the mass stopped within
//! dt/√stiffness; a pinned point under gravity g sags g·dt²/stiffness).
//!
//! With x_i = X_i + Zmat q_i and T X = R X + t the energy is a quadratic in z whose
//! coefficients are moments of the pinned points, so each evaluation costs O((4K)²)
//! whatever the number of pinned points: with d_i = (I − R) X_i − t,
//! E = ½ Σ κ_i ‖d_i‖² + Σ_r (Zmat_r · Σ κ_i d_i,r q_i) + ½ Σ_r Zmat_r Q Zmat_rᵀ,
//! Q = Σ κ_i q_i q_iᵀ, Σ κ_i d_i q_iᵀ = (I − R) Σ κ_i X_i q_iᵀ − t Σ κ_i q_iᵀ.

use nalgebra::{DMatrix, DVector, Matrix3, Point3, Vector3};

use super::{Effect, EffectTerms, Motion, StepContext};
use crate::{PinRegion, Real};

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
    /// Mass-weighted moments of the pinned points (module docs), κ_i = m_i here.
    moments: Moments,
}

/// Σ m q qᵀ (4K × 4K), Σ m X qᵀ (3 × 4K), Σ m q (4K), Σ m X Xᵀ, Σ m X, Σ m.
#[derive(Debug, Clone)]
struct Moments {
    qq: DMatrix<Real>,
    xq: DMatrix<Real>,
    q: DVector<Real>,
    xx: Matrix3<Real>,
    x: Vector3<Real>,
    m: Real,
}

impl Moments {
    fn of(points: &[([Real; 3], Vec<Real>, Real)], n4: usize) -> Moments {
        let mut mo = Moments {
            qq: DMatrix::zeros(n4, n4),
            xq: DMatrix::zeros(3, n4),
            q: DVector::zeros(n4),
            xx: Matrix3::zeros(),
            x: Vector3::zeros(),
            m: 0.0,
        };
        for (x, q, m) in points {
            let qv = DVector::from_column_slice(q);
            let xv = Vector3::from(*x);
            mo.qq.ger(*m, &qv, &qv, 1.0);
            for r in 0..3 {
                for a in 0..n4 {
                    mo.xq[(r, a)] += m * xv[r] * q[a];
                }
            }
            mo.q.axpy(*m, &qv, 1.0);
            mo.xx += xv * xv.transpose() * *m;
            mo.x += xv * *m;
            mo.m += m;
        }
        mo
    }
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
        let inside = |x: &[Real; 3]| region.contains(x);
        for (p, x) in space.rest.iter().enumerate() {
            if inside(x) {
                points.push((*x, space.q[p * n4..(p + 1) * n4].to_vec(), space.masses[p]));
            }
        }
        let nv = space.surface_rest.len().max(1) as Real;
        let vertex_mass = space.total_mass / nv;
        let mut add_vertex = |v: usize| {
            let x = space.surface_rest[v];
            points.push((x, space.surface_q(v), vertex_mass));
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
        let moments = Moments::of(&points, n4);
        Ok(Pin { name, stiffness, motion, pivot, points, moments })
    }

    /// How the pinned region moves.
    pub fn motion(&self) -> &Motion {
        &self.motion
    }

    /// The point rotations are about (mass-weighted centroid of the pinned points), m.
    pub fn pivot(&self) -> Vector3<Real> {
        self.pivot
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

    fn constant_hessian(&self) -> bool {
        true
    }

    fn supplies_energy(&self) -> bool {
        !self.motion.is_static()
    }

    fn evaluate(
        &self,
        ctx: &StepContext<'_>,
        z: &DVector<Real>,
        terms: &mut EffectTerms<'_>,
    ) -> Real {
        let n4 = ctx.space.block();
        let k = self.stiffness / (ctx.dt * ctx.dt);
        let mo = &self.moments;
        let pose = self.motion.at(ctx.time, &self.pivot);
        let ir = Matrix3::identity() - pose.rotation.to_rotation_matrix().into_inner();
        let t = pose.translation.vector;
        // Σ m d dᵀ's trace: Σ m ‖(I − R) X − t‖².
        let a = ir.transpose() * ir;
        let dd = (a * mo.xx).trace() - 2.0 * t.dot(&(ir * mo.x)) + mo.m * t.norm_squared();
        // B = Σ m d qᵀ (3 × 4K).
        let b = ir * &mo.xq - DMatrix::from_fn(3, n4, |r, c| t[r] * mo.q[c]);
        let zs = z.as_slice();
        let mut energy = 0.5 * dd;
        for r in 0..3 {
            let zr = DVector::from_column_slice(&zs[r * n4..(r + 1) * n4]);
            let qz = &mo.qq * &zr;
            energy += b.row(r).transpose().dot(&zr) + 0.5 * zr.dot(&qz);
            if let Some(g) = terms.gradient.as_deref_mut() {
                for c in 0..n4 {
                    g[r * n4 + c] += k * (b[(r, c)] + qz[c]);
                }
            }
            if let Some(h) = terms.hessian.as_deref_mut() {
                let mut block = h.view_mut((r * n4, r * n4), (n4, n4));
                block += &mo.qq * k;
            }
        }
        k * energy
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Keyframe;
    use crate::test_fixture::{ToyStep, check_effect};

    #[test]
    fn pin_matches_finite_differences_and_names_empty_regions() {
        let t = ToyStep::random(7);
        let (s, z, ctx) = (&t.space, &t.z, t.ctx(0.5));
        let motion = Motion::Keyframes(vec![
            Keyframe { time: 0.0, translation: [0.0; 3], rotation: [0.0; 3] },
            Keyframe { time: 1.0, translation: [0.0, 0.1, 0.0], rotation: [0.5, 0.0, 0.0] },
        ]);
        let pin =
            Pin::new("left", s, &PinRegion::Box([-1.0; 3], [-0.1, 1.0, 1.0]), motion, 1e3).unwrap();
        assert!(!pin.is_empty());
        check_effect(&pin, &ctx, z, true);
        // The moment form equals the pointwise sum Σ ½ κ_i ‖x_i − T X_i‖².
        let pose = pin.motion.at(ctx.time, &pin.pivot);
        let direct: Real = pin
            .points
            .iter()
            .map(|(x, q, m)| {
                let target = pose.transform_point(&Point3::from(*x)).coords;
                let d = Vector3::from(s.map_point(x, q, z)) - target;
                0.5 * 1e3 * m / (ctx.dt * ctx.dt) * d.norm_squared()
            })
            .sum();
        let e = pin.evaluate(&ctx, z, &mut EffectTerms::none());
        assert!((e - direct).abs() < 1e-9 * direct.abs(), "{e} vs {direct}");
        let e =
            Pin::new("far", s, &PinRegion::Sphere([5.0; 3], 0.1), Motion::Static, 1e3).unwrap_err();
        assert!(e.contains("far") && e.contains("no point"), "{e}");
        let e =
            Pin::new("v", s, &PinRegion::Vertices(vec![9999]), Motion::Static, 1e3).unwrap_err();
        assert!(e.contains("9999"), "{e}");
    }
}
