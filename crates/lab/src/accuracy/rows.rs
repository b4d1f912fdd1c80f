//! The study's rows: the `rows.json` schema, and the sink each scene's rows go to (with
//! their progress lines and the truth's convergence check).

use super::AccuracyConfig;
use serde::Serialize;

use super::runs::{FemStats, Run, error};

/// One measured row (the `rows.json` schema).
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct Row {
    /// Scene name.
    pub scene: String,
    /// "subspace" (learned columns, + polynomials), "polynomial" (polynomials only),
    /// "per-object", "fem" or "fem (truth)".
    pub method: String,
    /// Which knob this row varies ("baseline" for the reference setting, "basis" for the
    /// basis × pins grid, "static" for the clamped scenes' equilibrium).
    pub knob: String,
    /// The setting, as text.
    pub setting: String,
    /// The basis: the model's label, "polynomial" or "per-object" ("" for FEM rows).
    pub basis: String,
    /// Polynomial degree of the hybrid basis (0 = none; FEM rows 0).
    pub degree: usize,
    /// Spectral columns of the basis (`bake.spectral_columns`; FEM rows, and rows written
    /// before the key existed, 0).
    #[serde(default)]
    pub spectral: usize,
    /// How the pins entered: "clamp", "spring", or "" (no pins, or FEM).
    pub pins: String,
    /// Relative L2 surface-displacement error against the ground truth.
    pub error: f64,
    /// Median ms per step.
    pub ms_per_step: f64,
    /// Degrees of freedom (free ones: clamp handles excluded).
    pub dofs: usize,
    /// Steps the subspace solver rolled back (left at the last good state).
    pub rolled_back: usize,
    /// (E_end − E_0) / |E_0| of kinetic + elastic + gravitational (+ penalty) energy, with
    /// the potential measured from y = 0: negative is dissipation (implicit Euler damps).
    /// `None` (null) where the body starts with no energy (the twist) or for a static row.
    #[serde(default)]
    pub energy_drift: Option<f64>,
    /// FEM rows: the tet mesh and the Newton solves that missed their tolerance.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fem: Option<FemStats>,
    /// A coarse FEM row that could not be built at its resolution (say, a pin too thin for
    /// its cells): why. Its error and cost are then 0 and mean nothing.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failed: Option<String>,
    /// Truth rows: whether its two resolutions agree within `truth_tolerance`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub convergence: Option<Convergence>,
}

/// The truth's convergence check: the relative L2 change of the surface displacement
/// between its two resolutions, against the config's tolerance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct Convergence {
    /// ‖x_coarse − x_fine‖ / ‖x_fine − X‖ over the matched times.
    pub change: f64,
    /// `truth_tolerance`.
    pub tolerance: f64,
    /// change ≤ tolerance.
    pub converged: bool,
    /// Steps of the two FEM runs whose Newton solve ended above its tolerance.
    #[serde(default)]
    pub unconverged_steps: usize,
}

/// Where the rows of one scene go, against which truth.
pub(super) struct Sink<'a> {
    pub(super) rows: &'a mut Vec<Row>,
    pub(super) progress: &'a mut dyn FnMut(&str),
    pub(super) scene: &'a str,
}

impl Sink<'_> {
    /// A coarse FEM row whose mesh could not be built: reported, with the reason.
    pub(super) fn push_failed(&mut self, knob: &str, setting: String, why: &anyhow::Error) {
        let why = format!("{why:#}");
        (self.progress)(&format!(
            "{:<11} fem          {knob:<9} {setting:<44} not built: {why}",
            self.scene
        ));
        self.rows.push(Row {
            scene: self.scene.into(),
            method: "fem".into(),
            knob: knob.into(),
            setting,
            basis: String::new(),
            degree: 0,
            spectral: 0,
            pins: String::new(),
            error: 0.0,
            ms_per_step: 0.0,
            dofs: 0,
            rolled_back: 0,
            energy_drift: None,
            fem: None,
            failed: Some(why),
            convergence: None,
        });
    }

    /// Marks the truth row just pushed with its convergence check (`coarse` against `fine`,
    /// its two resolutions) and says how it went: a truth that did not converge is
    /// reported, in the progress and the report, not hidden.
    pub(super) fn check_convergence(&mut self, config: &AccuracyConfig, coarse: &Run, fine: &Run) {
        let change = error(coarse, fine);
        let tolerance = config.truth_tolerance;
        let missed = |r: &Run| r.fem.map_or(0, |f| f.unconverged);
        let steps = |r: &Run| r.fem.map_or(0, |f| f.steps);
        let c = Convergence {
            change,
            tolerance,
            converged: change <= tolerance,
            unconverged_steps: missed(coarse) + missed(fine),
        };
        if let Some(row) = self.rows.iter_mut().rev().find(|r| r.method == "fem (truth)") {
            row.convergence = Some(c);
        }
        let verdict = if c.converged { "converged" } else { "DID NOT CONVERGE" };
        let newton = if c.unconverged_steps == 0 {
            String::new()
        } else {
            format!(
                "; Newton ended above its tolerance in {} of {} steps",
                c.unconverged_steps,
                steps(coarse) + steps(fine)
            )
        };
        (self.progress)(&format!(
            "{}: FEM truth {verdict}: its two resolutions differ by {:.1} % (tolerance {:.0} %){newton}",
            self.scene,
            100.0 * change,
            100.0 * tolerance
        ));
    }

    #[allow(clippy::too_many_arguments)]
    pub(super) fn push(
        &mut self,
        truth: &Run,
        method: &str,
        knob: &str,
        setting: String,
        (basis, degree, spectral, pins): (&str, usize, usize, &str),
        run: &Run,
    ) {
        let row = Row {
            scene: self.scene.into(),
            method: method.into(),
            knob: knob.into(),
            setting,
            basis: basis.into(),
            degree,
            spectral,
            pins: pins.into(),
            error: error(run, truth),
            ms_per_step: run.ms_per_step,
            dofs: run.dofs,
            rolled_back: run.rolled_back,
            energy_drift: run.energy_drift,
            fem: run.fem,
            failed: None,
            convergence: None,
        };
        (self.progress)(&format!(
            "{:<11} {:<12} {:<9} {:<44} error {:>7.2} %  {:>9.2} ms/step  {} rolled back",
            row.scene,
            row.method,
            row.knob,
            row.setting,
            100.0 * row.error,
            row.ms_per_step,
            row.rolled_back
        ));
        self.rows.push(row);
    }
}
