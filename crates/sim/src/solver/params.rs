//! The solver's settings ([`SolverParams`], with [`NewtonMode`]) and their check.

use crate::Real;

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

impl SolverParams {
    /// Checks every field before a run, so a bad setting is named at load time instead of
    /// showing up as a stalled or looping solve: `dt`, `tolerance`, `regularization`,
    /// `max_step`, `max_speed` and `substep_residual` finite and > 0 (a zero
    /// regularisation would never grow when a factorisation fails), `armijo` and
    /// `backtrack` in (0, 1), `max_newton_iterations` and `max_line_search` at least 1.
    /// `mode` and `max_substep_depth` take any value.
    pub fn check(&self) -> Result<(), ParamsError> {
        let positive = [
            ("dt", self.dt),
            ("tolerance", self.tolerance),
            ("regularization", self.regularization),
            ("max_step", self.max_step),
            ("max_speed", self.max_speed),
            ("substep_residual", self.substep_residual),
        ];
        for (field, value) in positive {
            if !(value > 0.0 && value.is_finite()) {
                return Err(ParamsError::NotPositive { field, value });
            }
        }
        for (field, value) in [("armijo", self.armijo), ("backtrack", self.backtrack)] {
            if !(value > 0.0 && value < 1.0) {
                return Err(ParamsError::NotAFraction { field, value });
            }
        }
        let counts = [
            ("max_newton_iterations", self.max_newton_iterations),
            ("max_line_search", self.max_line_search),
        ];
        for (field, value) in counts {
            if value == 0 {
                return Err(ParamsError::Zero { field });
            }
        }
        Ok(())
    }
}

/// Why [`SolverParams::check`] refused a setting; each variant names the field and value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamsError {
    /// A step size, tolerance or limit is zero, negative, infinite or NaN.
    #[error("solver {field} = {value} must be a finite number > 0")]
    NotPositive {
        /// The [`SolverParams`] field.
        field: &'static str,
        /// Its value.
        value: Real,
    },
    /// A line-search factor lies outside the open interval (0, 1).
    #[error("solver {field} = {value} must lie strictly between 0 and 1")]
    NotAFraction {
        /// The [`SolverParams`] field.
        field: &'static str,
        /// Its value.
        value: Real,
    },
    /// An iteration count is 0, so the solver could never take a step.
    #[error("solver {field} = 0 must be at least 1")]
    Zero {
        /// The [`SolverParams`] field.
        field: &'static str,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_pass() {
        assert_eq!(SolverParams::default().check(), Ok(()));
    }

    #[test]
    fn each_bad_field_is_named_with_its_value() {
        let d = SolverParams::default();
        let cases = [
            (SolverParams { dt: 0.0, ..d }, "dt", "0"),
            (SolverParams { dt: Real::INFINITY, ..d }, "dt", "inf"),
            (SolverParams { tolerance: -1e-4, ..d }, "tolerance", "-0.0001"),
            (SolverParams { regularization: 0.0, ..d }, "regularization", "0"),
            (SolverParams { max_step: Real::NAN, ..d }, "max_step", "NaN"),
            (SolverParams { max_speed: 0.0, ..d }, "max_speed", "0"),
            (SolverParams { substep_residual: -1.0, ..d }, "substep_residual", "-1"),
            (SolverParams { armijo: 1.0, ..d }, "armijo", "1"),
            (SolverParams { backtrack: 0.0, ..d }, "backtrack", "0"),
            (SolverParams { max_newton_iterations: 0, ..d }, "max_newton_iterations", "0"),
            (SolverParams { max_line_search: 0, ..d }, "max_line_search", "0"),
        ];
        for (params, field, value) in cases {
            let message = params.check().expect_err(field).to_string();
            assert!(message.contains(&format!("{field} = {value} ")), "{message}");
        }
    }

    #[test]
    fn any_mode_and_substep_depth_pass() {
        let d = SolverParams::default();
        let fast = SolverParams { mode: NewtonMode::Fast { refresh_every: 0 }, ..d };
        assert_eq!(fast.check(), Ok(()));
        assert_eq!(SolverParams { max_substep_depth: 0, ..d }.check(), Ok(()));
    }
}
