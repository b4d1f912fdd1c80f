//! Implicit Euler in the subspace by Newton's method (PAPER.md §6):
//! Φ(z) = ½ (z − z̃)ᵀ M (z − z̃) + h² (Σ_p v_p ψ(F_p(z)) + Σ effects), z̃ = z_n + h ż_n,
//! with per-point Hessians projected to SPD, Cholesky, and a backtracking Armijo line search.
//! Newton starts from z_n, a state the contacts accepted, not from the inertial predictor z̃,
//! which at large steps throws contact points deep into the floor or an obstacle.
//! `Fast` mode reuses the elastic Hessian of the last refresh (at rest by default, again
//! after a step that ran out of iterations), so an iteration costs a gradient, a solve and
//! the line search. A step that ends non-finite or
//! implausibly fast is rolled back and reported, never a panic. Sums over cubature points
//! use a fixed partition, so a run is bit-identical whatever the thread count.
//!
//! Files: `body.rs` (a body, its elastic energy / gradient / Hessian), `factor.rs` (the
//! Cholesky factors Newton solves with), `newton.rs` (one solve: Newton, line search,
//! energy guard), `step.rs` (one step: substeps, retries, roll-back), `params.rs` (the
//! settings and their check), `report.rs` (what a step reports).

mod body;
mod factor;
mod newton;
mod params;
mod report;
mod step;
#[cfg(test)]
mod tests;

pub use body::{Body, ElasticTerms};
pub use factor::Factor;
pub use params::{NewtonMode, ParamsError, SolverParams};
pub use report::{BodyReport, EffectEnergy, StepReport, StepStatus};

use std::time::Instant;

use crate::effect::ContactCloud;
use crate::{ElasticMaterial, NeoHookean, Real};
use step::step_body;

/// Bodies and the solver settings; each body carries the effects the scene lists for it.
/// Generic over the bodies' elastic model like [`Body`] (Neo-Hookean when unnamed).
#[derive(Debug)]
pub struct Simulation<M: ElasticMaterial = NeoHookean> {
    /// The simulated bodies.
    pub bodies: Vec<Body<M>>,
    /// Solver settings.
    pub params: SolverParams,
    /// Simulated time, s.
    pub time: Real,
}

impl<M: ElasticMaterial> Simulation<M> {
    /// Bodies at time 0.
    pub fn new(bodies: Vec<Body<M>>, params: SolverParams) -> Simulation<M> {
        Simulation { bodies, params, time: 0.0 }
    }

    /// Advances every body by one time step. Bodies in contact are solved in order, each
    /// against the others' latest contact points.
    pub fn step(&mut self) -> StepReport {
        let start = Instant::now();
        let time = self.time + self.params.dt;
        let mut reports = Vec::with_capacity(self.bodies.len());
        for i in 0..self.bodies.len() {
            if self.bodies[i].contact.is_some() {
                let cloud = self.others_cloud(i);
                if let Some(c) = self.bodies[i].contact.as_mut() {
                    c.set_others(cloud);
                }
            }
            reports.push(step_body(&mut self.bodies[i], &self.params, time));
        }
        self.time = time;
        StepReport { bodies: reports, total_ms: start.elapsed().as_secs_f64() * 1e3 }
    }

    /// The contact points of every body but `i` that takes part in contact.
    fn others_cloud(&self, i: usize) -> ContactCloud {
        let mut cloud = ContactCloud::default();
        for (j, b) in self.bodies.iter().enumerate() {
            let Some(c) = b.contact.as_ref().filter(|_| j != i) else { continue };
            for (k, x) in b.contact_positions().into_iter().enumerate() {
                cloud.positions.push(x);
                cloud.shifts.push(b.space.contact_velocity(k, &b.zdot) * self.params.dt);
                cloud.radii.push(c.radius);
            }
        }
        cloud
    }
}
