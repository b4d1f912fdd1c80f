//! Implicit Euler in the subspace by Newton's method (PAPER.md §6):
//! Φ(z) = ½ (z − z̃)ᵀ M (z − z̃) + h² (Σ_p v_p ψ(F_p(z)) + Σ effects), z̃ = z_n + h ż_n,
//! with per-point Hessians projected to SPD, Cholesky, and a backtracking Armijo line search.
//! Newton starts from z_n, a state the contacts accepted, not from the inertial predictor z̃,
//! which at large steps throws contact points deep into the floor or an obstacle.
//! `Fast` mode reuses the elastic Hessian of the last refresh (at rest by default), so an
//! iteration costs a gradient, a solve and the line search. A step that ends non-finite or
//! implausibly fast is rolled back and reported, never a panic. Sums over cubature points
//! use a fixed partition, so a run is bit-identical whatever the thread count.

use std::time::Instant;

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use crate::effect::{BodyContact, ContactCloud, EffectTerms, StepContext, contact_spacing};
use crate::{ContactLaw, Effect, NeoHookean, Real, Subspace, project_spd};

/// How Newton builds its Hessian.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NewtonMode {
    /// Assemble the SPD-projected elastic Hessian at every iteration.
    Full,
    /// Reuse the elastic Hessian assembled at rest and refreshed every `refresh_every`
    /// steps (0 = never); effects still add their current Hessians.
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
            tolerance: 1e-5,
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

/// One simulated object: its subspace, material, state (z, ż) and its own effects.
#[derive(Debug)]
pub struct Body {
    /// Name used in reports.
    pub name: String,
    /// Precomputed kinematics.
    pub space: Subspace,
    /// Elastic model.
    pub material: NeoHookean,
    /// Per-cubature-point models where the material varies by region (else `material`).
    pub point_materials: Option<Vec<NeoHookean>>,
    /// Reduced coordinates z (layout: crate docs).
    pub z: DVector<Real>,
    /// Reduced velocity ż.
    pub zdot: DVector<Real>,
    /// The scene's effects acting on this body (each with its own lagged state).
    pub effects: Vec<Box<dyn Effect>>,
    /// Object–object contact, when the scene lists it.
    pub contact: Option<BodyContact>,
    /// Fast mode's factorised system matrix and when / for which step it was built.
    fast_factor: Option<FastFactor>,
    /// Steps taken.
    steps: usize,
}

/// Fast mode's system matrix M + h² (K + H_const) + εI, factorised once: K the elastic
/// Hessian at rest (or at the last refresh), H_const the Hessians of the effects whose
/// Hessian never changes (pins, damping; forces and gravity have none). Contacts are left
/// to the line search, so an iteration costs a gradient and a back-substitution.
#[derive(Debug, Clone)]
struct FastFactor {
    step: usize,
    h: Real,
    cholesky: nalgebra::linalg::Cholesky<Real, nalgebra::Dyn>,
}

/// Cubature points per partition of the elastic sums (fixed, for determinism).
const PARTITION: usize = 64;

impl Body {
    /// A body at rest in its rest shape, with no effects.
    pub fn new(name: impl Into<String>, space: Subspace, material: NeoHookean) -> Body {
        let d = space.dim();
        Body {
            name: name.into(),
            space,
            material,
            point_materials: None,
            z: DVector::zeros(d),
            zdot: DVector::zeros(d),
            effects: Vec::new(),
            contact: None,
            fast_factor: None,
            steps: 0,
        }
    }

    /// Adds an effect acting on this body.
    pub fn with_effect(mut self, e: Box<dyn Effect>) -> Body {
        self.effects.push(e);
        self
    }

    /// Turns on object–object contact for this body; `radius_scale` × its contact-point
    /// spacing is each point's contact radius.
    pub fn enable_contact(&mut self, law: ContactLaw, radius_scale: Real) {
        let spacing = contact_spacing(&self.space);
        self.contact = Some(BodyContact::new(law, spacing, radius_scale));
    }

    /// Gives the body a rigid velocity: `linear` (m/s) at `centre` (m) and `angular`
    /// (rad/s), through the rigid (last, constant) column.
    pub fn set_velocity(&mut self, linear: [Real; 3], angular: [Real; 3], centre: [Real; 3]) {
        let s = &self.space;
        let rigid = s.columns - 1;
        let w = s.q[4 * rigid + 3]; // the rigid column's constant value
        let (v, om, c) = (
            nalgebra::Vector3::from(linear),
            nalgebra::Vector3::from(angular),
            nalgebra::Vector3::from(centre),
        );
        // ẋ = v + ω × (X − c) = [ω]× X + (v − ω × c).
        let skew = om.cross_matrix();
        let offset = v - om.cross(&c);
        for r in 0..3 {
            for col in 0..3 {
                self.zdot[r * s.block() + 4 * rigid + col] = skew[(r, col)] / w;
            }
            self.zdot[r * s.block() + 4 * rigid + 3] = offset[r] / w;
        }
    }

    /// Gives the body a uniform velocity (m/s).
    pub fn set_linear_velocity(&mut self, v: [Real; 3]) {
        self.set_velocity(v, [0.0; 3], [0.0; 3]);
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
        let np = s.rest.len();
        let parts: Vec<(Real, Vec<Real>, Vec<Real>)> = (0..np.div_ceil(PARTITION))
            .into_par_iter()
            .map(|part| {
                let mut e = 0.0;
                let mut g = if gradient { vec![0.0; dim] } else { Vec::new() };
                let mut h = if hessian { vec![0.0; dim * dim] } else { Vec::new() };
                for p in part * PARTITION..((part + 1) * PARTITION).min(np) {
                    self.add_point(
                        p,
                        z,
                        &mut e,
                        gradient.then_some(&mut g),
                        hessian.then_some(&mut h),
                    );
                }
                (e, g, h)
            })
            .collect();
        // Sum the partitions in order: the same bits whatever the thread count.
        let mut e = 0.0;
        let mut g = if gradient { vec![0.0; dim] } else { Vec::new() };
        let mut h = if hessian { vec![0.0; dim * dim] } else { Vec::new() };
        for (pe, pg, ph) in parts {
            e += pe;
            g.iter_mut().zip(&pg).for_each(|(a, b)| *a += b);
            h.iter_mut().zip(&ph).for_each(|(a, b)| *a += b);
        }
        let g = gradient.then(|| DVector::from_vec(g));
        let h = hessian.then(|| {
            // Only blocks r ≤ t were filled (row-major); mirror them.
            let mut m = DMatrix::from_row_slice(dim, dim, &h);
            for r in 0..3 {
                for t in 0..r {
                    let upper = m.view((t * n4, r * n4), (n4, n4)).transpose();
                    m.view_mut((r * n4, t * n4), (n4, n4)).copy_from(&upper);
                }
            }
            m
        });
        (e, g, h)
    }

    /// One cubature point's energy, gradient and upper-block Hessian, accumulated.
    fn add_point(
        &self,
        p: usize,
        z: &DVector<Real>,
        e: &mut Real,
        g: Option<&mut Vec<Real>>,
        h: Option<&mut Vec<Real>>,
    ) {
        let s = &self.space;
        let (n4, dim) = (s.block(), s.dim());
        let f = s.deformation_gradient(p, z);
        let v = s.volumes[p];
        let material = self.point_materials.as_ref().map_or(&self.material, |m| &m[p]);
        *e += v * material.energy(&f);
        let ap = &s.a[p * n4 * 3..(p + 1) * n4 * 3];
        if let Some(g) = g {
            let pk = material.stress(&f);
            for r in 0..3 {
                for a in 0..n4 {
                    let row = &ap[a * 3..a * 3 + 3];
                    g[r * n4 + a] +=
                        v * (pk[r][0] * row[0] + pk[r][1] * row[1] + pk[r][2] * row[2]);
                }
            }
        }
        if let Some(h) = h {
            let hp = project_spd(&material.hessian(&f));
            let mut ga = vec![0.0; n4 * 3];
            for r in 0..3 {
                for t in r..3 {
                    // G = A · H_rt (4K × 3), then block_rt += v · G Aᵀ.
                    for a in 0..n4 {
                        for u in 0..3 {
                            ga[a * 3 + u] = (0..3)
                                .map(|s_| ap[a * 3 + s_] * hp[3 * r + s_][3 * t + u])
                                .sum::<Real>()
                                * v;
                        }
                    }
                    for a in 0..n4 {
                        let row = (r * n4 + a) * dim + t * n4;
                        let gr = &ga[a * 3..a * 3 + 3];
                        for b in 0..n4 {
                            let ab = &ap[b * 3..b * 3 + 3];
                            h[row + b] += gr[0] * ab[0] + gr[1] * ab[1] + gr[2] * ab[2];
                        }
                    }
                }
            }
        }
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

    /// World positions of the contact points at the current state.
    pub fn contact_positions(&self) -> Vec<nalgebra::Vector3<Real>> {
        let s = &self.space;
        let n4 = s.block();
        (0..s.contact_rest.len())
            .map(|c| {
                nalgebra::Vector3::from(s.map_point(
                    &s.contact_rest[c],
                    &s.contact_q[c * n4..(c + 1) * n4],
                    &self.z,
                ))
            })
            .collect()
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

/// One effect's energy after a step.
#[derive(Debug, Clone, PartialEq)]
pub struct EffectEnergy {
    /// The effect's name.
    pub name: &'static str,
    /// Its energy (or per-step pseudo-potential, e.g. friction and damping), J.
    pub energy: Real,
    /// Its potential part (counted in the total energy), J.
    pub potential: Real,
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
    /// Each effect's energy after the step, in the body's effect order (contact last).
    pub effects: Vec<EffectEnergy>,
    /// Contact proximity queries made during the step (0 without obstacles or contact).
    pub contact_queries: usize,
    /// Solves the step took: 1, or more when Newton failed and the step was subdivided.
    pub substeps: usize,
    /// Total energy at the start of the step, J (the same terms as `total_energy`).
    pub energy_start: Real,
    /// Set when a solve created energy although nothing in the scene supplies it (the
    /// total must not grow then: implicit Euler only dissipates); says by how much.
    pub energy_violation: Option<String>,
    /// Time assembling gradients and Hessians, ms.
    pub assemble_ms: Real,
    /// Time in Cholesky solves, ms.
    pub solve_ms: Real,
    /// Time in line searches, ms.
    pub line_search_ms: Real,
}

impl BodyReport {
    /// Kinetic + elastic + potential effects, J.
    pub fn total_energy(&self) -> Real {
        self.kinetic + self.elastic + self.effects.iter().map(|e| e.potential).sum::<Real>()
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
            let s = &b.space;
            let n4 = s.block();
            for (k, x) in b.contact_positions().into_iter().enumerate() {
                let q = &s.contact_q[k * n4..(k + 1) * n4];
                let v = nalgebra::Vector3::from(s.map_point(&[0.0; 3], q, &b.zdot));
                cloud.positions.push(x);
                cloud.shifts.push(v * self.params.dt);
                cloud.radii.push(c.radius);
            }
        }
        cloud
    }
}

/// Φ at z (energy only), for the line search.
fn objective(
    body: &Body,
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

/// −A⁻¹ g by Cholesky, raising the Tikhonov term ×100 until A + εI factors (a gradient step
/// scaled by the mass if it never does).
fn solve_spd(a: DMatrix<Real>, g: &DVector<Real>, reg: Real, mean_mass: Real) -> DVector<Real> {
    match factor_spd(a, reg, mean_mass) {
        Some(ch) => -ch.solve(g),
        None => -g.clone() / mean_mass,
    }
}

fn factor_spd(
    a: DMatrix<Real>,
    mut reg: Real,
    mean_mass: Real,
) -> Option<nalgebra::linalg::Cholesky<Real, nalgebra::Dyn>> {
    loop {
        let mut m = a.clone();
        for i in 0..m.nrows() {
            m[(i, i)] += reg;
        }
        if let Some(ch) = m.cholesky() {
            return Some(ch);
        }
        reg *= 100.0;
        if !(reg < 1e12 * mean_mass.max(1e-300)) {
            return None;
        }
    }
}

/// Builds fast mode's factor for step size `h` (see [`FastFactor`]).
fn fast_factor(
    body: &Body,
    params: &SolverParams,
    z0: &DVector<Real>,
    v0: &DVector<Real>,
    time: Real,
    h: Real,
) -> FastFactor {
    let s = &body.space;
    let n4 = s.block();
    let z_ref = if body.fast_factor.is_none() { DVector::zeros(z0.len()) } else { z0.clone() };
    let mut a = body.elastic(&z_ref, false, true).2.unwrap_or_default();
    let ctx = StepContext { space: s, z_start: z0, zdot_start: v0, dt: h, time };
    {
        let mut terms = EffectTerms { gradient: None, hessian: Some(&mut a) };
        for e in body.effects.iter().filter(|e| e.constant_hessian()) {
            e.evaluate(&ctx, z0, &mut terms);
        }
    }
    a *= h * h;
    for r in 0..3 {
        let mut block = a.view_mut((r * n4, r * n4), (n4, n4));
        block += &s.mass_block;
    }
    let mean_mass = s.mass_block.diagonal().mean();
    let reg = params.regularization * mean_mass;
    let cholesky = factor_spd(a, reg, mean_mass).unwrap_or_else(|| {
        // M alone is SPD for any bake that passed `check`; fall back to it.
        let mut m = DMatrix::identity(s.dim(), s.dim()) * mean_mass;
        for r in 0..3 {
            m.view_mut((r * n4, r * n4), (n4, n4)).copy_from(&s.mass_block);
        }
        factor_spd(m, reg, mean_mass)
            .unwrap_or_else(|| DMatrix::identity(s.dim(), s.dim()).cholesky().expect("I is SPD"))
    });
    FastFactor { step: body.steps, h, cholesky }
}

/// One step of `params.dt` ending at `time`, subdivided where Newton fails.
fn step_body(body: &mut Body, params: &SolverParams, time: Real) -> BodyReport {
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

/// Total energy may grow by this fraction per step before the step counts as failed
/// (round-off and the Newton tolerance; implicit Euler itself only dissipates).
const ENERGY_SLACK: Real = 1e-2;

fn failed(r: &BodyReport, params: &SolverParams) -> bool {
    matches!(r.status, StepStatus::RolledBack(_))
        || (r.status == StepStatus::MaxIterations && r.residual > params.substep_residual)
        || r.energy_violation.is_some()
}

/// Solves a step of `h` ending at `time`; on failure restores the start and solves two
/// halves instead, down to `max_substep_depth` halvings. Reports are merged.
fn solve_substepped(
    body: &mut Body,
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

/// One implicit Euler solve of step `h` ending at `time`.
fn solve_step(body: &mut Body, params: &SolverParams, time: Real, h: Real) -> BodyReport {
    let (z0, v0) = (body.z.clone(), body.zdot.clone());
    {
        let ctx = StepContext { space: &body.space, z_start: &z0, zdot_start: &v0, dt: h, time };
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
            Some(f) => (refresh_every > 0 && body.steps >= f.step + refresh_every) || f.h != h,
        };
        if stale {
            body.fast_factor = Some(fast_factor(body, params, &z0, &v0, time, h));
        }
    }
    let body_ref: &Body = body;
    let s = &body_ref.space;
    let ctx = StepContext { space: s, z_start: &z0, zdot_start: &v0, dt: h, time };
    let energy_may_grow = body_ref.effects.iter().any(|e| e.supplies_energy())
        || body_ref.contact.as_ref().is_some_and(|c| c.supplies_energy());
    let energy_start = 0.5 * s.mass_inner(&v0, &v0)
        + body_ref.elastic(&z0, false, false).0
        + body_ref.effects.iter().map(|e| e.potential(&ctx, &z0)).sum::<Real>()
        + body_ref.contact.as_ref().map_or(0.0, |c| c.potential(&ctx, &z0));
    let n4 = s.block();
    let z_tilde = &z0 + &v0 * h;
    let mut z = z0.clone();
    let mean_mass_diag = s.mass_block.diagonal().mean();
    let (mut assemble_ms, mut solve_ms, mut line_search_ms) = (0.0, 0.0, 0.0);
    let mut status = StepStatus::MaxIterations;
    let (mut iterations, mut residual) = (0, Real::INFINITY);
    let ms = |t: Instant| t.elapsed().as_secs_f64() * 1e3;
    let fast = body_ref.fast_factor.as_ref().filter(|_| params.mode != NewtonMode::Full);
    // ‖∇Φ‖ at the first iterate: a line search that stalls after the gradient fell by 10⁵
    // has converged (round-off), not failed.
    let mut first_gradient: Option<Real> = None;
    for _ in 0..params.max_newton_iterations {
        iterations += 1;
        let t = Instant::now();
        let (_, g_el, h_el) = body_ref.elastic(&z, true, fast.is_none());
        let mut grad = g_el.unwrap_or_default() * (h * h);
        let mut eg = DVector::zeros(s.dim());
        let mut eh = DMatrix::zeros(
            if fast.is_some() { 0 } else { s.dim() },
            if fast.is_some() { 0 } else { s.dim() },
        );
        {
            let mut terms = EffectTerms {
                gradient: Some(&mut eg),
                hessian: if fast.is_some() { None } else { Some(&mut eh) },
            };
            for e in &body_ref.effects {
                e.evaluate(&ctx, &z, &mut terms);
            }
            if let Some(c) = &body_ref.contact {
                c.evaluate(&ctx, &z, &mut terms);
            }
        }
        grad += eg * (h * h) + s.mass_apply(&(&z - &z_tilde));
        assemble_ms += ms(t);
        let t = Instant::now();
        let direction = match fast {
            Some(f) => -f.cholesky.solve(&grad),
            None => {
                let mut hess = h_el.unwrap_or_default() * (h * h) + eh * (h * h);
                for r in 0..3 {
                    let mut block = hess.view_mut((r * n4, r * n4), (n4, n4));
                    block += &s.mass_block;
                }
                solve_spd(hess, &grad, params.regularization * mean_mass_diag, mean_mass_diag)
            }
        };
        solve_ms += ms(t);
        let length = (s.mass_inner(&direction, &direction) / s.total_mass).sqrt() / s.size;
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
        let t = Instant::now();
        first_gradient.get_or_insert(grad.norm());
        let phi0 = objective(body_ref, &ctx, &z, &z_tilde);
        let mut alpha = 1.0;
        let mut accepted = false;
        for _ in 0..params.max_line_search {
            let trial = &z + &direction * alpha;
            let phi = objective(body_ref, &ctx, &trial, &z_tilde);
            if phi.is_finite() && phi <= phi0 + params.armijo * alpha * slope {
                z = trial;
                accepted = true;
                break;
            }
            alpha *= params.backtrack;
        }
        line_search_ms += ms(t);
        let full = (s.mass_inner(&direction, &direction) / s.total_mass).sqrt() / s.size;
        if !accepted {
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
        }
        residual = full * alpha;
        if residual < params.tolerance {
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
    let (z_new, zdot_new) = if matches!(status, StepStatus::RolledBack(_)) {
        (z0.clone(), v0.clone())
    } else {
        (z, zdot)
    };
    let mut effects: Vec<EffectEnergy> = body_ref
        .effects
        .iter()
        .map(|e| EffectEnergy {
            name: e.name(),
            energy: e.evaluate(&ctx, &z_new, &mut EffectTerms::none()),
            potential: e.potential(&ctx, &z_new),
        })
        .collect();
    if let Some(c) = &body_ref.contact {
        effects.push(EffectEnergy {
            name: c.name(),
            energy: c.evaluate(&ctx, &z_new, &mut EffectTerms::none()),
            potential: c.potential(&ctx, &z_new),
        });
    }
    let contact_queries = body_ref.effects.iter().map(|e| e.take_queries()).sum::<usize>()
        + body_ref.contact.as_ref().map_or(0, |c| c.take_queries());
    let elastic = body_ref.elastic(&z_new, false, false).0;
    let energy_end = 0.5 * s.mass_inner(&zdot_new, &zdot_new)
        + elastic
        + effects.iter().map(|e| e.potential).sum::<Real>();
    let energy_violation = (!energy_may_grow
        && energy_end > energy_start + ENERGY_SLACK * energy_start.abs().max(1e-12))
    .then(|| {
        format!(
            "the total energy grew from {energy_start:.4e} J to {energy_end:.4e} J in one step \
             with nothing in the scene to supply it"
        )
    });
    body.z = z_new;
    body.zdot = zdot_new;
    BodyReport {
        iterations,
        residual,
        status,
        kinetic: body.kinetic(),
        elastic,
        effects,
        contact_queries,
        substeps: 1,
        energy_start,
        energy_violation,
        assemble_ms,
        solve_ms,
        line_search_ms,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::subspace::tests::toy_bake;
    use crate::{
        Floor, Force, ForceKind, Gravity, Material, Motion, Obstacle, ObstacleShape, Obstacles,
        Pin, PinRegion, RayleighDamping,
    };
    use rand::{Rng, SeedableRng};

    fn body() -> Body {
        let mat = Material { youngs_modulus: 1e5, poisson_ratio: 0.4, density: 1000.0 };
        Body::new("toy", Subspace::new(&toy_bake(), mat.density), mat.stable_neohookean())
    }

    fn gravity() -> Box<dyn Effect> {
        Box::new(Gravity { acceleration: [0.0, -9.81, 0.0] })
    }

    #[test]
    fn elastic_gradient_and_hessian_match_finite_differences() {
        let b = body();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        // A 3 % uniform stretch (through the rigid column) plus a small random z: there the
        // stable Neo-Hookean per-point Hessians are positive definite, so the SPD projection
        // leaves them unchanged (at rest they are only semi-definite).
        let mut z = DVector::from_fn(b.space.dim(), |_, _| rng.random_range(-1e-3..1e-3));
        let (n4, rigid) = (b.space.block(), b.space.columns - 1);
        let w = b.space.q[4 * rigid + 3];
        for r in 0..3 {
            z[r * n4 + 4 * rigid + r] += 0.03 / w;
        }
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
        let mut sim = Simulation::new(
            vec![body().with_effect(gravity())],
            SolverParams { dt: 0.01, ..Default::default() },
        );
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

    fn floor_scene(mode: NewtonMode, friction: Real) -> (Simulation, Real) {
        let mut b = body();
        b.set_velocity([1.0, -2.0, 0.0], [0.0, 0.0, 3.0], [0.0; 3]);
        let floor_h = b.surface_min(1) - 0.05;
        let law = ContactLaw { friction, ..ContactLaw::default() };
        let b = b.with_effect(gravity()).with_effect(Box::new(Floor::new(floor_h, 1, law)));
        let params =
            SolverParams { mode, dt: 1.0 / 30.0, max_newton_iterations: 20, ..Default::default() };
        (Simulation::new(vec![b], params), floor_h)
    }

    #[test]
    fn resting_on_the_floor_stays_above_it_in_both_modes() {
        for mode in [NewtonMode::Full, NewtonMode::Fast { refresh_every: 0 }] {
            let (mut sim, floor_h) = floor_scene(mode, 0.5);
            let size = sim.bodies[0].space.size;
            for _ in 0..90 {
                let r = sim.step();
                assert!(
                    !matches!(r.bodies[0].status, StepStatus::RolledBack(_)),
                    "{mode:?}: {:?}",
                    r.bodies[0].status
                );
                assert_eq!(r.bodies[0].contact_queries, 0, "a floor is not a contact query");
                let low = sim.bodies[0].surface_min(1);
                assert!(
                    low > floor_h - 0.01 * size,
                    "{mode:?}: surface min {low} below floor {floor_h}"
                );
            }
            let b = &sim.bodies[0];
            assert!(b.kinetic() < 1e-2 * b.space.total_mass, "{mode:?}: still moving");
        }
    }

    #[test]
    fn friction_stops_sliding_and_frictionless_keeps_it() {
        let slide = |friction: Real| {
            let (mut sim, _) = floor_scene(NewtonMode::Full, friction);
            sim.bodies[0].set_linear_velocity([2.0, 0.0, 0.0]);
            for _ in 0..30 {
                sim.step();
            }
            sim.bodies[0].space.momentum(&sim.bodies[0].zdot).x / sim.bodies[0].space.total_mass
        };
        let (free, rough) = (slide(0.0), slide(0.8));
        assert!(free > 1.5, "frictionless slide slowed to {free} m/s");
        assert!(rough < 0.5 * free, "friction 0.8 left {rough} m/s vs {free}");
    }

    #[test]
    fn zero_gravity_conserves_linear_momentum() {
        let mut b = body();
        b.set_velocity([0.3, -0.2, 0.5], [1.0, 2.0, -0.5], [0.05, 0.0, 0.0]);
        // Start deformed so elastic forces act.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        b.z = DVector::from_fn(b.space.dim(), |_, _| rng.random_range(-0.05..0.05));
        let mut sim = Simulation::new(
            vec![b],
            SolverParams { tolerance: 1e-10, max_newton_iterations: 30, ..Default::default() },
        );
        let p0 = sim.bodies[0].space.momentum(&sim.bodies[0].zdot);
        for _ in 0..60 {
            sim.step();
        }
        let p1 = sim.bodies[0].space.momentum(&sim.bodies[0].zdot);
        assert!((p1 - p0).norm() < 1e-6 * p0.norm(), "momentum {p0} → {p1}");
    }

    #[test]
    fn a_pinned_region_stays_pinned_and_a_keyframed_pin_moves_it() {
        for motion in
            [Motion::Static, Motion::Velocity { linear: [0.0, 0.2, 0.0], angular: [0.0, 0.0, 0.5] }]
        {
            let b = body();
            let region = PinRegion::Box([-1.0; 3], [-0.15, 1.0, 1.0]);
            let pin = Pin::new("left", &b.space, &region, motion.clone(), 1e4).unwrap();
            let mut sim = Simulation::new(
                vec![b.with_effect(gravity()).with_effect(Box::new(pin.clone()))],
                SolverParams { dt: 1.0 / 30.0, ..Default::default() },
            );
            for _ in 0..60 {
                sim.step();
            }
            let b = &sim.bodies[0];
            let err = pin.max_error(&b.space, &b.z, sim.time);
            assert!(err < 1e-3 * b.space.size, "{motion:?}: pinned points drifted {err} m");
            // The free end sags under gravity (or the whole body moved up with the pin).
            assert!(b.elastic(&b.z, false, false).0 > 0.0);
        }
    }

    #[test]
    fn nothing_passes_through_a_kinematic_obstacle() {
        let mut b = body();
        b.set_linear_velocity([0.0, -3.0, 0.0]);
        let top = b.surface_min(1);
        let law = ContactLaw { friction: 0.3, ..ContactLaw::default() };
        let slab = Obstacle::new(
            "slab",
            &ObstacleShape::Box([1.0, 0.05, 1.0]),
            [0.0, top - 0.1, 0.0],
            [0.0, 0.0, 0.1],
            Motion::Velocity { linear: [0.0, 0.2, 0.0], angular: [0.0; 3] },
            law,
        )
        .unwrap();
        let mut sim = Simulation::new(
            vec![
                b.with_effect(gravity()).with_effect(Box::new(Obstacles::new(vec![slab.clone()]))),
            ],
            SolverParams { dt: 1.0 / 30.0, max_newton_iterations: 20, ..Default::default() },
        );
        let mut queries = 0;
        for _ in 0..60 {
            let r = sim.step();
            queries += r.bodies[0].contact_queries;
            let b = &sim.bodies[0];
            let pose = slab.pose(sim.time);
            let worst = b
                .contact_positions()
                .iter()
                .filter_map(|x| slab.signed_distance(&pose, x))
                .map(|(d, _)| d)
                .fold(Real::INFINITY, Real::min);
            assert!(worst > -0.01 * b.space.size, "penetrates the slab by {}", -worst);
        }
        assert!(queries > 0);
    }

    #[test]
    fn two_bodies_collide_and_separate() {
        let mut a = body();
        let mut b = body();
        // Shift b by 0.6 m along x: translate through the rigid column.
        let w = b.space.q[4 * (b.space.columns - 1) + 3];
        b.z[4 * (b.space.columns - 1) + 3] = 0.6 / w;
        a.set_linear_velocity([1.5, 0.0, 0.0]);
        b.set_linear_velocity([-1.5, 0.0, 0.0]);
        let law = ContactLaw::default();
        a.enable_contact(law, 0.6);
        b.enable_contact(law, 0.6);
        let mut sim = Simulation::new(
            vec![a, b],
            SolverParams { dt: 1.0 / 60.0, max_newton_iterations: 20, ..Default::default() },
        );
        let mut queries = 0;
        for _ in 0..40 {
            let r = sim.step();
            queries += r.bodies.iter().map(|b| b.contact_queries).sum::<usize>();
        }
        let va =
            sim.bodies[0].space.momentum(&sim.bodies[0].zdot).x / sim.bodies[0].space.total_mass;
        let vb =
            sim.bodies[1].space.momentum(&sim.bodies[1].zdot).x / sim.bodies[1].space.total_mass;
        assert!(queries > 0);
        assert!(va < 0.0 && vb > 0.0, "they bounced: va {va}, vb {vb}");
    }

    #[test]
    fn damping_removes_energy_and_forces_push() {
        let mut b = body();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
        b.z = DVector::from_fn(b.space.dim(), |_, _| rng.random_range(-0.05..0.05));
        let k0 = b.elastic(&DVector::zeros(b.space.dim()), false, true).2.unwrap();
        let damping = RayleighDamping::new(&b.space, &k0, 2.0, 0.01);
        let push = Force::new(ForceKind::Constant([0.0, 0.0, 10.0]), &b.space);
        let mass = b.space.total_mass;
        let mut sim = Simulation::new(
            vec![b.with_effect(Box::new(damping)).with_effect(Box::new(push))],
            SolverParams::default(),
        );
        let e0 = sim.bodies[0].elastic(&sim.bodies[0].z, false, false).0;
        for _ in 0..60 {
            sim.step();
        }
        let b = &sim.bodies[0];
        assert!(b.elastic(&b.z, false, false).0 < 0.2 * e0, "vibration not damped");
        // F = 10 N for 1 s against mass damping α = 2/s: v → F/(αM)(1 − e^{−αt}).
        let vz = b.space.momentum(&b.zdot).z / mass;
        let expect = 10.0 / (2.0 * mass) * (1.0 - (-2.0f64).exp());
        assert!((vz - expect).abs() < 0.05 * expect, "vz {vz}, expected ≈ {expect}");
    }

    #[test]
    fn two_identical_runs_are_bit_identical() {
        let run = || {
            let (mut sim, _) = floor_scene(NewtonMode::Full, 0.5);
            for _ in 0..30 {
                sim.step();
            }
            sim.bodies[0].z.clone()
        };
        let (a, b) = (run(), run());
        assert!(a.iter().zip(b.iter()).all(|(x, y)| x.to_bits() == y.to_bits()));
    }
}

#[cfg(test)]
mod substep_tests {
    use super::*;
    use crate::subspace::tests::toy_bake;
    use crate::{Gravity, Material};

    #[test]
    fn forced_substeps_match_a_smaller_time_step() {
        let mat = Material { youngs_modulus: 1e5, poisson_ratio: 0.4, density: 1000.0 };
        let mk = || {
            Body::new("toy", Subspace::new(&toy_bake(), mat.density), mat.stable_neohookean())
                .with_effect(Box::new(Gravity { acceleration: [0.0, -9.81, 0.0] }))
        };
        // substep_residual < 0 forces every solve to split, down to dt/4.
        let forced = SolverParams {
            dt: 0.04,
            substep_residual: -1.0,
            max_substep_depth: 2,
            max_newton_iterations: 1,
            ..Default::default()
        };
        let mut a = Simulation::new(vec![mk()], forced);
        let mut b = Simulation::new(vec![mk()], SolverParams { dt: 0.01, ..Default::default() });
        for _ in 0..5 {
            let r = a.step();
            assert_eq!(r.bodies[0].substeps, 4, "{:?}", r.bodies[0]);
        }
        for _ in 0..20 {
            b.step();
        }
        let (ya, yb) = (a.bodies[0].surface_min(1), b.bodies[0].surface_min(1));
        assert!((ya - yb).abs() < 1e-6, "substepped {ya} vs dt/4 {yb}");
    }
}

#[cfg(test)]
mod fast_tests {
    use super::*;
    use crate::subspace::tests::toy_bake;
    use crate::{Gravity, Material, Motion, Pin, PinRegion};

    #[test]
    fn fast_newton_reaches_the_same_states_as_full_newton() {
        let mat = Material { youngs_modulus: 1e5, poisson_ratio: 0.4, density: 1000.0 };
        let run = |mode: NewtonMode| {
            let b =
                Body::new("toy", Subspace::new(&toy_bake(), mat.density), mat.stable_neohookean());
            let region = PinRegion::Box([-1.0; 3], [-0.15, 1.0, 1.0]);
            let pin = Pin::new("left", &b.space, &region, Motion::Static, 1e4).unwrap();
            let b = b
                .with_effect(Box::new(Gravity { acceleration: [0.0, -9.81, 0.0] }))
                .with_effect(Box::new(pin));
            let params = SolverParams {
                mode,
                tolerance: 1e-9,
                max_newton_iterations: 60,
                ..Default::default()
            };
            let mut sim = Simulation::new(vec![b], params);
            let mut its = 0;
            for _ in 0..20 {
                let r = sim.step();
                assert_eq!(r.bodies[0].substeps, 1, "{mode:?}: {:?}", r.bodies[0]);
                its += r.bodies[0].iterations;
            }
            let mut x = Vec::new();
            sim.bodies[0].space.surface_positions(&sim.bodies[0].z, &mut x);
            (x, its)
        };
        let (full, full_its) = run(NewtonMode::Full);
        let (fast, fast_its) = run(NewtonMode::Fast { refresh_every: 0 });
        let worst = full
            .iter()
            .zip(&fast)
            .map(|(a, b)| (0..3).map(|d| (a[d] - b[d]).abs()).fold(0.0, Real::max))
            .fold(0.0, Real::max);
        assert!(
            worst < 1e-6,
            "fast and full differ by {worst} m ({full_its} vs {fast_its} iterations)"
        );
        assert!(fast_its >= full_its, "fast mode trades iterations for cheaper ones");
    }
}
