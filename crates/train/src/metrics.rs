//! Quality metrics of a weight matrix (PAPER.md §5), on Ŵ = W with ℓ2-normalised columns.

use nalgebra::DMatrix;

/// Ω_orth, κ_log and H_spec of one weight matrix, with the point count they depend on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrthogonalityMetrics {
    /// ‖ŴᵀŴ − I‖_F² / (K (K − 1)); 0 = orthonormal columns.
    pub omega: f64,
    /// log₂(1 + λ_max / λ_min) of the Gram; 1 = orthonormal.
    pub kappa_log: f64,
    /// Spectral entropy −(1/ln K) Σ p_k ln p_k, p_k = λ_k / Σλ; 1 = balanced.
    pub h_spec: f64,
    /// Rows (evaluation points) of W.
    pub points: usize,
}

/// Metrics of `w` (N × K). Columns are normalised here, so raw or normalised input agree.
pub fn orthogonality_metrics(w: &DMatrix<f64>) -> OrthogonalityMetrics {
    let (n, k) = w.shape();
    let mut wn = w.clone();
    for mut c in wn.column_iter_mut() {
        let norm = c.norm();
        if norm > 0.0 {
            c /= norm;
        }
    }
    let gram = wn.transpose() * &wn;
    let dev = &gram - DMatrix::identity(k, k);
    let omega = if k > 1 { dev.norm_squared() / (k * (k - 1)) as f64 } else { 0.0 };
    let eig = gram.symmetric_eigen().eigenvalues.map(|l| l.max(0.0));
    let (lmax, lmin) = (eig.max(), eig.min());
    let kappa_log = (1.0 + lmax / lmin).log2();
    let total: f64 = eig.sum();
    let h_spec = if k > 1 {
        -eig.iter().filter(|&&l| l > 0.0).map(|l| l / total * (l / total).ln()).sum::<f64>()
            / (k as f64).ln()
    } else {
        1.0
    };
    OrthogonalityMetrics { omega, kappa_log, h_spec, points: n }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disjoint_columns_are_perfect_and_equal_columns_are_worst() {
        let mut w = DMatrix::zeros(8, 4);
        for i in 0..8 {
            w[(i, i % 4)] = 1.0 + i as f64;
        }
        let m = orthogonality_metrics(&w);
        assert!(
            m.omega.abs() < 1e-12
                && (m.kappa_log - 1.0).abs() < 1e-12
                && (m.h_spec - 1.0).abs() < 1e-12
        );
        let same = DMatrix::from_fn(8, 4, |i, _| 1.0 + i as f64);
        let m = orthogonality_metrics(&same);
        assert!((m.omega - 1.0).abs() < 1e-9, "{m:?}"); // Ω = 1 (reported ×100 = 100 in the paper)
    }
}
