use nalgebra::{Matrix2, Matrix3, SMatrix};

use crate::Real;
use crate::material::{Mat3, Mat9};

/// [`project_spd`] for the Hessian `h` of an isotropic energy at `f`, in closed form but
/// for one 3 × 3 SVD (see `spd_correction_isotropic`).
pub fn project_spd_isotropic(h: &Mat9, f: &Mat3) -> Mat9 {
    let mut out: Mat9 = std::array::from_fn(|r| std::array::from_fn(|c| 0.5 * (h[r][c] + h[c][r])));
    if let Some(c) = spd_correction_isotropic(h, f) {
        for r in 0..9 {
            for k in 0..9 {
                out[r][k] += c[r][k];
            }
        }
    }
    out
}

/// Π_SPD(H) − H = −Σ_{λ<0} λ e eᵀ for the Hessian `h` of an isotropic energy at `f`, or
/// `None` when H has no negative eigenvalue. With F = U Σ Vᵀ, the nine matrices u_a v_bᵀ
/// split the 9-space into four subspaces that every isotropic Hessian leaves invariant
/// (ψ is unchanged by F ↦ D F D for the diagonal rotations D = diag(±1, ±1, ±1)): the three
/// "stretch" directions u_a v_aᵀ and the pairs {u_a v_bᵀ, u_b v_aᵀ} (Smith et al. 2019).
/// H is one 3 × 3 and three 2 × 2 blocks in that basis, each solved in closed form. About
/// 4× cheaper than the 9 × 9 eigensolver; the test checks both agree, inverted and
/// degenerate F included.
pub fn spd_correction_isotropic(h: &Mat9, f: &Mat3) -> Option<Mat9> {
    let fm = Matrix3::from_fn(|r, c| f[r][c]);
    let svd = fm.svd(true, true);
    let basis = match (svd.u, svd.v_t) {
        (Some(u), Some(vt)) if u.iter().chain(vt.iter()).all(|x| x.is_finite()) => (u, vt),
        _ => {
            // No usable SVD (non-finite F): the general eigensolver decides.
            let p = project_spd(h);
            let c: Mat9 = std::array::from_fn(|r| {
                std::array::from_fn(|k| p[r][k] - 0.5 * (h[r][k] + h[k][r]))
            });
            return c.iter().flatten().any(|&x| x != 0.0).then_some(c);
        }
    };
    let (u, vt) = basis;
    // e[a][b] = vec(u_a v_bᵀ) (row-major 3r + s).
    let e: [[[Real; 9]; 3]; 3] = std::array::from_fn(|a| {
        std::array::from_fn(|b| std::array::from_fn(|rs| u[(rs / 3, a)] * vt[(b, rs % 3)]))
    });
    let hm = SMatrix::<Real, 9, 9>::from_fn(|r, c| 0.5 * (h[r][c] + h[c][r]));
    let form = |x: &[Real; 9], y: &[Real; 9]| -> Real {
        let hy = hm * nalgebra::SVector::<Real, 9>::from_column_slice(y);
        x.iter().zip(hy.iter()).map(|(a, b)| a * b).sum()
    };
    let mut modes: Vec<(Real, [Real; 9])> = Vec::with_capacity(9);
    // The stretch block.
    let diag = [e[0][0], e[1][1], e[2][2]];
    let s3 = Matrix3::from_fn(|i, j| form(&diag[i], &diag[j]));
    let eig3 = s3.symmetric_eigen();
    for k in 0..3 {
        let w = eig3.eigenvectors.column(k);
        let v: [Real; 9] =
            std::array::from_fn(|rs| w[0] * diag[0][rs] + w[1] * diag[1][rs] + w[2] * diag[2][rs]);
        modes.push((eig3.eigenvalues[k], v));
    }
    // The three pair blocks.
    for (a, b) in [(0, 1), (0, 2), (1, 2)] {
        let (x, y) = (&e[a][b], &e[b][a]);
        let m2 = Matrix2::new(form(x, x), form(x, y), form(y, x), form(y, y));
        let eig2 = m2.symmetric_eigen();
        for k in 0..2 {
            let w = eig2.eigenvectors.column(k);
            modes
                .push((eig2.eigenvalues[k], std::array::from_fn(|rs| w[0] * x[rs] + w[1] * y[rs])));
        }
    }
    // Eigenvalues within round-off of zero (the rotation modes near rest) are left alone:
    // clamping them changes nothing but would mark nearly every point as "projected".
    let floor = -1e-10 * modes.iter().fold(0.0, |m: Real, (l, _)| m.max(l.abs()));
    let mut out = [[0.0; 9]; 9];
    let mut any = false;
    for (lam, v) in modes.iter().filter(|(l, _)| *l < floor) {
        any = true;
        for r in 0..9 {
            let lv = lam * v[r];
            for c in 0..9 {
                out[r][c] -= lv * v[c];
            }
        }
    }
    any.then_some(out)
}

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
    use rand::{Rng, SeedableRng};

    #[test]
    fn isotropic_projection_equals_the_eigensolver_one() {
        let nh = crate::NeoHookean { mu: 3.6e4, lambda: 2.0e5 };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let id: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let mut cases: Vec<Mat3> = vec![
            id,                                                   // rest: repeated σ, zero modes
            [[0.5, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 2.0]],  // two equal σ
            [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], // inverted
            [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],  // flat (σ = 0)
        ];
        for scale in [1e-6, 1e-2, 0.3, 1.5] {
            for _ in 0..50 {
                cases.push(std::array::from_fn(|r| {
                    std::array::from_fn(|c| Real::from(r == c) + rng.random_range(-scale..scale))
                }));
            }
        }
        for f in cases {
            let h = nh.hessian(&f);
            let (a, b) = (project_spd(&h), project_spd_isotropic(&h, &f));
            let scale = h.iter().flatten().fold(0.0, |m: Real, x| m.max(x.abs()));
            let err =
                (0..81).map(|i| (a[i / 9][i % 9] - b[i / 9][i % 9]).abs()).fold(0.0, Real::max);
            assert!(err < 1e-9 * scale, "F = {f:?}: differs by {err:e} (scale {scale:e})");
        }
    }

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
