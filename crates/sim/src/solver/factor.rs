//! The Cholesky factors Newton solves with: [`Factor`] (one L Lᵀ of a system matrix) and
//! fast mode's kept system matrix with its factor ([`FastFactor`]). In their own file so
//! that `body.rs` (which keeps a `FastFactor`) and `newton.rs` (which builds both) need not
//! import each other.

use nalgebra::{DMatrix, DVector};

use crate::Real;

/// A Cholesky factor L Lᵀ of a Newton system (faer's blocked kernel: at 12K = 204 about
/// 5× nalgebra's).
#[derive(Debug, Clone)]
pub struct Factor(faer::linalg::solvers::Llt<Real>);

impl Factor {
    /// Cholesky of A + εI with this ε only, or `None` when that is not positive definite
    /// (or not finite).
    pub fn new(a: &DMatrix<Real>, reg: Real) -> Option<Factor> {
        let n = a.nrows();
        let view = faer::MatRef::from_column_major_slice(a.as_slice(), n, n);
        let mut m = view.to_owned();
        for i in 0..n {
            m[(i, i)] += reg;
        }
        faer::linalg::solvers::Llt::new(m.as_ref(), faer::Side::Lower).ok().map(Factor)
    }

    /// A⁻¹ g.
    pub fn solve(&self, g: &DVector<Real>) -> DVector<Real> {
        use faer::linalg::solvers::Solve;
        let mut x = g.clone();
        let n = x.len();
        self.0.solve_in_place(faer::MatMut::from_column_major_slice_mut(x.as_mut_slice(), n, 1));
        x
    }
}

/// Cholesky of A + εI, raising ε ×100 until it factors; `None` past 1e12 × `mean_mass`.
pub(super) fn factor_spd(a: DMatrix<Real>, mut reg: Real, mean_mass: Real) -> Option<Factor> {
    loop {
        if let Some(f) = Factor::new(&a, reg) {
            return Some(f);
        }
        reg *= 100.0;
        if !(reg < 1e12 * mean_mass.max(1e-300)) {
            return None;
        }
    }
}

/// Fast mode's system matrix M + h² (K + H_const) + εI, factorised once: K the elastic
/// Hessian at rest (or at the last refresh), H_const the Hessians of the effects whose
/// Hessian never changes (pins, damping; forces and gravity have none). An iteration costs
/// a gradient and a back-substitution; while contacts are active their (exact, PSD)
/// Hessian is added and the sum factorised again, which at 12K dofs is far cheaper than
/// the elastic Hessian it avoids.
#[derive(Debug, Clone)]
pub(super) struct FastFactor {
    pub(super) step: usize,
    pub(super) h: Real,
    /// The matrix `cholesky` factorises (contact Hessians are added to it per iteration).
    pub(super) matrix: DMatrix<Real>,
    pub(super) cholesky: Factor,
}
