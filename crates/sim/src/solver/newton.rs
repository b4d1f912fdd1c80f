//! One implicit Euler solve of one body: Newton (full or fast), trust region, Armijo line
//! search, the energy guard and the roll-back of a non-finite or too fast result. The
//! step around it (substeps, retries, the final roll-back) is in `step.rs`.

use std::time::Instant;

use nalgebra::{DMatrix, DVector};

use super::factor::{Factor, FastFactor, factor_spd};
use super::{Body, BodyReport, EffectEnergy, NewtonMode, SolverParams, StepStatus};
use crate::effect::{EffectTerms, StepContext};
use crate::{Effect, ElasticMaterial, Real, Subspace};

/// Φ at z (energy only), for the line search.
fn objective<M: ElasticMaterial>(
    body: &Body<M>,
    ctx: &StepContext<'_>,
    z: &DVector<Real>,
    z_tilde: &DVector<Real>,
) -> Real {
    let h = ctx.dt;
    let d = z - z_tilde;
    let mut pot: Real =
        body.effects.iter().map(|e| e.evaluate(ctx, z, &mut EffectTerms::none())).sum();
    if let Some(c) = &body.contact {
        pot += c.evaluate(ctx, z, &mut EffectTerms::none());
    }
    0.5 * body.space.mass_inner(&d, &d) + h * h * (body.elastic(z, false, false).0 + pot)
}

/// A step's size as the convergence test measures it: the mass-weighted RMS displacement
/// of the cubature points, as a fraction of the body size.
fn step_length(s: &Subspace, d: &DVector<Real>) -> Real {
    (s.mass_inner(d, d) / s.total_mass).sqrt() / s.size
}

/// Builds fast mode's factor for step size `h` (see [`FastFactor`]).
fn fast_factor<M: ElasticMaterial>(
    body: &Body<M>,
    params: &SolverParams,
    z0: &DVector<Real>,
    v0: &DVector<Real>,
    time: Real,
    h: Real,
) -> FastFactor {
    let s = &body.space;
    let z_ref = if body.fast_factor.is_none() { DVector::zeros(z0.len()) } else { z0.clone() };
    let mut a = body.elastic(&z_ref, false, true).2.unwrap_or_default();
    let ctx = StepContext { space: s, z_start: z0, zdot_start: v0, dt: h, time };
    {
        let mut terms = EffectTerms::new(None, Some(&mut a));
        for e in body.effects.iter().filter(|e| e.constant_hessian()) {
            e.evaluate(&ctx, z0, &mut terms);
        }
    }
    a *= h * h;
    s.add_mass(&mut a, 1.0);
    let mean_mass = s.mass_block.diagonal().mean();
    body.mask_matrix(&mut a, mean_mass);
    let reg = params.regularization * mean_mass;
    let matrix = a.clone();
    let cholesky = factor_spd(a, reg, mean_mass).unwrap_or_else(|| {
        // M alone is SPD for any bake that passed `check`; fall back to it.
        let mut m = DMatrix::zeros(s.dim(), s.dim());
        s.add_mass(&mut m, 1.0);
        body.mask_matrix(&mut m, mean_mass);
        factor_spd(m, reg, mean_mass)
            .or_else(|| Factor::new(&DMatrix::identity(s.dim(), s.dim()), 0.0))
            .expect("I is SPD")
    });
    FastFactor { step: body.steps, h, matrix, cholesky }
}

/// Total energy may grow by this fraction per step before the step counts as failed
/// (round-off and the Newton tolerance; implicit Euler itself only dissipates).
const ENERGY_SLACK: Real = 1e-2;

/// One implicit Euler solve of step `h` ending at `time`: set-up ([`begin_solve`]), Newton
/// from z_n with the clamps at their end poses ([`newton`]), then the result checked,
/// measured and kept ([`finish_solve`]).
pub(super) fn solve_step<M: ElasticMaterial>(
    body: &mut Body<M>,
    params: &SolverParams,
    time: Real,
    h: Real,
) -> BodyReport {
    let (z0, v0) = (body.z.clone(), body.zdot.clone());
    begin_solve(body, params, &z0, &v0, time, h);
    let body_ref: &Body<M> = body;
    let s = &body_ref.space;
    let ctx = StepContext { space: s, z_start: &z0, zdot_start: &v0, dt: h, time };
    let energy_may_grow = body_ref.effects.iter().any(|e| e.supplies_energy())
        || body_ref.contact.as_ref().is_some_and(|c| c.supplies_energy())
        || body_ref.clamps_move();
    let energy_start = 0.5 * s.mass_inner(&v0, &v0)
        + body_ref.elastic(&z0, false, false).0
        + body_ref.effects.iter().map(|e| e.potential(&ctx, &z0)).sum::<Real>()
        + body_ref.contact.as_ref().map_or(0.0, |c| c.potential(&ctx, &z0));
    let z_tilde = &z0 + &v0 * h;
    let mut z = z0.clone();
    // Clamp handles sit at their poses for the end of the step; Newton leaves them there.
    body_ref.prescribe(&mut z, time);
    let problem = Problem {
        body: body_ref,
        params,
        ctx,
        z_tilde,
        h,
        mean_mass_diag: s.mass_block.diagonal().mean(),
        fast: body_ref.fast_factor.as_ref().filter(|_| params.mode != NewtonMode::Full),
    };
    let solved = newton(&problem, z);
    let energy = StartEnergy { energy_start, energy_may_grow };
    let (report, z_new, zdot_new) = finish_solve(&problem, solved, energy);
    body.z = z_new;
    body.zdot = zdot_new;
    // A kept factor that no longer converges within the budget (a clamped body bent or
    // twisted away from rest) is refreshed at the next step's start.
    body.fast_stalled =
        params.mode != NewtonMode::Full && report.status == StepStatus::MaxIterations;
    BodyReport { kinetic: body.kinetic(), ..report }
}

/// Starts a solve from (`z0`, `v0`): the effects' and the contact's per-step state, and
/// fast mode's factor rebuilt when stale (never built, due for a refresh, another step
/// size, or the last step stalled with it).
fn begin_solve<M: ElasticMaterial>(
    body: &mut Body<M>,
    params: &SolverParams,
    z0: &DVector<Real>,
    v0: &DVector<Real>,
    time: Real,
    h: Real,
) {
    {
        let ctx = StepContext { space: &body.space, z_start: z0, zdot_start: v0, dt: h, time };
        for e in body.effects.iter_mut() {
            e.begin_step(&ctx);
        }
        if let Some(c) = body.contact.as_mut() {
            c.begin_step(&ctx);
        }
    }
    if let NewtonMode::Fast { refresh_every } = params.mode {
        let stale = match &body.fast_factor {
            None => true,
            Some(f) => {
                (refresh_every > 0 && body.steps >= f.step + refresh_every)
                    || f.h != h
                    || body.fast_stalled
            }
        };
        if stale {
            body.fast_factor = Some(fast_factor(body, params, z0, v0, time, h));
        }
    }
}

/// What one solve holds fixed: the body, settings, step context, inertial predictor z̃,
/// step size, the mean mass diagonal (the scale of the regularisation and of the masked
/// rows) and fast mode's kept factor (`None` in full mode).
struct Problem<'a, M: ElasticMaterial> {
    body: &'a Body<M>,
    params: &'a SolverParams,
    ctx: StepContext<'a>,
    z_tilde: DVector<Real>,
    h: Real,
    mean_mass_diag: Real,
    fast: Option<&'a FastFactor>,
}

/// Where Newton stopped: the iterate, its status, iterations taken, the last step's length
/// (the residual) and the time spent in each phase, ms.
struct Solved {
    z: DVector<Real>,
    status: StepStatus,
    iterations: usize,
    residual: Real,
    assemble_ms: Real,
    solve_ms: Real,
    line_search_ms: Real,
}

/// The energy guard's inputs, from the start of the step.
struct StartEnergy {
    /// Kinetic + elastic + effect potentials at (z_n, ż_n), J.
    energy_start: Real,
    /// Whether something in the scene may feed energy in (then the guard is off).
    energy_may_grow: bool,
}

/// Milliseconds since `t`.
fn elapsed_ms(t: Instant) -> Real {
    t.elapsed().as_secs_f64() * 1e3
}

/// Newton's iterations from `z`: gradient, convergence test with the last factor, Hessian
/// and direction, trust region, then the Armijo line search; stops converged, out of
/// iterations, stalled, or with a non-finite direction.
fn newton<M: ElasticMaterial>(p: &Problem<'_, M>, mut z: DVector<Real>) -> Solved {
    let (params, s) = (p.params, &p.body.space);
    let (mut assemble_ms, mut solve_ms, mut line_search_ms) = (0.0, 0.0, 0.0);
    let mut status = StepStatus::MaxIterations;
    let (mut iterations, mut residual) = (0, Real::INFINITY);
    // ‖∇Φ‖ at the first iterate: a line search that stalls after the gradient fell by 10⁵
    // has converged (round-off), not failed.
    let mut first_gradient: Option<Real> = None;
    // The last iteration's factor (full mode, or fast mode with contacts), to test
    // convergence before assembling anew.
    let mut last_factor: Option<Factor> = None;
    for _ in 0..params.max_newton_iterations {
        iterations += 1;
        let t = Instant::now();
        let (grad, eh) = p.gradient(&z);
        if let Some(prev) = &last_factor {
            // With the previous Hessian the remaining step is already below the tolerance:
            // converged, and the Hessian at z (the bulk of an iteration) is never assembled.
            let d = -prev.solve(&grad);
            let length = step_length(s, &d);
            if length < params.tolerance && grad.dot(&d) <= 0.0 {
                assemble_ms += elapsed_ms(t);
                z += &d;
                residual = length;
                status = StepStatus::Converged;
                break;
            }
        }
        let h_el =
            if p.fast.is_none() { p.body.elastic_terms(&z, false, true).hessian } else { None };
        assemble_ms += elapsed_ms(t);
        let t = Instant::now();
        let direction = p.direction(&z, &grad, eh, h_el, &mut last_factor);
        solve_ms += elapsed_ms(t);
        let length = step_length(s, &direction);
        let direction = if length > params.max_step {
            direction * (params.max_step / length)
        } else {
            direction
        };
        let slope = grad.dot(&direction);
        if !slope.is_finite() {
            status = StepStatus::RolledBack("the Newton direction is not finite".into());
            break;
        }
        if length < params.tolerance && slope <= 0.0 {
            // The whole Newton step is below the tolerance: take it and stop, without the
            // two energy evaluations a line search would cost to confirm it.
            z += &direction;
            residual = length;
            status = StepStatus::Converged;
            break;
        }
        let t = Instant::now();
        first_gradient.get_or_insert(grad.norm());
        let phi0 = objective(p.body, &p.ctx, &z, &p.z_tilde);
        let accepted = p.line_search(&z, &direction, slope, phi0);
        line_search_ms += elapsed_ms(t);
        let full = step_length(s, &direction);
        let Some((trial, alpha)) = accepted else {
            // No decrease along the Newton direction: at the minimum within round-off when
            // the predicted decrease is below Φ's precision, else a failed solve (which
            // the caller answers by substepping).
            residual = full;
            let g = grad.norm();
            let first = *first_gradient.get_or_insert(g);
            if residual < params.tolerance
                || g <= 1e-5 * first
                || -slope <= 1e-12 * phi0.abs().max(1e-300)
            {
                status = StepStatus::Converged;
            } else {
                status = StepStatus::MaxIterations;
                residual = Real::INFINITY;
            }
            break;
        };
        z = trial;
        residual = full * alpha;
        if residual < params.tolerance {
            status = StepStatus::Converged;
            break;
        }
    }
    Solved { z, status, iterations, residual, assemble_ms, solve_ms, line_search_ms }
}

impl<M: ElasticMaterial> Problem<'_, M> {
    /// ∇Φ at `z` (masked) and the Hessian the effects add there, unscaled. Fast mode's
    /// factor holds the constant effect Hessians already: those add their gradient only.
    /// The others (contacts) add their Hessian in both modes.
    fn gradient(&self, z: &DVector<Real>) -> (DVector<Real>, DMatrix<Real>) {
        let (body, s, h, ctx) = (self.body, &self.body.space, self.h, &self.ctx);
        let g_el = body.elastic_terms(z, true, false).gradient;
        let mut grad = g_el.unwrap_or_default() * (h * h);
        let mut eg = DVector::zeros(s.dim());
        let mut eh = DMatrix::zeros(s.dim(), s.dim());
        {
            let mut terms = EffectTerms::new(Some(&mut eg), Some(&mut eh));
            let mut gradient_only = DVector::zeros(s.dim());
            let mut constant = EffectTerms::new(Some(&mut gradient_only), None);
            for e in &body.effects {
                if self.fast.is_some() && e.constant_hessian() {
                    e.evaluate(ctx, z, &mut constant);
                } else {
                    e.evaluate(ctx, z, &mut terms);
                }
            }
            if let Some(c) = &body.contact {
                c.evaluate(ctx, z, &mut terms);
            }
            drop((terms, constant));
            eg += gradient_only;
        }
        grad += eg * (h * h) + s.mass_apply(&(z - &self.z_tilde));
        body.mask_gradient(&mut grad);
        (grad, eh)
    }

    /// The Newton direction for `grad`, from the effects' Hessian `eh` and (full mode) the
    /// exact elastic Hessian `h_el`; keeps a factor it builds in `last_factor` for the next
    /// iteration's convergence test.
    fn direction(
        &self,
        z: &DVector<Real>,
        grad: &DVector<Real>,
        eh: DMatrix<Real>,
        h_el: Option<DMatrix<Real>>,
        last_factor: &mut Option<Factor>,
    ) -> DVector<Real> {
        let (h, mean_mass_diag) = (self.h, self.mean_mass_diag);
        let reg = self.params.regularization * mean_mass_diag;
        match self.fast {
            // Nothing but the constant terms: the kept factor. Contacts active: their
            // Hessian on top of the kept matrix, factorised for this iteration (204 dofs:
            // 0.06 ms), so contact stiffness does not have to be found by line search.
            Some(f) if eh.iter().all(|&x| x == 0.0) => -f.cholesky.solve(grad),
            Some(f) => {
                let mut a = eh;
                a.zip_apply(&f.matrix, |x, m| *x = m + h * h * *x);
                self.body.mask_matrix(&mut a, mean_mass_diag);
                let factor = factor_spd(a, reg, mean_mass_diag);
                let d = factor.as_ref().map_or_else(|| f.cholesky.solve(grad), |c| c.solve(grad));
                // Kept for the next iteration's convergence test, as in full mode.
                *last_factor = factor;
                -d
            }
            None => {
                let (body, s) = (self.body, &self.body.space);
                let mut hess = h_el.unwrap_or_default() * (h * h) + eh * (h * h);
                s.add_mass(&mut hess, 1.0);
                body.mask_matrix(&mut hess, mean_mass_diag);
                // The exact Hessian first (quadratic convergence) when the system is positive
                // definite with it; the per-point SPD projection only when it is not.
                let factor = Factor::new(&hess, reg).or_else(|| {
                    if let Some(c) = body.spd_projection(z).1 {
                        hess += c * (h * h);
                        body.mask_matrix(&mut hess, mean_mass_diag);
                    }
                    factor_spd(hess, reg, mean_mass_diag)
                });
                let d = match &factor {
                    Some(f) => -f.solve(grad),
                    None => -grad.clone() / mean_mass_diag, // a gradient step scaled by the mass
                };
                *last_factor = factor;
                d
            }
        }
    }

    /// Backtracking from the full step along `direction` until Φ falls by the Armijo
    /// fraction of the predicted decrease `slope`: the accepted iterate and its step
    /// fraction, or `None` after `max_line_search` tries.
    fn line_search(
        &self,
        z: &DVector<Real>,
        direction: &DVector<Real>,
        slope: Real,
        phi0: Real,
    ) -> Option<(DVector<Real>, Real)> {
        let params = self.params;
        let mut alpha = 1.0;
        for _ in 0..params.max_line_search {
            let trial = z + direction * alpha;
            let phi = objective(self.body, &self.ctx, &trial, &self.z_tilde);
            if phi.is_finite() && phi <= phi0 + params.armijo * alpha * slope {
                return Some((trial, alpha));
            }
            alpha *= params.backtrack;
        }
        None
    }
}

/// The end of a solve: the state rolled back to the start when it is not finite or too
/// fast, the effects' energies there, the energy guard, and the report (its `kinetic`
/// left at 0 for the caller, who sets it from the body's new state) with the new z and ż.
fn finish_solve<M: ElasticMaterial>(
    p: &Problem<'_, M>,
    solved: Solved,
    start: StartEnergy,
) -> (BodyReport, DVector<Real>, DVector<Real>) {
    let (body, params, ctx, s) = (p.body, p.params, &p.ctx, &p.body.space);
    let Solved { z, mut status, iterations, residual, assemble_ms, solve_ms, line_search_ms } =
        solved;
    let (z0, v0) = (ctx.z_start, ctx.zdot_start);
    let zdot = (&z - z0) / p.h;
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
    let (z_new, zdot_new) = if matches!(status, StepStatus::RolledBack(_)) {
        (z0.clone(), v0.clone())
    } else {
        (z, zdot)
    };
    let mut effects: Vec<EffectEnergy> = body
        .effects
        .iter()
        .map(|e| EffectEnergy {
            name: e.name(),
            energy: e.evaluate(ctx, &z_new, &mut EffectTerms::none()),
            potential: e.potential(ctx, &z_new),
        })
        .collect();
    if let Some(c) = &body.contact {
        effects.push(EffectEnergy {
            name: c.name(),
            energy: c.evaluate(ctx, &z_new, &mut EffectTerms::none()),
            potential: c.potential(ctx, &z_new),
        });
    }
    let contact_queries = body.effects.iter().map(|e| e.take_queries()).sum::<usize>()
        + body.contact.as_ref().map_or(0, |c| c.take_queries());
    let elastic = body.elastic(&z_new, false, false).0;
    let energy_end = 0.5 * s.mass_inner(&zdot_new, &zdot_new)
        + elastic
        + effects.iter().map(|e| e.potential).sum::<Real>();
    let StartEnergy { energy_start, energy_may_grow } = start;
    let energy_violation = (!energy_may_grow
        && energy_end > energy_start + ENERGY_SLACK * energy_start.abs().max(1e-12))
    .then(|| {
        format!(
            "the total energy grew from {energy_start:.4e} J to {energy_end:.4e} J in one step \
             with nothing in the scene to supply it"
        )
    });
    let report = BodyReport {
        iterations,
        residual,
        status,
        kinetic: 0.0,
        elastic,
        effects,
        contact_queries,
        substeps: 1,
        energy_start,
        energy_violation,
        assemble_ms,
        solve_ms,
        line_search_ms,
    };
    (report, z_new, zdot_new)
}
