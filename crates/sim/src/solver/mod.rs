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
//! Files: `body.rs` (a body, its elastic energy / gradient / Hessian), `newton.rs` (one
//! step: Newton, line search, substeps, rollback), `report.rs` (what a step reports).

mod body;
mod newton;
mod report;
#[cfg(test)]
mod tests;

pub use body::{Body, ElasticTerms};
pub use newton::Factor;
pub use report::{BodyReport, EffectEnergy, StepReport, StepStatus};

use std::time::Instant;

use crate::Real;
use crate::effect::ContactCloud;
use newton::step_body;

/// How Newton builds its Hessian.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NewtonMode {
    /// Assemble the SPD-projected elastic Hessian at every iteration.
    Full,
    /// Reuse the elastic Hessian assembled at rest, refreshed every `refresh_every` steps
    /// (0 = never) and after a step that ran out of Newton iterations with it; effects
    /// still add their current Hessians.
    Fast {
        /// Steps between refreshes (0 = keep the rest Hessian).
        refresh_every: usize,
    },
}

/// Solver settings (units in each field).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverParams {
    /// Time step h, s.
    pub dt: Real,
    /// Newton iterations per step at most.
    pub max_newton_iterations: usize,
    /// Newton stops when its step moves the cubature points by less than this fraction of
    /// the body size (mass-weighted RMS). 1e-4 by default: the accuracy study measures the
    /// same error to four digits at 1e-3 … 1e-6 (`physskin accuracy`, tolerance rows), and
    /// contact steps take about 3 iterations at 1e-4 against 5 at 1e-5.
    pub tolerance: Real,
    /// Tikhonov term added to the Hessian, as a fraction of the mean diagonal of M.
    pub regularization: Real,
    /// Armijo sufficient-decrease constant.
    pub armijo: Real,
    /// Backtracking factor for the line search.
    pub backtrack: Real,
    /// Line-search tries per Newton iteration.
    pub max_line_search: usize,
    /// Longest Newton step tried, as the RMS displacement of the cubature points in
    /// fractions of the body size; longer directions are shortened to it first (a trust
    /// region against near-singular Hessians).
    pub max_step: Real,
    /// A body whose points move faster than this (m/s) after a step is rolled back.
    pub max_speed: Real,
    /// Full or fast Newton.
    pub mode: NewtonMode,
    /// A step whose Newton solve ends unconverged with a residual above this fraction of
    /// the body size (or is rolled back) is redone as two half steps, recursively.
    pub substep_residual: Real,
    /// Halvings allowed per step (0 = never substep; 3 = down to dt/8).
    pub max_substep_depth: usize,
}

impl Default for SolverParams {
    fn default() -> Self {
        SolverParams {
            dt: 1.0 / 60.0,
            max_newton_iterations: 8,
            tolerance: 1e-4,
            regularization: 1e-6,
            armijo: 1e-3,
            backtrack: 0.6,
            max_line_search: 20,
            max_step: 0.5,
            max_speed: 1e3,
            mode: NewtonMode::Full,
            substep_residual: 1e-3,
            max_substep_depth: 3,
        }
    }
}

/// Bodies and the solver settings; each body carries the effects the scene lists for it.
#[derive(Debug)]
pub struct Simulation {
    /// The simulated bodies.
    pub bodies: Vec<Body>,
    /// Solver settings.
    pub params: SolverParams,
    /// Simulated time, s.
    pub time: Real,
}

impl Simulation {
    /// Bodies at time 0.
    pub fn new(bodies: Vec<Body>, params: SolverParams) -> Simulation {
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
