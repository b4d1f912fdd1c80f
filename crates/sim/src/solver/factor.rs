//! The Cholesky factors Newton solves with: [`Factor`] (one L Lᵀ of a system matrix) and
//! fast mode's kept system matrix with its factor ([`FastFactor`]). In their own file so
//! that `body.rs` (which keeps a `FastFactor`) and `newton.rs` (which builds both) need not
//! import each other.

use nalgebra::{DMatrix, DVector};

use crate::Real;

/// A Cholesky factor L Lᵀ of a Newton system (faer's blocked kernel: at 12K = 204 about
/// 5× nalgebra's), L in the lower triangle of `l` (the rest is never read).
#[derive(Debug, Clone)]
pub struct Factor {
    l: DMatrix<Real>,
}

/// Systems up to this size factorise and solve on the calling thread: at a few hundred
/// dofs (m ≤ 63) the work is tens of microseconds, less than waking the thread pool.
const SEQUENTIAL_DIM: usize = 768;

fn parallelism(n: usize) -> faer::Par {
    if n <= SEQUENTIAL_DIM { faer::Par::Seq } else { faer::get_global_parallelism() }
}

impl Factor {
    /// Cholesky of A + εI with this ε only, or `None` when that is not positive definite
    /// (or not finite).
    pub fn new(a: &DMatrix<Real>, reg: Real) -> Option<Factor> {
        Factor::in_place(a.clone(), reg)
    }

    /// [`Factor::new`] in A's own storage, which it consumes (faer's kernel writes both
    /// triangles, so a matrix that does not factor is lost): for a matrix that is cheap to
    /// build again, where a copy would be as much memory traffic as the factoring.
    pub fn in_place(mut a: DMatrix<Real>, reg: Real) -> Option<Factor> {
        use faer::dyn_stack::{MemBuffer, MemStack};
        use faer::linalg::cholesky::llt::factor;
        let n = a.nrows();
        for i in 0..n {
            a[(i, i)] += reg;
        }
        let par = parallelism(n);
        let mut mem =
            MemBuffer::new(factor::cholesky_in_place_scratch::<Real>(n, par, Default::default()));
        factor::cholesky_in_place(
            faer::MatMut::from_column_major_slice_mut(a.as_mut_slice(), n, n),
            Default::default(),
            par,
            MemStack::new(&mut mem),
            Default::default(),
        )
        .ok()?;
        // An infinite entry can factor into an infinite pivot: refuse it as not finite.
        (0..n).all(|i| a[(i, i)].is_finite()).then_some(Factor { l: a })
    }

    /// A⁻¹ g.
    pub fn solve(&self, g: &DVector<Real>) -> DVector<Real> {
        use faer::dyn_stack::MemStack;
        let mut x = g.clone();
        let n = x.len();
        faer::linalg::cholesky::llt::solve::solve_in_place(
            faer::MatRef::from_column_major_slice(self.l.as_slice(), n, n),
            faer::MatMut::from_column_major_slice_mut(x.as_mut_slice(), n, 1),
            parallelism(n),
            MemStack::new(&mut []),
        );
        x
    }
}

/// Cholesky of A + εI, raising ε ×100 until it factors: the factor and the ε it took, or
/// `None` past 1e12 × `mean_mass`.
pub(super) fn factor_spd(
    a: DMatrix<Real>,
    mut reg: Real,
    mean_mass: Real,
) -> Option<(Factor, Real)> {
    loop {
        if let Some(f) = Factor::new(&a, reg) {
            return Some((f, reg));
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
    /// The ε `matrix` needed to factor (more than the base one where the columns are
    /// nearly dependent, as polynomial and learned columns can be). The contact systems
    /// built on it start there: PSD contact terms keep it enough, where the base ε would
    /// fail first every iteration.
    pub(super) reg: Real,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A symmetric matrix with the given eigenvalues in a fixed rotated basis.
    fn symmetric(eigenvalues: &[Real]) -> DMatrix<Real> {
        let n = eigenvalues.len();
        let q = DMatrix::from_fn(n, n, |r, c| ((r * 7 + c * 3) as Real * 0.37).sin()).qr().q();
        &q * DMatrix::from_diagonal(&DVector::from_column_slice(eigenvalues)) * q.transpose()
    }

    #[test]
    fn a_factor_solves_and_an_indefinite_or_nan_matrix_does_not_factor() {
        let spd = symmetric(&[4.0, 3.0, 2.0, 1.0, 0.5, 0.25]);
        let g = DVector::from_fn(6, |i, _| i as Real - 2.5);
        let shifted = &spd + DMatrix::identity(6, 6) * 0.1;
        for f in [Factor::new(&spd, 0.1), Factor::in_place(spd.clone(), 0.1)] {
            let f = f.expect("SPD + 0.1 I factors");
            assert!((&shifted * f.solve(&g) - &g).norm() < 1e-12);
        }
        let indefinite = symmetric(&[4.0, 3.0, -2.0, 1.0, 0.5, 0.25]);
        assert!(Factor::new(&indefinite, 0.0).is_none());
        // factor_spd regularises it until it factors.
        assert!(factor_spd(indefinite, 1e-3, 1.0).is_some());
        let mut nan = spd;
        nan[(2, 2)] = Real::NAN;
        assert!(Factor::in_place(nan, 0.0).is_none(), "a NaN does not factor");
    }
}
