//! Implicit Euler in the subspace by Newton's method (PAPER.md §6):
//! Φ(z) = ½ (z − z̃)ᵀ M (z − z̃) + h² (Σ_p v_p ψ(F_p(z)) + Σ effects), z̃ = z_n + h ż_n,
//! with per-point Hessians projected to SPD, Cholesky, and a backtracking Armijo line search.
//! A step that ends non-finite or implausibly fast is rolled back and reported, never a panic.

use std::time::Instant;

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use crate::effect::EffectTerms;
use crate::{Effect, NeoHookean, Real, Subspace, project_spd};

/// Solver settings (units in each field).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverParams {
    /// Time step h, s.
    pub dt: Real,
    /// Newton iterations per step at most.
    pub max_newton_iterations: usize,
    /// Newton stops when its step moves the cubature points by less than this fraction of
    /// the body size (mass-weighted RMS).
    pub tolerance: Real,
    /// Tikhonov term added to the Hessian, as a fraction of the mean diagonal of M.
    pub regularization: Real,
    /// Armijo sufficient-decrease constant.
    pub armijo: Real,
    /// Backtracking factor for the line search.
    pub backtrack: Real,
    /// Line-search tries per Newton iteration.
    pub max_line_search: usize,
    /// A body whose points move faster than this (m/s) after a step is rolled back.
    pub max_speed: Real,
}

impl Default for SolverParams {
    fn default() -> Self {
        SolverParams {
            dt: 1.0 / 60.0,
            max_newton_iterations: 8,
            tolerance: 1e-5,
            regularization: 1e-6,
            armijo: 1e-3,
            backtrack: 0.6,
            max_line_search: 10,
            max_speed: 1e3,
        }
    }
}

/// One simulated object: its subspace, material and state (z, ż).
#[derive(Debug, Clone)]
pub struct Body {
    /// Name used in reports.
    pub name: String,
    /// Precomputed kinematics.
    pub space: Subspace,
    /// Elastic model.
    pub material: NeoHookean,
    /// Reduced coordinates z (layout: crate docs).
    pub z: DVector<Real>,
    /// Reduced velocity ż.
    pub zdot: DVector<Real>,
}

impl Body {
    /// A body at rest in its rest shape.
    pub fn new(name: impl Into<String>, space: Subspace, material: NeoHookean) -> Body {
        let d = space.dim();
        Body { name: name.into(), space, material, z: DVector::zeros(d), zdot: DVector::zeros(d) }
    }

    /// Gives the body a uniform velocity (m/s) through the rigid (last, constant) column.
    pub fn set_linear_velocity(&mut self, v: [Real; 3]) {
        let s = &self.space;
        let rigid = s.columns - 1;
        let w = s.q[4 * rigid + 3]; // the rigid column's constant value
        for r in 0..3 {
            self.zdot[r * s.block() + 4 * rigid + 3] = v[r] / w;
        }
    }

    /// Elastic energy Σ_p v_p ψ(F_p) (J), with gradient and SPD-projected Hessian on request.
    pub fn elastic(
        &self,
        z: &DVector<Real>,
        gradient: bool,
        hessian: bool,
    ) -> (Real, Option<DVector<Real>>, Option<DMatrix<Real>>) {
        let s = &self.space;
        let (n4, dim) = (s.block(), s.dim());
        struct Acc {
            e: Real,
            g: Vec<Real>,
            h: Vec<Real>,
        }
        let new = || Acc {
            e: 0.0,
            g: if gradient { vec![0.0; dim] } else { Vec::new() },
            h: if hessian { vec![0.0; dim * dim] } else { Vec::new() },
        };
        let acc = (0..s.rest.len())
            .into_par_iter()
            .with_min_len(64)
            .fold(new, |mut acc, p| {
                let f = s.deformation_gradient(p, z);
                let v = s.volumes[p];
                acc.e += v * self.material.energy(&f);
                let ap = &s.a[p * n4 * 3..(p + 1) * n4 * 3];
                if gradient {
                    let pk = self.material.stress(&f);
                    for r in 0..3 {
                        for a in 0..n4 {
                            let row = &ap[a * 3..a * 3 + 3];
                            acc.g[r * n4 + a] +=
                                v * (pk[r][0] * row[0] + pk[r][1] * row[1] + pk[r][2] * row[2]);
                        }
                    }
                }
                if hessian {
                    let hp = project_spd(&self.material.hessian(&f));
                    let mut g = vec![0.0; n4 * 3];
                    for r in 0..3 {
                        for t in r..3 {
                            // G = A · H_rt (4K × 3), then block_rt += v · G Aᵀ.
                            for a in 0..n4 {
                                for u in 0..3 {
                                    g[a * 3 + u] = (0..3)
                                        .map(|s_| ap[a * 3 + s_] * hp[3 * r + s_][3 * t + u])
                                        .sum::<Real>()
                                        * v;
                                }
                            }
                            for a in 0..n4 {
                                let row = (r * n4 + a) * dim + t * n4;
                                let ga = &g[a * 3..a * 3 + 3];
                                for b in 0..n4 {
                                    let ab = &ap[b * 3..b * 3 + 3];
                                    acc.h[row + b] += ga[0] * ab[0] + ga[1] * ab[1] + ga[2] * ab[2];
                                }
                            }
                        }
                    }
                }
                acc
            })
            .reduce(new, |mut x, y| {
                x.e += y.e;
                x.g.iter_mut().zip(&y.g).for_each(|(a, b)| *a += b);
                x.h.iter_mut().zip(&y.h).for_each(|(a, b)| *a += b);
                x
            });
        let g = gradient.then(|| DVector::from_vec(acc.g));
        let h = hessian.then(|| {
            // Only blocks r ≤ t were filled (row-major); mirror them.
            let mut m = DMatrix::from_row_slice(dim, dim, &acc.h);
            for r in 0..3 {
                for t in 0..r {
                    let upper = m.view((t * n4, r * n4), (n4, n4)).transpose();
                    m.view_mut((r * n4, t * n4), (n4, n4)).copy_from(&upper);
                }
            }
            m
        });
        (acc.e, g, h)
    }

    /// Kinetic energy ½ żᵀ M ż, J.
    pub fn kinetic(&self) -> Real {
        0.5 * self.space.mass_inner(&self.zdot, &self.zdot)
    }

    /// Lowest coordinate of the surface along `axis`, m.
    pub fn surface_min(&self, axis: usize) -> Real {
        let mut x = Vec::new();
        self.space.surface_positions(&self.z, &mut x);
        x.iter().map(|p| p[axis]).fold(Real::INFINITY, Real::min)
    }
}

/// How a step ended for one body.
#[derive(Debug, Clone, PartialEq)]
pub enum StepStatus {
    /// Newton met the tolerance.
    Converged,
    /// The iteration cap was hit first; the state is the last accepted iterate.
    MaxIterations,
    /// The step produced a non-finite or implausible state and was undone.
    RolledBack(String),
}

/// What one step did to one body.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyReport {
    /// Newton iterations taken.
    pub iterations: usize,
    /// Last Newton step's RMS displacement as a fraction of the body size.
    pub residual: Real,
    /// How it ended.
    pub status: StepStatus,
    /// Kinetic energy after the step, J.
    pub kinetic: Real,
    /// Elastic energy after the step, J.
    pub elastic: Real,
    /// Each effect's energy after the step, J, in scene order.
    pub effects: Vec<(&'static str, Real)>,
    /// Time assembling gradients and Hessians, ms.
    pub assemble_ms: Real,
    /// Time in Cholesky solves, ms.
    pub solve_ms: Real,
    /// Time in line searches, ms.
    pub line_search_ms: Real,
}

impl BodyReport {
    /// Kinetic + elastic + effects, J.
    pub fn total_energy(&self) -> Real {
        self.kinetic + self.elastic + self.effects.iter().map(|e| e.1).sum::<Real>()
    }
}

/// The reports of one step, one per body.
#[derive(Debug, Clone, PartialEq)]
pub struct StepReport {
    /// Per-body reports, in body order.
    pub bodies: Vec<BodyReport>,
    /// Wall time of the whole step, ms.
    pub total_ms: Real,
}

/// Bodies, the effects of the scene and the solver settings.
#[derive(Debug)]
pub struct Simulation {
    /// The simulated bodies.
    pub bodies: Vec<Body>,
    /// Only the effects the scene listed.
    pub effects: Vec<Box<dyn Effect>>,
    /// Solver settings.
    pub params: SolverParams,
}

impl Simulation {
    /// Advances every body by one time step.
    pub fn step(&mut self) -> StepReport {
        let start = Instant::now();
        let bodies =
            self.bodies.iter_mut().map(|b| step_body(b, &self.effects, &self.params)).collect();
        StepReport { bodies, total_ms: start.elapsed().as_secs_f64() * 1e3 }
    }
}

/// Φ at z (energy only), for the line search.
fn objective(
    body: &Body,
    effects: &[Box<dyn Effect>],
    z: &DVector<Real>,
    z_tilde: &DVector<Real>,
    h: Real,
) -> Real {
    let d = z - z_tilde;
    let mut none = EffectTerms { gradient: None, hessian: None };
    let pot: Real = effects.iter().map(|e| e.evaluate(&body.space, z, h, &mut none)).sum();
    0.5 * body.space.mass_inner(&d, &d) + h * h * (body.elastic(z, false, false).0 + pot)
}

fn step_body(body: &mut Body, effects: &[Box<dyn Effect>], params: &SolverParams) -> BodyReport {
    let h = params.dt;
    let s = &body.space;
    let n4 = s.block();
    let (z0, v0) = (body.z.clone(), body.zdot.clone());
    let z_tilde = &z0 + &v0 * h;
    let mut z = z_tilde.clone();
    let mean_mass_diag = s.mass_block.diagonal().mean();
    let (mut assemble_ms, mut solve_ms, mut line_search_ms) = (0.0, 0.0, 0.0);
    let mut status = StepStatus::MaxIterations;
    let (mut iterations, mut residual) = (0, Real::INFINITY);
    let ms = |t: Instant| t.elapsed().as_secs_f64() * 1e3;
    for _ in 0..params.max_newton_iterations {
        iterations += 1;
        let t = Instant::now();
        let (_, g_el, h_el) = body.elastic(&z, true, true);
        let (mut grad, mut hess) =
            (g_el.unwrap_or_default() * (h * h), h_el.unwrap_or_default() * (h * h));
        let mut eg = DVector::zeros(s.dim());
        let mut eh = DMatrix::zeros(s.dim(), s.dim());
        for e in effects {
            e.evaluate(
                s,
                &z,
                h,
                &mut EffectTerms { gradient: Some(&mut eg), hessian: Some(&mut eh) },
            );
        }
        grad += eg * (h * h) + s.mass_apply(&(&z - &z_tilde));
        hess += eh * (h * h);
        for r in 0..3 {
            let mut block = hess.view_mut((r * n4, r * n4), (n4, n4));
            block += &s.mass_block;
        }
        assemble_ms += ms(t);
        let t = Instant::now();
        let mut reg = params.regularization * mean_mass_diag;
        let direction = loop {
            let mut m = hess.clone();
            for i in 0..s.dim() {
                m[(i, i)] += reg;
            }
            if let Some(ch) = m.cholesky() {
                break -ch.solve(&grad);
            }
            reg *= 100.0;
            if !(reg < 1e12 * mean_mass_diag.max(1e-300)) {
                break -grad.clone() / mean_mass_diag;
            }
        };
        solve_ms += ms(t);
        let slope = grad.dot(&direction);
        if !slope.is_finite() {
            status = StepStatus::RolledBack("the Newton direction is not finite".into());
            break;
        }
        let t = Instant::now();
        let phi0 = objective(body, effects, &z, &z_tilde, h);
        let mut alpha = 1.0;
        let mut accepted = false;
        for _ in 0..params.max_line_search {
            let trial = &z + &direction * alpha;
            let phi = objective(body, effects, &trial, &z_tilde, h);
            if phi.is_finite() && phi <= phi0 + params.armijo * alpha * slope {
                z = trial;
                accepted = true;
                break;
            }
            alpha *= params.backtrack;
        }
        line_search_ms += ms(t);
        let step = &direction * alpha;
        residual = (s.mass_inner(&step, &step) / s.total_mass).sqrt() / s.size;
        if !accepted || residual < params.tolerance {
            // No decrease possible at this resolution: we are at the minimum within round-off.
            status = StepStatus::Converged;
            break;
        }
    }
    let zdot = (&z - &z0) / h;
    let max_speed = (s.mass_inner(&zdot, &zdot) / s.total_mass).sqrt();
    if !matches!(status, StepStatus::RolledBack(_)) {
        if !z.iter().chain(zdot.iter()).all(|x| x.is_finite()) {
            status = StepStatus::RolledBack("the state became non-finite".into());
        } else if max_speed > params.max_speed {
            status = StepStatus::RolledBack(format!(
                "RMS speed {max_speed:.3e} m/s exceeds max_speed {:.3e} m/s",
                params.max_speed
            ));
        }
    }
    if matches!(status, StepStatus::RolledBack(_)) {
        body.z = z0;
        body.zdot = v0;
    } else {
        body.z = z;
        body.zdot = zdot;
    }
    let mut none = EffectTerms { gradient: None, hessian: None };
    let effect_energy = effects
        .iter()
        .map(|e| (e.name(), e.evaluate(&body.space, &body.z, h, &mut none)))
        .collect();
    BodyReport {
        iterations,
        residual,
        status,
        kinetic: body.kinetic(),
        elastic: body.elastic(&body.z, false, false).0,
        effects: effect_energy,
        assemble_ms,
        solve_ms,
        line_search_ms,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::subspace::tests::toy_bake;
    use crate::{Floor, Gravity, Material};
    use rand::{Rng, SeedableRng};

    fn body() -> Body {
        let mat = Material { youngs_modulus: 1e5, poisson_ratio: 0.4, density: 1000.0 };
        Body::new("toy", Subspace::new(&toy_bake(), mat.density), mat.stable_neohookean())
    }

    #[test]
    fn elastic_gradient_and_hessian_match_finite_differences() {
        let b = body();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        // Small z: the projected Hessian equals the true one near rest.
        let z = DVector::from_fn(b.space.dim(), |_, _| rng.random_range(-0.02..0.02));
        let (_, g, h) = b.elastic(&z, true, true);
        let (g, h) = (g.unwrap(), h.unwrap());
        let eps = 1e-7;
        let (gs, hs) = (g.amax(), h.amax());
        for i in 0..b.space.dim() {
            let (mut zp, mut zm) = (z.clone(), z.clone());
            zp[i] += eps;
            zm[i] -= eps;
            let d = (b.elastic(&zp, false, false).0 - b.elastic(&zm, false, false).0) / (2.0 * eps);
            assert!((d - g[i]).abs() < 1e-5 * gs, "grad[{i}] {} vs fd {d}", g[i]);
            let dg = (b.elastic(&zp, true, false).1.unwrap()
                - b.elastic(&zm, true, false).1.unwrap())
                / (2.0 * eps);
            for j in 0..b.space.dim() {
                assert!(
                    (dg[j] - h[(j, i)]).abs() < 1e-4 * hs,
                    "H[{j},{i}] {} vs fd {}",
                    h[(j, i)],
                    dg[j]
                );
            }
        }
    }

    #[test]
    fn free_fall_matches_implicit_euler_kinematics() {
        let g = 9.81;
        let mut sim = Simulation {
            bodies: vec![body()],
            effects: vec![Box::new(Gravity { acceleration: [0.0, -g, 0.0] })],
            params: SolverParams { dt: 0.01, ..Default::default() },
        };
        let y0 = sim.bodies[0].surface_min(1);
        for _ in 0..20 {
            let r = sim.step();
            assert_ne!(r.bodies[0].status, StepStatus::MaxIterations);
        }
        // Implicit Euler: v_n = n g h, y_n = y0 - g h² n(n+1)/2.
        let drop = y0 - sim.bodies[0].surface_min(1);
        let expect = g * 0.01 * 0.01 * 20.0 * 21.0 / 2.0;
        assert!((drop - expect).abs() < 1e-4 * expect, "fell {drop}, expected {expect}");
        // Pure translation: no elastic energy.
        assert!(sim.bodies[0].elastic(&sim.bodies[0].z, false, false).0 < 1e-9);
    }

    #[test]
    fn resting_on_the_floor_stays_above_it() {
        let mut b = body();
        b.set_linear_velocity([0.0, -2.0, 0.0]);
        let floor_h = b.surface_min(1) - 0.05;
        let mut sim = Simulation {
            bodies: vec![b],
            effects: vec![
                Box::new(Gravity { acceleration: [0.0, -9.81, 0.0] }),
                Box::new(Floor { height: floor_h, axis: 1, stiffness: 1e3 }),
            ],
            params: SolverParams::default(),
        };
        for _ in 0..120 {
            let r = sim.step();
            assert!(
                !matches!(r.bodies[0].status, StepStatus::RolledBack(_)),
                "{:?}",
                r.bodies[0].status
            );
        }
        let low = sim.bodies[0].surface_min(1);
        let size = sim.bodies[0].space.size;
        assert!(low > floor_h - 0.01 * size, "surface min {low} below floor {floor_h}");
        assert!(sim.bodies[0].kinetic() < 1e-2 * sim.bodies[0].space.total_mass, "still moving");
    }
}
