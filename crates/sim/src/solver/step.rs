//! One time step of one body: the solve of `newton.rs`, redone as two half steps where it
//! fails (recursively), again where an effect asks for it, and rolled back to the last good
//! state where it still fails; the reports of every attempt merged into one.

use super::newton::solve_step;
use super::{Body, BodyReport, SolverParams, StepStatus};
use crate::effect::{EffectTerms, StepContext};
use crate::{ElasticMaterial, Real};

/// One step of `params.dt` ending at `time`, subdivided where Newton fails.
pub(super) fn step_body<M: ElasticMaterial>(
    body: &mut Body<M>,
    params: &SolverParams,
    time: Real,
) -> BodyReport {
    let (z0, v0) = (body.z.clone(), body.zdot.clone());
    let mut report = solve_substepped(body, params, time, params.dt, 0);
    // Effects that adapt themselves to the result (contact stiffening) may ask for the
    // step again, a few times at most.
    for _ in 0..MAX_RETRIES {
        let ctx =
            StepContext { space: &body.space, z_start: &z0, zdot_start: &v0, dt: params.dt, time };
        let z_end = body.z.clone();
        let mut again = false;
        for e in body.effects.iter_mut() {
            again |= e.after_solve(&ctx, &z_end);
        }
        if !again {
            break;
        }
        body.z = z0.clone();
        body.zdot = v0.clone();
        let retry = solve_substepped(body, params, time, params.dt, 0);
        report = merge(report, retry, None);
    }
    let why = if report.status == StepStatus::MaxIterations && report.residual.is_infinite() {
        Some("Newton found no descent direction even with substeps".to_string())
    } else {
        report.energy_violation.clone()
    };
    if let Some(why) = why {
        // Keep the last good state and say why.
        body.z = z0.clone();
        body.zdot = v0.clone();
        report.status = StepStatus::RolledBack(why);
    }
    report.kinetic = body.kinetic();
    if report.substeps > 1 || matches!(report.status, StepStatus::RolledBack(_)) {
        report.elastic = body.elastic(&body.z, false, false).0;
        // Report every energy at the scene's dt (penalty stiffnesses scale with 1/dt²), so
        // frames stay comparable whatever substeps a step took.
        let ctx =
            StepContext { space: &body.space, z_start: &z0, zdot_start: &v0, dt: params.dt, time };
        for (e, effect) in report.effects.iter_mut().zip(&body.effects) {
            e.energy = effect.evaluate(&ctx, &body.z, &mut EffectTerms::none());
            e.potential = effect.potential(&ctx, &body.z);
        }
    }
    body.steps += 1;
    report
}

/// Solves of one step that effects may ask for after the first (see `Effect::after_solve`).
const MAX_RETRIES: usize = 4;

fn failed(r: &BodyReport, params: &SolverParams) -> bool {
    matches!(r.status, StepStatus::RolledBack(_))
        || (r.status == StepStatus::MaxIterations && r.residual > params.substep_residual)
        || r.energy_violation.is_some()
}

/// Solves a step of `h` ending at `time`; on failure restores the start and solves two
/// halves instead, down to `max_substep_depth` halvings. Reports are merged.
fn solve_substepped<M: ElasticMaterial>(
    body: &mut Body<M>,
    params: &SolverParams,
    time: Real,
    h: Real,
    depth: usize,
) -> BodyReport {
    let (z0, v0) = (body.z.clone(), body.zdot.clone());
    let first = solve_step(body, params, time, h);
    if !failed(&first, params) || depth >= params.max_substep_depth {
        return first;
    }
    body.z = z0;
    body.zdot = v0;
    let a = solve_substepped(body, params, time - 0.5 * h, 0.5 * h, depth + 1);
    if matches!(a.status, StepStatus::RolledBack(_)) {
        return merge(first, a, None);
    }
    let b = solve_substepped(body, params, time, 0.5 * h, depth + 1);
    merge(first, a, Some(b))
}

/// The report of a subdivided step: costs of every attempt, state and status of the last.
fn merge(failed: BodyReport, a: BodyReport, b: Option<BodyReport>) -> BodyReport {
    let parts: Vec<&BodyReport> = [Some(&a), b.as_ref()].into_iter().flatten().collect();
    let last = parts[parts.len() - 1];
    let status = if parts.iter().any(|p| matches!(p.status, StepStatus::RolledBack(_))) {
        parts
            .iter()
            .find(|p| matches!(p.status, StepStatus::RolledBack(_)))
            .map(|p| p.status.clone())
            .unwrap_or(StepStatus::MaxIterations)
    } else if parts.iter().all(|p| p.status == StepStatus::Converged) {
        StepStatus::Converged
    } else {
        StepStatus::MaxIterations
    };
    BodyReport {
        iterations: failed.iterations + parts.iter().map(|p| p.iterations).sum::<usize>(),
        residual: parts.iter().map(|p| p.residual).fold(0.0, Real::max),
        status,
        kinetic: last.kinetic,
        elastic: last.elastic,
        effects: last.effects.clone(),
        contact_queries: failed.contact_queries
            + parts.iter().map(|p| p.contact_queries).sum::<usize>(),
        substeps: parts.iter().map(|p| p.substeps).sum(),
        energy_start: failed.energy_start,
        energy_violation: parts.iter().find_map(|p| p.energy_violation.clone()),
        assemble_ms: failed.assemble_ms + parts.iter().map(|p| p.assemble_ms).sum::<Real>(),
        solve_ms: failed.solve_ms + parts.iter().map(|p| p.solve_ms).sum::<Real>(),
        line_search_ms: failed.line_search_ms
            + parts.iter().map(|p| p.line_search_ms).sum::<Real>(),
    }
}
