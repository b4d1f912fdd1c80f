use nalgebra::SMatrix;

use crate::Real;
use crate::material::Mat9;

/// Projects a symmetric 9 × 9 matrix onto the positive semi-definite cone by clamping its
/// negative eigenvalues to zero, so every Newton step is a descent direction.
pub fn project_spd(h: &Mat9) -> Mat9 {
    let m = SMatrix::<Real, 9, 9>::from_fn(|r, c| 0.5 * (h[r][c] + h[c][r]));
    let eig = m.symmetric_eigen();
    if eig.eigenvalues.iter().all(|&l| l >= 0.0) {
        return std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]));
    }
    let lam = eig.eigenvalues.map(|l| l.max(0.0));
    let q = &eig.eigenvectors;
    let p = q * SMatrix::<Real, 9, 9>::from_diagonal(&lam) * q.transpose();
    std::array::from_fn(|r| std::array::from_fn(|c| p[(r, c)]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_is_psd_and_keeps_psd_input() {
        let nh = crate::NeoHookean { mu: 1.0, lambda: 10.0 };
        let h = nh.hessian(&[[0.3, 0.1, 0.0], [0.0, -0.2, 0.0], [0.1, 0.0, 0.5]]);
        let p = project_spd(&h);
        let m = SMatrix::<Real, 9, 9>::from_fn(|r, c| p[r][c]);
        assert!(m.symmetric_eigen().eigenvalues.iter().all(|&l| l > -1e-9));
        let id = nh.hessian(&[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
        let pid = project_spd(&id);
        for r in 0..9 {
            for c in 0..9 {
                assert!((pid[r][c] - id[r][c]).abs() < 1e-9);
            }
        }
    }
}
