//! `[solver]` as written, checked and turned into the simulator's
//! [`SolverParams`](physskin_sim::SolverParams).
//!
//! The checks here are the runtime's own; once `physskin_sim::SolverParams::check()` lands
//! (on the sim branch), [`SolverFile::check_steps`] should call it on the built params and
//! keep only the `solver.` key prefix and the mode check.

use physskin_sim::{NewtonMode, SolverParams};
use serde::Deserialize;

/// `[solver]` as written; see `physskin_sim::SolverParams` for the meaning of each value.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub(crate) struct SolverFile {
    dt: f64,
    newton_iterations: usize,
    tolerance: f64,
    regularization: f64,
    max_speed: f64,
    /// "full" (assemble the Hessian every iteration) or "fast" (reuse the rest Hessian).
    mode: String,
    /// Fast mode: steps between Hessian refreshes (0 = keep the rest Hessian).
    refresh_every: usize,
}

impl Default for SolverFile {
    fn default() -> Self {
        let d = SolverParams::default();
        SolverFile {
            dt: d.dt,
            newton_iterations: d.max_newton_iterations,
            tolerance: d.tolerance,
            regularization: d.regularization,
            max_speed: d.max_speed,
            mode: "full".into(),
            refresh_every: 0,
        }
    }
}

impl SolverFile {
    /// Checks the step settings (everything but `mode`).
    pub(crate) fn check_steps(&self) -> Result<(), String> {
        if !(self.dt > 0.0 && self.dt.is_finite()) {
            return Err(format!("solver.dt = {} must be a positive number of seconds", self.dt));
        }
        if self.newton_iterations == 0 {
            return Err("solver.newton_iterations = 0 must be at least 1".into());
        }
        for (k, v) in [
            ("solver.tolerance", self.tolerance),
            ("solver.regularization", self.regularization),
            ("solver.max_speed", self.max_speed),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(format!("{k} = {v} must be a positive number"));
            }
        }
        Ok(())
    }

    /// The simulator's settings; the values the file does not name are the defaults.
    /// Refuses an unknown `mode`.
    pub(crate) fn params(&self) -> Result<SolverParams, String> {
        let mode = match self.mode.as_str() {
            "fast" => NewtonMode::Fast { refresh_every: self.refresh_every },
            "full" => NewtonMode::Full,
            other => return Err(format!("solver.mode = {other:?} must be \"full\" or \"fast\"")),
        };
        let params = SolverParams {
            dt: self.dt,
            max_newton_iterations: self.newton_iterations,
            tolerance: self.tolerance,
            regularization: self.regularization,
            max_speed: self.max_speed,
            mode,
            ..SolverParams::default()
        };
        // The simulator's own check of every field: the file's checks above name the keys
        // a user writes; this one holds the rest (the defaults) to the same rules.
        params.check().map_err(|e| format!("[solver]: {e}"))?;
        Ok(params)
    }
}
