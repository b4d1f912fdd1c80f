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
//!
//! One file per kind of contact: `floor.rs`, `obstacle.rs` (parry3d shapes, static or
//! kinematic), `bodies.rs` (object–object, BVH broad phase). What they share lives here: the
//! penalty and friction law, adaptive stiffening, and the lagged friction state.

mod bodies;
mod floor;
mod obstacle;

pub use bodies::{BodyContact, ContactCloud, contact_spacing};
pub use floor::Floor;
pub use obstacle::{Obstacle, ObstacleShape, Obstacles};

use std::sync::{Arc, Mutex};

use nalgebra::{DVector, Matrix3, Vector3};

use super::{EffectTerms, StepContext};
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
    /// motion) in the tangent plane of `n`, with IPC's C² mollifier (Li et al. 2020):
    /// f₀(y) = y²/ε − y³/3ε² below ε = friction_velocity·dt, y − ε/3 above: C², where the
    /// simpler y²/2ε has a Hessian that jumps at y = ε. Exact Hessian, PSD. Returns energy,
    /// ∂E/∂x, ∂²E/∂x².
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
            // f₁ = f₀' = 2y/ε − y²/ε², f₁/y = 2/ε − y/ε² (finite at 0), f₁' = 2/ε − 2y/ε².
            let energy = c * (y * y / eps - y * y * y / (3.0 * eps * eps));
            let over_y = 2.0 / eps - y / (eps * eps);
            let mut h = p * (c * over_y);
            if y > 0.0 {
                let uh = ut / y;
                // Radial: f₁' instead of f₁/y (they differ by −y/ε²).
                h -= uh * uh.transpose() * (c * y / (eps * eps));
            }
            (energy, ut * (c * over_y), h)
        } else {
            let uh = ut / y;
            (c * (y - eps / 3.0), uh * c, (p - uh * uh.transpose()) * (c / y))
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

/// The contact points' positions at the last z (and subspace) they were mapped for. A
/// step maps them at the same z several times (its start: the lags and the start energy;
/// an iterate's gradient after the line search's trial there; the end state's energies and
/// the stiffening check), and each fresh map is a C × 4K × 3 GEMM. A clone starts empty,
/// and two memos compare equal: it is a cache, not state.
#[derive(Debug, Default)]
pub(super) struct PositionsMemo(Mutex<Option<Mapped>>);

/// What [`PositionsMemo`] holds: the subspace's contact q storage (address, length), z,
/// and the positions there.
#[derive(Debug)]
struct Mapped {
    space: (usize, usize),
    z: Vec<Real>,
    positions: Arc<Vec<Vector3<Real>>>,
}

impl PositionsMemo {
    /// Every contact point's position at `z`, from the memo when it was the last z mapped.
    pub(super) fn positions(&self, s: &Subspace, z: &DVector<Real>) -> Arc<Vec<Vector3<Real>>> {
        let space = (s.contact_q.as_ptr() as usize, s.contact_q.len());
        // A poisoned lock only means another thread panicked mid-update: map afresh.
        let mut held = self.0.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(m) = held.as_ref()
            && m.space == space
            && m.z.as_slice() == z.as_slice()
        {
            return m.positions.clone();
        }
        let positions = Arc::new(s.contact_positions(z));
        *held = Some(Mapped { space, z: z.as_slice().to_vec(), positions: positions.clone() });
        positions
    }
}

impl Clone for PositionsMemo {
    fn clone(&self) -> Self {
        PositionsMemo::default()
    }
}

impl PartialEq for PositionsMemo {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

/// Contact point `c`'s position at `z` and its q.
fn contact_point<'a>(s: &'a Subspace, c: usize, z: &DVector<Real>) -> (Vector3<Real>, &'a [Real]) {
    (s.contact_position(c, z), s.contact_q(c))
}

#[cfg(test)]
mod tests {
    use super::ContactLaw;
    use crate::Real;

    /// A soft law for derivative checks.
    pub(super) fn law(friction: Real) -> ContactLaw {
        ContactLaw { stiffness: 10.0, friction, friction_velocity: 0.5, penetration: 0.05 }
    }
}
