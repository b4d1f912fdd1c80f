//! Tensor twins of `physskin_sim`'s materials, evaluated for every (transform, point) pair
//! at once. A parity test in `tests/` holds them equal to the f64 versions.

use burn::prelude::*;

/// F per (transform, point): `f[r][s]` is a `[B, N]` tensor of entry (r, s).
#[derive(Debug, Clone)]
pub struct DeformationGradients {
    /// Entries, row-major.
    pub f: [[Tensor<2>; 3]; 3],
}

impl DeformationGradients {
    /// Splits a `[B, 3, N, 3]` tensor (F[b, r, n, s]) into entries.
    pub fn from_brns(t: Tensor<4>) -> Self {
        let [b, _, n, _] = t.dims();
        let entry = |r: usize, s: usize| t.clone().narrow(1, r, 1).narrow(3, s, 1).reshape([b, n]);
        DeformationGradients { f: std::array::from_fn(|r| std::array::from_fn(|s| entry(r, s))) }
    }

    fn det(&self) -> Tensor<2> {
        let f = &self.f;
        let m = |a: &Tensor<2>, b: &Tensor<2>| a.clone() * b.clone();
        f[0][0].clone() * (m(&f[1][1], &f[2][2]) - m(&f[1][2], &f[2][1]))
            - f[0][1].clone() * (m(&f[1][0], &f[2][2]) - m(&f[1][2], &f[2][0]))
            + f[0][2].clone() * (m(&f[1][0], &f[2][1]) - m(&f[1][1], &f[2][0]))
    }
}

/// ψ_LE = μ ε:ε + λ/2 (tr ε)², ε = (F + Fᵀ)/2 − I (PAPER.md §3). Output `[B, N]`.
pub fn linear_elastic_energy(g: &DeformationGradients, mu: f64, lambda: f64) -> Tensor<2> {
    let f = &g.f;
    let mut eps_sq: Option<Tensor<2>> = None;
    for r in 0..3 {
        for s in 0..3 {
            let mut e = (f[r][s].clone() + f[s][r].clone()).mul_scalar(0.5);
            if r == s {
                e = e.sub_scalar(1.0);
            }
            let sq = e.powi_scalar(2);
            eps_sq = Some(match eps_sq {
                Some(acc) => acc + sq,
                None => sq,
            });
        }
    }
    let tr = (f[0][0].clone() + f[1][1].clone() + f[2][2].clone()).sub_scalar(3.0);
    eps_sq.expect("nine entries").mul_scalar(mu) + tr.powi_scalar(2).mul_scalar(0.5 * lambda)
}

/// ψ_NH = μ/2 (tr FᵀF − 3) + λ/2 (J − 1)² − μ (J − 1) (PAPER.md §3). Output `[B, N]`.
pub fn neohookean_energy(g: &DeformationGradients, mu: f64, lambda: f64) -> Tensor<2> {
    let ic =
        g.f.iter()
            .flatten()
            .map(|e| e.clone().powi_scalar(2))
            .reduce(|a, b| a + b)
            .expect("nine entries");
    let jm1 = g.det().sub_scalar(1.0);
    ic.sub_scalar(3.0).mul_scalar(0.5 * mu) + jm1.clone().powi_scalar(2).mul_scalar(0.5 * lambda)
        - jm1.mul_scalar(mu)
}
