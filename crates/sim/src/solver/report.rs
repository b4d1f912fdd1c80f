//! What a step reports, per body and in total.

use crate::Real;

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
