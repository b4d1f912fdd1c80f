//! One implicit Euler solve of one body: Newton (full or fast), trust region, Armijo line
//! search, the energy guard and the roll-back of a non-finite or too fast result. The
//! step around it (substeps, retries, the final roll-back) is in `step.rs`.

use std::cell::RefCell;
use std::time::Instant;

use nalgebra::{DMatrix, DVector};

use super::factor::{Factor, FastFactor, factor_spd};
use super::{Body, BodyReport, EffectEnergy, NewtonMode, SolverParams, StepStatus};
use crate::effect::{EffectTerms, PointHessians, StepContext};
use crate::{Effect, ElasticMaterial, Real, Subspace};

/// The last elastic energy a solve evaluated, where, and the gradient there when it was
/// asked for. A solve asks for them at the same z several times: the energy guard's start
/// (the last step's end), Φ at an iterate whose gradient gave the energy, the gradient at
/// the line search's accepted trial, the report's energy at the end. Each fresh one is a
/// pass over the cubature points. Keyed by z alone: a body's material is fixed over its
/// steps.
#[derive(Debug, Default)]
struct ElasticMemo(RefCell<Option<Remembered>>);

/// What [`ElasticMemo`] holds.
#[derive(Debug, Clone)]
struct Remembered {
    z: DVector<Real>,
    energy: Real,
    gradient: Option<DVector<Real>>,
}

impl ElasticMemo {
    /// Starts from a remembered (z, energy), such as the last step's end state.
    fn seeded(known: Option<(DVector<Real>, Real)>) -> ElasticMemo {
        ElasticMemo(RefCell::new(known.map(|(z, energy)| Remembered { z, energy, gradient: None })))
    }

    /// The elastic energy at `z`, from the memo when it was the last one evaluated.
    fn energy<M: ElasticMaterial>(&self, body: &Body<M>, z: &DVector<Real>) -> Real {
        if let Some(r) = &*self.0.borrow()
            && r.z == *z
        {
            return r.energy;
        }
        let energy = body.elastic(z, false, false).0;
        *self.0.borrow_mut() = Some(Remembered { z: z.clone(), energy, gradient: None });
        energy
    }

    /// The elastic energy and gradient at `z`, from the memo when they were the last
    /// evaluated.
    fn with_gradient<M: ElasticMaterial>(
        &self,
        body: &Body<M>,
        z: &DVector<Real>,
    ) -> (Real, DVector<Real>) {
        if let Some(Remembered { z: at, energy, gradient: Some(g) }) = &*self.0.borrow()
            && at == z
        {
            return (*energy, g.clone());
        }
        let t = body.elastic_terms(z, true, false);
        let g = t.gradient.unwrap_or_default();
        *self.0.borrow_mut() =
            Some(Remembered { z: z.clone(), energy: t.energy, gradient: Some(g.clone()) });
        (t.energy, g)
    }

    fn into_inner(self) -> Option<(DVector<Real>, Real)> {
        self.0.into_inner().map(|r| (r.z, r.energy))
    }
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
    let (cholesky, reg) = factor_spd(a, reg, mean_mass).unwrap_or_else(|| {
        // M alone is SPD for any bake that passed `check`; fall back to it.
        let mut m = DMatrix::zeros(s.dim(), s.dim());
        s.add_mass(&mut m, 1.0);
        body.mask_matrix(&mut m, mean_mass);
        factor_spd(m, reg, mean_mass)
            .or_else(|| Some((Factor::new(&DMatrix::identity(s.dim(), s.dim()), 0.0)?, reg)))
            .expect("I is SPD")
    });
    FastFactor { step: body.steps, h, matrix, cholesky, reg }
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
    let memo = ElasticMemo::seeded(body.end_elastic.take());
    let body_ref: &Body<M> = body;
    let s = &body_ref.space;
    let ctx = StepContext { space: s, z_start: &z0, zdot_start: &v0, dt: h, time };
    let energy_may_grow = body_ref.effects.iter().any(|e| e.supplies_energy())
        || body_ref.contact.as_ref().is_some_and(|c| c.supplies_energy())
        || body_ref.clamps_move();
    let energy_start = 0.5 * s.mass_inner(&v0, &v0)
        + memo.energy(body_ref, &z0)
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
        memo,
    };
    let solved = newton(&problem, z);
    let energy = StartEnergy { energy_start, energy_may_grow };
    let (report, z_new, zdot_new) = finish_solve(&problem, solved, energy);
    // finish_solve evaluated the end state's energy last: the next step starts there.
    let end_elastic = problem.memo.into_inner().filter(|(at, _)| *at == z_new);
    body.end_elastic = end_elastic;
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
/// rows), fast mode's kept factor (`None` in full mode) and the last elastic energy.
struct Problem<'a, M: ElasticMaterial> {
    body: &'a Body<M>,
    params: &'a SolverParams,
    ctx: StepContext<'a>,
    z_tilde: DVector<Real>,
    h: Real,
    mean_mass_diag: Real,
    fast: Option<&'a FastFactor>,
    memo: ElasticMemo,
}

/// The Hessian the effects add at an iterate, unscaled and not yet summed: what they
/// wrote as dense matrices (full mode only; fast mode's are in the kept factor) and their
/// point Hessians (contacts).
struct EffectHessian {
    dense: Option<DMatrix<Real>>,
    points: PointHessians,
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
    // Φ at z when the line search that accepted z computed it.
    let mut phi_z: Option<Real> = None;
    for _ in 0..params.max_newton_iterations {
        iterations += 1;
        let t = Instant::now();
        let (grad, effect_hessian) = p.gradient(&z);
        if let Some(prev) = &last_factor {
            // With the previous Hessian the remaining step is already below the tolerance:
            // z is converged, and the Hessian at z (the bulk of an iteration: the elastic
            // one in full mode, the contacts' point Hessians in both) is never assembled.
            // z stays where it is: its energy is known from this gradient, z + d's would
            // take another pass over the points, for a move below the tolerance.
            let d = -prev.solve(&grad);
            let length = step_length(s, &d);
            if length < params.tolerance && grad.dot(&d) <= 0.0 {
                assemble_ms += elapsed_ms(t);
                residual = length;
                status = StepStatus::Converged;
                break;
            }
        }
        let system = p.system(&z, &effect_hessian);
        assemble_ms += elapsed_ms(t);
        let t = Instant::now();
        let direction = p.direction(&z, &grad, system, &effect_hessian, &mut last_factor);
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
        let phi0 = phi_z.take().unwrap_or_else(|| p.objective(&z, false));
        let accepted = p.line_search(&z, &direction, slope, phi0);
        line_search_ms += elapsed_ms(t);
        let full = step_length(s, &direction);
        let Some((trial, alpha, phi)) = accepted else {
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
        phi_z = Some(phi);
        residual = full * alpha;
        if residual < params.tolerance {
            status = StepStatus::Converged;
            break;
        }
    }
    Solved { z, status, iterations, residual, assemble_ms, solve_ms, line_search_ms }
}

impl<M: ElasticMaterial> Problem<'_, M> {
    /// Φ at z (energy only), for the line search. `with_gradient`: the elastic gradient
    /// is computed in the same pass and remembered, for a trial the next iteration is
    /// likely to start from (a gradient costs less than a second pass for it).
    fn objective(&self, z: &DVector<Real>, with_gradient: bool) -> Real {
        let (body, ctx, h) = (self.body, &self.ctx, self.h);
        let d = z - &self.z_tilde;
        let mut pot: Real =
            body.effects.iter().map(|e| e.evaluate(ctx, z, &mut EffectTerms::none())).sum();
        if let Some(c) = &body.contact {
            pot += c.evaluate(ctx, z, &mut EffectTerms::none());
        }
        let elastic = if with_gradient {
            self.memo.with_gradient(body, z).0
        } else {
            self.memo.energy(body, z)
        };
        0.5 * body.space.mass_inner(&d, &d) + h * h * (elastic + pot)
    }

    /// ∇Φ at `z` (masked) and the Hessian the effects add there, unscaled, still to be
    /// summed: a converged iteration never needs it. Fast mode's kept factor holds the
    /// constant effect Hessians already: those add their gradient only, and the others
    /// (contacts) their point Hessians. Full mode takes every effect's Hessian.
    fn gradient(&self, z: &DVector<Real>) -> (DVector<Real>, EffectHessian) {
        let (body, s, h, ctx) = (self.body, &self.body.space, self.h, &self.ctx);
        let mut grad = self.memo.with_gradient(body, z).1 * (h * h);
        let mut eg = DVector::zeros(s.dim());
        let mut dense = self.fast.is_none().then(|| DMatrix::zeros(s.dim(), s.dim()));
        let points;
        {
            let mut terms = match dense.as_mut() {
                Some(eh) => EffectTerms::new(Some(&mut eg), Some(eh)),
                None => EffectTerms::point_hessians(Some(&mut eg)),
            };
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
            drop(constant);
            points = terms.defer();
            eg += gradient_only;
        }
        grad += eg * (h * h) + s.mass_apply(&(z - &self.z_tilde));
        body.mask_gradient(&mut grad);
        (grad, EffectHessian { dense, points })
    }

    /// The Newton system matrix at `z` (masked), or `None` in fast mode when the kept
    /// factor alone is the system (no contact active). Fast mode: the kept matrix plus h²
    /// times the contacts' point Hessians, factorised per iteration (204 dofs: tens of
    /// microseconds), so contact stiffness does not have to be found by line search. Full
    /// mode: M + h² (K(z) + the effects' Hessian), K exact (the SPD projection is added by
    /// [`Problem::direction`] only where this does not factor).
    fn system(&self, z: &DVector<Real>, effects: &EffectHessian) -> Option<DMatrix<Real>> {
        let (h, body) = (self.h, self.body);
        let EffectHessian { dense, points } = effects;
        let mut a = match self.fast {
            Some(_) if points.is_empty() => return None,
            Some(f) => f.matrix.clone(),
            None => {
                let mut k = body.elastic_terms(z, false, true).hessian.unwrap_or_default();
                k *= h * h;
                if let Some(eh) = dense {
                    k.zip_apply(eh, |x, e| *x += h * h * e);
                }
                body.space.add_mass(&mut k, 1.0);
                k
            }
        };
        points.add_scaled_to(&mut a, h * h);
        body.mask_matrix(&mut a, self.mean_mass_diag);
        Some(a)
    }

    /// The Newton direction for `grad` from [`Problem::system`]'s matrix (fast mode's kept
    /// factor where that is `None`); keeps a factor it builds in `last_factor` for the
    /// next iteration's convergence test.
    fn direction(
        &self,
        z: &DVector<Real>,
        grad: &DVector<Real>,
        system: Option<DMatrix<Real>>,
        effects: &EffectHessian,
        last_factor: &mut Option<Factor>,
    ) -> DVector<Real> {
        let (h, mean_mass_diag) = (self.h, self.mean_mass_diag);
        let reg = self.params.regularization * mean_mass_diag;
        let Some(a) = system else {
            // Fast mode with no contact active (full mode always has a system).
            return -self.fast.map_or_else(|| grad / mean_mass_diag, |f| f.cholesky.solve(grad));
        };
        let factor = match self.fast {
            // Kept matrix + PSD contact Hessians: positive definite at the ε the kept matrix
            // took, so factorised in place; should round-off say otherwise, built again and
            // regularised.
            Some(f) => Factor::in_place(a, f.reg).or_else(|| {
                factor_spd(self.system(z, effects)?, f.reg, mean_mass_diag).map(|(f, _)| f)
            }),
            // The exact Hessian first (quadratic convergence) when the system is positive
            // definite with it, also with ε raised to 100× (a shift of 1e-4 of the mass
            // diagonal: nearly dependent columns, as polynomial and learned ones can be, need
            // it, and it costs a factor where the projection costs a second assembly);
            // the per-point SPD projection only when neither factors.
            None => Factor::new(&a, reg).or_else(|| Factor::new(&a, 100.0 * reg)).or_else(|| {
                let (body, mut a) = (self.body, a);
                if let Some(c) = body.spd_projection(z).1 {
                    a.zip_apply(&c, |x, c| *x += h * h * c);
                    body.mask_matrix(&mut a, mean_mass_diag);
                }
                factor_spd(a, reg, mean_mass_diag).map(|(f, _)| f)
            }),
        };
        let d = match (&factor, self.fast) {
            (Some(f), _) => -f.solve(grad),
            (None, Some(f)) => -f.cholesky.solve(grad),
            (None, None) => -grad.clone() / mean_mass_diag, // a gradient step scaled by the mass
        };
        // Kept for the next iteration's convergence test.
        *last_factor = factor;
        d
    }

    /// Backtracking from the full step along `direction` until Φ falls by the Armijo
    /// fraction of the predicted decrease `slope`: the accepted iterate, its step fraction
    /// and Φ there, or `None` after `max_line_search` tries.
    fn line_search(
        &self,
        z: &DVector<Real>,
        direction: &DVector<Real>,
        slope: Real,
        phi0: Real,
    ) -> Option<(DVector<Real>, Real, Real)> {
        let params = self.params;
        let mut alpha = 1.0;
        for _ in 0..params.max_line_search {
            let trial = z + direction * alpha;
            let phi = self.objective(&trial, alpha == 1.0);
            if phi.is_finite() && phi <= phi0 + params.armijo * alpha * slope {
                return Some((trial, alpha, phi));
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
    let elastic = p.memo.energy(body, &z_new);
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
