//! Where an effect adds its derivatives ([`EffectTerms`]), and the point Hessians it
//! collects on the way ([`PointHessians`]), summed into a matrix as a few GEMMs.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use crate::Real;

/// Where an effect adds its derivatives; `None` when the caller only needs the energy
/// (line search).
///
/// Point Hessians from [`EffectTerms::add_point`] are collected and summed into `hessian`
/// as GEMMs when the terms are dropped (or [`EffectTerms::flush`]ed): 800 active contacts
/// are then one 4K × 800 × 4K product per touched block instead of 800 rank-1 updates.
/// [`EffectTerms::defer`] hands them over unsummed instead, for a caller that may find it
/// does not need the Hessian after all (Newton's convergence test).
pub struct EffectTerms<'a> {
    /// ∂E/∂z accumulator.
    pub gradient: Option<&'a mut DVector<Real>>,
    /// ∂²E/∂z² accumulator (PSD contributions only).
    pub hessian: Option<&'a mut DMatrix<Real>>,
    pending: PointHessians,
    /// Whether point Hessians are collected (with `hessian`, or for [`EffectTerms::defer`]).
    points: bool,
}

impl<'a> EffectTerms<'a> {
    /// Terms that accumulate into these.
    pub fn new(
        gradient: Option<&'a mut DVector<Real>>,
        hessian: Option<&'a mut DMatrix<Real>>,
    ) -> EffectTerms<'a> {
        let points = hessian.is_some();
        EffectTerms { gradient, hessian, pending: PointHessians::default(), points }
    }

    /// Terms that accumulate the gradient and collect point Hessians only, for
    /// [`EffectTerms::defer`]: no dense matrix is asked for, so an effect's dense Hessian
    /// terms (pins, damping) are left out. Fast Newton's kept factor holds those already.
    pub fn point_hessians(gradient: Option<&'a mut DVector<Real>>) -> EffectTerms<'a> {
        EffectTerms { gradient, hessian: None, pending: PointHessians::default(), points: true }
    }

    /// Terms for an energy-only evaluation.
    pub fn none() -> EffectTerms<'static> {
        EffectTerms::new(None, None)
    }

    /// Adds a point's ∂E/∂x (and ∂²E/∂x², symmetric: it is a Hessian) through
    /// x = X + Zmat q: ∂E/∂z_{r,a} = g_r q_a and ∂²E/∂z_{r,a}∂z_{t,b} = H_rt q_a q_b.
    pub fn add_point(
        &mut self,
        n4: usize,
        q: &[Real],
        g: &Vector3<Real>,
        h: Option<&Matrix3<Real>>,
    ) {
        if let Some(grad) = self.gradient.as_deref_mut() {
            for r in 0..3 {
                if g[r] != 0.0 {
                    for a in 0..n4 {
                        grad[r * n4 + a] += g[r] * q[a];
                    }
                }
            }
        }
        if let (true, Some(hx)) = (self.points, h) {
            self.pending.push(&q[..n4], hx);
        }
    }

    /// Sums the pending point Hessians into `hessian`.
    pub fn flush(&mut self) {
        if let Some(hess) = self.hessian.as_deref_mut() {
            self.pending.add_to(hess);
        }
        self.pending.clear();
    }

    /// The pending point Hessians, not summed into `hessian` (which keeps only what was
    /// written to it directly); dropping the terms then flushes nothing.
    pub fn defer(mut self) -> PointHessians {
        std::mem::take(&mut self.pending)
    }
}

impl Drop for EffectTerms<'_> {
    fn drop(&mut self) {
        self.flush();
    }
}

/// Point Hessians H_i ⊗ q_i q_iᵀ not yet summed into a matrix: each point's symmetric
/// 3 × 3 H_x (row-major) and its q (4K values, side by side). Consecutive terms at the
/// same q (a contact point's penalty and friction) share one entry.
#[derive(Debug, Clone, Default)]
pub struct PointHessians {
    h: Vec<[Real; 9]>,
    q: Vec<Real>,
}

impl PointHessians {
    /// Whether no point Hessian is pending.
    pub fn is_empty(&self) -> bool {
        self.h.is_empty()
    }

    /// Points pending.
    pub fn len(&self) -> usize {
        self.h.len()
    }

    fn clear(&mut self) {
        self.h.clear();
        self.q.clear();
    }

    fn push(&mut self, q: &[Real], hx: &Matrix3<Real>) {
        let n4 = q.len();
        let entry: [Real; 9] = std::array::from_fn(|i| hx[(i / 3, i % 3)]);
        if let Some(last) = self.h.last_mut()
            && self.q[self.q.len() - n4..] == *q
        {
            // H ⊗ q qᵀ is linear in H: the same point's terms add into one entry.
            last.iter_mut().zip(entry).for_each(|(a, b)| *a += b);
            return;
        }
        self.h.push(entry);
        self.q.extend_from_slice(q);
    }

    /// Adds Σ_i H_i ⊗ q_i q_iᵀ to `hess` (12K × 12K).
    pub fn add_to(&self, hess: &mut DMatrix<Real>) {
        self.add_scaled_to(hess, 1.0);
    }

    /// Adds `scale` · Σ_i H_i ⊗ q_i q_iᵀ to `hess` (12K × 12K): block (r, t) += Q_c^{rt} Qᵀ with
    /// Q = \[q_i\]_i and Q_c^{rt} = \[H_i\[r\]\[t\] q_i\]_i. The H_i are symmetric, so only the
    /// blocks r ≥ t that some point touches are multiplied, the diagonal ones as their lower
    /// triangle, and mirrored: half the multiply-adds of all nine blocks.
    pub fn add_scaled_to(&self, hess: &mut DMatrix<Real>, scale: Real) {
        use faer::linalg::matmul::triangular::{BlockStructure, matmul as tri};
        let count = self.h.len();
        if count == 0 {
            return;
        }
        let n4 = self.q.len() / count;
        let q = faer::MatRef::from_column_major_slice(&self.q, n4, count);
        let mut qc = vec![0.0; n4 * count];
        let mut block = vec![0.0; n4 * n4];
        for (r, t) in [(0, 0), (1, 1), (2, 2), (1, 0), (2, 0), (2, 1)] {
            let rt = 3 * r + t;
            if self.h.iter().all(|h| h[rt] == 0.0) {
                continue;
            }
            for (i, h) in self.h.iter().enumerate() {
                for a in 0..n4 {
                    qc[i * n4 + a] = h[rt] * self.q[i * n4 + a];
                }
            }
            let lhs = faer::MatRef::from_column_major_slice(&qc, n4, count);
            let dst = faer::MatMut::from_column_major_slice_mut(&mut block, n4, n4);
            let structure =
                if r == t { BlockStructure::TriangularLower } else { BlockStructure::Rectangular };
            tri(
                dst,
                structure,
                faer::Accum::Replace,
                lhs,
                BlockStructure::Rectangular,
                q.transpose(),
                BlockStructure::Rectangular,
                scale,
                faer::Par::Seq,
            );
            for b in 0..n4 {
                let first = if r == t { b } else { 0 };
                for a in first..n4 {
                    let v = block[b * n4 + a];
                    hess[(r * n4 + a, t * n4 + b)] += v;
                    if r != t || a != b {
                        hess[(t * n4 + b, r * n4 + a)] += v;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The GEMM sum equals the rank-one updates it replaces, term by term, with the same
    /// point's terms merged or not.
    #[test]
    fn point_hessians_sum_to_their_kronecker_products() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let n4 = 8;
        let mut hess = DMatrix::zeros(3 * n4, 3 * n4);
        let mut expected = DMatrix::zeros(3 * n4, 3 * n4);
        let mut pending = PointHessians::default();
        for i in 0..5 {
            let q: Vec<Real> = (0..n4).map(|_| rng.random_range(-1.0..1.0)).collect();
            let l = Matrix3::from_fn(|_, _| rng.random_range(-1.0..1.0));
            // Each point twice (as penalty and friction are), the second time only on the
            // plane's x and z rows for every other point.
            let mut h2 = l * l.transpose();
            if i % 2 == 0 {
                h2.row_mut(1).fill(0.0);
                h2.column_mut(1).fill(0.0);
            }
            for hx in [l.transpose() * l, h2] {
                pending.push(&q, &hx);
                for (r, t, a, b) in itertools(n4) {
                    expected[(r * n4 + a, t * n4 + b)] += hx[(r, t)] * q[a] * q[b];
                }
            }
        }
        assert_eq!(pending.len(), 5, "a point's consecutive terms share one entry");
        pending.add_to(&mut hess);
        let err = (&hess - &expected).abs().max();
        assert!(err < 1e-12 * expected.abs().max(), "max error {err:e}");
    }

    fn itertools(n4: usize) -> impl Iterator<Item = (usize, usize, usize, usize)> {
        (0..3).flat_map(move |r| {
            (0..3).flat_map(move |t| (0..n4).flat_map(move |a| (0..n4).map(move |b| (r, t, a, b))))
        })
    }
}
