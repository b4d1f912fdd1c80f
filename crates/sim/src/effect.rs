//! Scene effects as energy terms. A scene builds only the effects it lists; each one adds
//! its energy, gradient and Hessian in z and nothing else runs (the design rule
//! "simulate only the effects a scene calls for").

use nalgebra::{DMatrix, DVector};

use crate::subspace::dot;
use crate::{Real, Subspace};

/// Where an effect adds its derivatives; `None` when the caller only needs the energy
/// (line search).
pub struct EffectTerms<'a> {
    /// ∂E/∂z accumulator.
    pub gradient: Option<&'a mut DVector<Real>>,
    /// ∂²E/∂z² accumulator (PSD contributions only).
    pub hessian: Option<&'a mut DMatrix<Real>>,
}

/// A potential-energy term of a scene, evaluated in a body's subspace.
pub trait Effect: Send + Sync + std::fmt::Debug {
    /// Short name, used as the energy column in reports.
    fn name(&self) -> &'static str;
    /// Energy at `z` (J); adds the gradient/Hessian to `terms` where requested. `dt` is the
    /// time step (s), for terms whose stiffness is tied to it.
    fn evaluate(
        &self,
        space: &Subspace,
        z: &DVector<Real>,
        dt: Real,
        terms: &mut EffectTerms<'_>,
    ) -> Real;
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

    fn evaluate(
        &self,
        s: &Subspace,
        z: &DVector<Real>,
        _dt: Real,
        terms: &mut EffectTerms<'_>,
    ) -> Real {
        let n4 = s.block();
        let g = self.acceleration;
        let mut energy = 0.0;
        let mut weighted_q = vec![0.0; n4];
        for p in 0..s.rest.len() {
            let q = &s.q[p * n4..(p + 1) * n4];
            let x = s.map_point(&s.rest[p], q, z);
            energy -= s.masses[p] * (g[0] * x[0] + g[1] * x[1] + g[2] * x[2]);
            for (w, qa) in weighted_q.iter_mut().zip(q) {
                *w += s.masses[p] * qa;
            }
        }
        if let Some(grad) = terms.gradient.as_deref_mut() {
            for r in 0..3 {
                for a in 0..n4 {
                    grad[r * n4 + a] -= g[r] * weighted_q[a];
                }
            }
        }
        energy
    }
}

/// A half-space floor: a one-sided quadratic penalty ½ κ d² on every contact point that is
/// a depth d below `height` along `axis`.
///
/// κ = `stiffness` · (M / C) / dt² for a body of mass M with C contact points, i.e. each
/// point resists like its share of the mass stopped within dt/√stiffness; an object arriving
/// at speed v sinks about v·dt/stiffness · C/C_touching before it is stopped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Floor {
    /// Floor height along `axis`, m.
    pub height: Real,
    /// 0 = x, 1 = y, 2 = z.
    pub axis: usize,
    /// Dimensionless penalty stiffness (see the type doc).
    pub stiffness: Real,
}

impl Floor {
    /// κ per contact point for body `s` at time step `dt`, N/m.
    pub fn point_stiffness(&self, s: &Subspace, dt: Real) -> Real {
        let c = s.contact_rest.len().max(1) as Real;
        self.stiffness * s.total_mass / c / (dt * dt)
    }
}

impl Effect for Floor {
    fn name(&self) -> &'static str {
        "floor"
    }

    fn evaluate(
        &self,
        s: &Subspace,
        z: &DVector<Real>,
        dt: Real,
        terms: &mut EffectTerms<'_>,
    ) -> Real {
        let n4 = s.block();
        let kappa = self.point_stiffness(s, dt);
        let off = self.axis * n4;
        let zs = &z.as_slice()[off..off + n4];
        let mut energy = 0.0;
        for (c, rest) in s.contact_rest.iter().enumerate() {
            let q = &s.contact_q[c * n4..(c + 1) * n4];
            let depth = self.height - (rest[self.axis] + dot(zs, q));
            if depth <= 0.0 {
                continue;
            }
            energy += 0.5 * kappa * depth * depth;
            if let Some(grad) = terms.gradient.as_deref_mut() {
                for a in 0..n4 {
                    grad[off + a] -= kappa * depth * q[a];
                }
            }
            if let Some(h) = terms.hessian.as_deref_mut() {
                for b in 0..n4 {
                    for a in 0..n4 {
                        h[(off + a, off + b)] += kappa * q[a] * q[b];
                    }
                }
            }
        }
        energy
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::subspace::tests::toy_bake;
    use rand::{Rng, SeedableRng};

    fn check_gradient(effect: &dyn Effect, z: &DVector<Real>, s: &Subspace) {
        let mut g = DVector::zeros(s.dim());
        let mut h = DMatrix::zeros(s.dim(), s.dim());
        let dt = 0.01;
        effect.evaluate(
            s,
            z,
            dt,
            &mut EffectTerms { gradient: Some(&mut g), hessian: Some(&mut h) },
        );
        let eps = 1e-6;
        let scale = g.amax().max(1e-12);
        for i in 0..s.dim() {
            let (mut zp, mut zm) = (z.clone(), z.clone());
            zp[i] += eps;
            zm[i] -= eps;
            let mut none = EffectTerms { gradient: None, hessian: None };
            let ep = effect.evaluate(s, &zp, dt, &mut none);
            let em = effect.evaluate(s, &zm, dt, &mut none);
            let d = (ep - em) / (2.0 * eps);
            assert!(
                (d - g[i]).abs() < 1e-5 * scale,
                "{}: dE/dz[{i}] {} vs fd {d}",
                effect.name(),
                g[i]
            );
        }
    }

    #[test]
    fn gravity_and_floor_gradients_match_finite_differences() {
        let s = Subspace::new(&toy_bake(), 1000.0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let z = DVector::from_fn(s.dim(), |_, _| rng.random_range(-0.1..0.1));
        check_gradient(&Gravity { acceleration: [0.0, -9.81, 0.0] }, &z, &s);
        // Floor through the middle of the cloud so some points are below it.
        check_gradient(&Floor { height: 0.0, axis: 1, stiffness: 10.0 }, &z, &s);
    }

    #[test]
    fn gravity_energy_of_a_translation_is_m_g_h() {
        let s = Subspace::new(&toy_bake(), 1000.0);
        let mut z = DVector::zeros(s.dim());
        // Raise by 1 m along y: row block 1, rigid column (0.5), offset entry.
        z[s.block() + 3] = 2.0;
        let mut none = EffectTerms { gradient: None, hessian: None };
        let g = Gravity { acceleration: [0.0, -9.81, 0.0] };
        let e0 = g.evaluate(&s, &DVector::zeros(s.dim()), 0.01, &mut none);
        let e1 = g.evaluate(&s, &z, 0.01, &mut none);
        assert!(((e1 - e0) - s.total_mass * 9.81).abs() < 1e-9 * s.total_mass);
    }
}
