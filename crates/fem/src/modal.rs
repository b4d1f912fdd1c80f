//! Free (or clamped) vibration of a tet-meshed body: the lowest eigenpairs of
//! K v = ω² M v, K the elastic Hessian at rest and M the lumped mass, by shift-invert
//! subspace iteration on faer's sparse Cholesky of K + σM (SPD for any σ > 0, the rigid
//! modes of a free body included). Each sweep solves for a block of vectors and does
//! Rayleigh–Ritz in it; the lowest Ritz values converge at the rate
//! (λ_i + σ) / (λ_{b+1} + σ). The subspace's Rayleigh–Ritz frequencies are measured
//! against these (`physskin eval`, the accuracy study).

use faer::prelude::Solve as _;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Mat, Side};
use physskin_sim::ElasticMaterial;
use physskin_sim::nalgebra::{DMatrix, SymmetricEigen};

use crate::{FemBody, FemError};

/// The lowest eigenfrequencies of a FEM body.
#[derive(Debug, Clone, PartialEq)]
pub struct FemModes {
    /// Frequencies, ascending, Hz: the rigid modes first (near 0), then the elastic ones.
    pub frequencies: Vec<f64>,
    /// Rigid-body modes among them: 6 per connected part of a free body, 0 when pinned.
    pub rigid: usize,
    /// Connected parts of the mesh.
    pub parts: usize,
    /// Subspace sweeps taken.
    pub iterations: usize,
    /// Whether every requested frequency settled to 1e-8 (relative) between sweeps.
    pub converged: bool,
    /// Free degrees of freedom.
    pub dofs: usize,
}

impl FemModes {
    /// The elastic frequencies (after the rigid ones), Hz.
    pub fn elastic(&self) -> &[f64] {
        &self.frequencies[self.rigid.min(self.frequencies.len())..]
    }
}

/// Richardson extrapolation of the elastic frequencies of two meshes, cell h (`fine`) and
/// `ratio` · h (`coarse`), to h → 0. Linear tets converge as h² in bending (measured on the
/// free beam of the tests: the error falls 1.78× from 3 to 4 cells through and 2.25× from
/// 4 to 6, as (4/3)² and (6/4)²), so f₀ = (r² f_h − f_rh) / (r² − 1). Mode by mode in
/// ascending order; as many modes as both have.
pub fn extrapolate(fine: &[f64], coarse: &[f64], ratio: f64) -> Vec<f64> {
    let r2 = ratio * ratio;
    fine.iter().zip(coarse).map(|(f, c)| (r2 * f - c) / (r2 - 1.0)).collect()
}

impl<M: ElasticMaterial> FemBody<M> {
    /// Connected parts of the tet mesh (tets sharing a vertex are connected).
    pub fn parts(&self) -> usize {
        self.parts_holding(&vec![false; self.vertex_count()]).len()
    }

    /// For each connected part, whether it has a vertex in `marked` (say, a pinned one).
    pub fn parts_holding(&self, marked: &[bool]) -> Vec<bool> {
        let n = self.vertex_count();
        let mut parent: Vec<usize> = (0..n).collect();
        fn find(p: &mut [usize], mut i: usize) -> usize {
            while p[i] != i {
                p[i] = p[p[i]];
                i = p[i];
            }
            i
        }
        for t in &self.mesh.tets {
            for &v in &t[1..] {
                let (a, b) = (find(&mut parent, t[0]), find(&mut parent, v));
                if a != b {
                    parent[a] = b;
                }
            }
        }
        let mut parts: std::collections::BTreeMap<usize, bool> = Default::default();
        for &v in self.mesh.tets.iter().flatten() {
            let root = find(&mut parent, v);
            *parts.entry(root).or_default() |= marked.get(v).copied().unwrap_or(false);
        }
        parts.into_values().collect()
    }

    /// The `count` lowest elastic frequencies (plus the rigid ones before them, for a free
    /// body) with `pinned` vertices held. Deterministic: the start block is seeded.
    pub fn modes(&self, pinned: &[bool], count: usize) -> Result<FemModes, FemError> {
        let n = self.vertex_count();
        if pinned.len() != n {
            return Err(FemError::Mesh(format!("{} pin flags for {n} vertices", pinned.len())));
        }
        let parts = self.parts();
        let rigid = if pinned.iter().any(|p| *p) { 0 } else { 6 * parts };
        let want = rigid + count;
        let (free, mass) = self.free_masses(pinned);
        let dofs = mass.len();
        if dofs == 0 || want == 0 {
            return Err(FemError::Mesh("no free degree of freedom to vibrate".into()));
        }
        let triplets = self.free_stiffness(&free);
        let k = SparseColMat::<usize, f64>::try_new_from_triplets(dofs, dofs, &triplets)
            .map_err(|e| FemError::Solver(format!("assembling K: {e:?}")))?;
        let sigma = shift(&triplets, &mass);
        let mut shifted = triplets.clone();
        shifted.extend((0..dofs).map(|i| Triplet::new(i, i, sigma * mass[i])));
        let a = SparseColMat::<usize, f64>::try_new_from_triplets(dofs, dofs, &shifted)
            .map_err(|e| FemError::Solver(format!("assembling K + σM: {e:?}")))?;
        let llt = a
            .sp_cholesky(Side::Lower)
            .map_err(|e| FemError::Solver(format!("K + σM did not factor: {e:?}")))?;
        let block = (want + want.max(16) / 2).min(dofs);
        let iteration = SubspaceIteration { k: &k, llt: &llt, mass: &mass, sigma, want, block };
        let (theta, iterations, converged) = iteration.run();
        let frequencies = theta
            .iter()
            .take(want)
            .map(|l| l.max(0.0).sqrt() / (2.0 * std::f64::consts::PI))
            .collect();
        Ok(FemModes { frequencies, rigid, parts, iterations, converged, dofs })
    }

    /// The index of each vertex DOF among the free ones (`usize::MAX` where pinned) and the
    /// lumped mass of each free DOF, kg.
    fn free_masses(&self, pinned: &[bool]) -> (Vec<usize>, Vec<f64>) {
        let n = self.vertex_count();
        let mut free = vec![usize::MAX; 3 * n];
        let mut mass = Vec::new();
        for i in (0..n).filter(|&i| !pinned[i]) {
            for a in 0..3 {
                free[3 * i + a] = mass.len();
                mass.push(self.mass[i]);
            }
        }
        (free, mass)
    }

    /// The rest Hessian K's triplets between free DOFs, in free numbering.
    fn free_stiffness(&self, free: &[usize]) -> Vec<Triplet<usize, usize, f64>> {
        let hessian = self.evaluate(&self.mesh.vertices, true).hessian;
        hessian
            .iter()
            .filter(|(r, c, _)| free[*r] != usize::MAX && free[*c] != usize::MAX)
            .map(|&(r, c, v)| Triplet::new(free[r], free[c], v))
            .collect()
    }
}

/// The shift σ of K + σM: well below the lowest elastic λ of any sensible mesh, so it costs
/// little convergence: a millionth of the mean K_ii / M_ii (the cell-scale ω²).
fn shift(triplets: &[Triplet<usize, usize, f64>], mass: &[f64]) -> f64 {
    let dofs = mass.len();
    let diag: Vec<f64> = {
        let mut d = vec![0.0; dofs];
        for t in triplets {
            if t.row == t.col {
                d[t.row] += t.val;
            }
        }
        d
    };
    let mean_ratio = diag.iter().zip(mass).map(|(k, m)| k / m).sum::<f64>() / dofs as f64;
    1e-6 * mean_ratio.max(1e-300)
}

/// The seeded xorshift64 that fills the start block and refills lost columns, so the same
/// mesh gives the same bits.
struct Xorshift(u64);

impl Xorshift {
    /// A value in [−0.5, 0.5).
    fn next_centred(&mut self) -> f64 {
        let seed = &mut self.0;
        *seed ^= *seed << 13;
        *seed ^= *seed >> 7;
        *seed ^= *seed << 17;
        (*seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
}

/// Shift-invert subspace iteration for K v = λ M v (module docs): K, the factor of
/// K + σM, the lumped masses, σ, how many eigenvalues are wanted and the block size.
struct SubspaceIteration<'a> {
    k: &'a SparseColMat<usize, f64>,
    llt: &'a faer::sparse::linalg::solvers::Llt<usize, f64>,
    mass: &'a [f64],
    sigma: f64,
    want: usize,
    block: usize,
}

impl SubspaceIteration<'_> {
    /// Sweeps until the `want` lowest Ritz values settle to 1e-8 (relative), 300 at most:
    /// the Ritz values (ascending), the sweeps taken and whether they settled.
    fn run(&self) -> (Vec<f64>, usize, bool) {
        let (dofs, block, want) = (self.mass.len(), self.block, self.want);
        let mut rng = Xorshift(0x9e37_79b9_7f4a_7c15u64);
        let mut x = Mat::<f64>::from_fn(dofs, block, |_, _| rng.next_centred());
        let mut previous = vec![f64::INFINITY; want];
        let (mut iterations, mut converged) = (0, false);
        let mut theta = Vec::new();
        for it in 0..300 {
            iterations = it + 1;
            let mx = Mat::<f64>::from_fn(dofs, block, |i, j| self.mass[i] * x[(i, j)]);
            let y = self.llt.solve(&mx);
            let (values, nx) = self.ritz(&y, &mut rng);
            theta = values;
            x = nx;
            let scale =
                theta.get(want.saturating_sub(1)).copied().unwrap_or(1.0).abs().max(self.sigma);
            let settled = theta.len() >= want
                && (0..want)
                    .all(|i| (theta[i] - previous[i]).abs() <= 1e-8 * scale.max(theta[i].abs()));
            if settled {
                converged = true;
                break;
            }
            previous = theta
                .iter()
                .take(want)
                .copied()
                .chain(std::iter::repeat(f64::INFINITY))
                .take(want)
                .collect();
        }
        (theta, iterations, converged)
    }

    /// Rayleigh–Ritz in the block `y`: the Ritz values, ascending, and the next block (the
    /// Ritz vectors, M-orthonormal; columns lost to rank deficiency refilled from `rng`).
    fn ritz(&self, y: &Mat<f64>, rng: &mut Xorshift) -> (Vec<f64>, Mat<f64>) {
        let (dofs, block, mass) = (self.mass.len(), self.block, self.mass);
        let ky = self.apply_k(y);
        let kp = DMatrix::from_fn(block, block, |i, j| {
            (0..dofs).map(|d| y[(d, i)] * ky[(d, j)]).sum::<f64>()
        });
        let mp = DMatrix::from_fn(block, block, |i, j| {
            (0..dofs).map(|d| y[(d, i)] * mass[d] * y[(d, j)]).sum::<f64>()
        });
        // Mp = U Λ Uᵀ, then the symmetric problem in Λ^{-1/2} Uᵀ coordinates.
        let me = SymmetricEigen::new((&mp + mp.transpose()) * 0.5);
        let top = me.eigenvalues.iter().copied().fold(0.0, f64::max);
        let keep: Vec<usize> = (0..block).filter(|&i| me.eigenvalues[i] > 1e-13 * top).collect();
        let t = DMatrix::from_fn(block, keep.len(), |r, c| {
            me.eigenvectors[(r, keep[c])] / me.eigenvalues[keep[c]].sqrt()
        });
        let c = t.transpose() * &kp * &t;
        let e = SymmetricEigen::new((&c + c.transpose()) * 0.5);
        let mut order: Vec<usize> = (0..e.eigenvalues.len()).collect();
        order.sort_by(|&a, &b| e.eigenvalues[a].total_cmp(&e.eigenvalues[b]));
        let theta = order.iter().map(|&i| e.eigenvalues[i]).collect();
        let coef =
            &t * DMatrix::from_fn(keep.len(), order.len(), |r, c| e.eigenvectors[(r, order[c])]);
        let cols = order.len();
        let mut nx = Mat::<f64>::zeros(dofs, block);
        for d in 0..dofs {
            for j in 0..cols {
                nx[(d, j)] = (0..block).map(|i| y[(d, i)] * coef[(i, j)]).sum::<f64>();
            }
        }
        for j in cols..block {
            for d in 0..dofs {
                nx[(d, j)] = rng.next_centred();
            }
        }
        (theta, nx)
    }

    /// K y for a block y, from K's compressed columns.
    fn apply_k(&self, y: &Mat<f64>) -> Mat<f64> {
        let (k, dofs) = (self.k, self.mass.len());
        let mut out = Mat::<f64>::zeros(dofs, y.ncols());
        let (cp, ri, val) = (k.symbolic().col_ptr(), k.symbolic().row_idx(), k.val());
        for j in 0..dofs {
            for idx in cp[j]..cp[j + 1] {
                let (i, v) = (ri[idx], val[idx]);
                for c in 0..y.ncols() {
                    out[(i, c)] += v * y[(j, c)];
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{FemMaterial, TetMesh};
    use physskin_geom::Vec3;
    use physskin_sim::Material;

    /// Free–free Euler–Bernoulli: f_n = (β_n L)² / (2π L²) √(EI / ρA), β₁L = 4.7300, β₂L = 7.8532.
    fn euler_bernoulli(l: f64, t: f64, m: &Material, beta_l: f64) -> f64 {
        let (i, a) = (t.powi(4) / 12.0, t * t);
        beta_l * beta_l / (2.0 * std::f64::consts::PI * l * l)
            * (m.youngs_modulus * i / (m.density * a)).sqrt()
    }

    #[test]
    fn a_slender_free_beam_rings_at_its_euler_bernoulli_frequencies() {
        // 1.2 m × 5 cm × 5 cm (aspect 24), linear material, 4 and 6 cells through.
        let (l, t) = (1.2, 0.05);
        let inside = |p: &Vec3| p.x.abs() < 0.5 * l && p.y.abs() < 0.5 * t && p.z.abs() < 0.5 * t;
        let m = Material { youngs_modulus: 1e7, poisson_ratio: 0.3, density: 1000.0 };
        let modes_at = |cells: usize| {
            let mesh = TetMesh::voxelize(
                &inside,
                Vec3::new(-0.5 * l, -0.5 * t, -0.5 * t),
                Vec3::new(0.5 * l, 0.5 * t, 0.5 * t),
                t / cells as f64,
            )
            .unwrap();
            let body = FemBody::new(mesh, FemMaterial::linear(&m), m.density).unwrap();
            body.modes(&vec![false; body.vertex_count()], 6).unwrap()
        };
        let (coarse, fine) = (modes_at(4), modes_at(6));
        for modes in [&coarse, &fine] {
            assert!(modes.converged, "{} sweeps", modes.iterations);
            assert_eq!((modes.parts, modes.rigid), (1, 6));
            let top = modes.frequencies.iter().take(6).copied().fold(0.0, f64::max);
            assert!(top < 1e-3 * modes.elastic()[0], "rigid modes {:?}", &modes.frequencies[..6]);
        }
        // The two first bending modes (y and z, degenerate for a square section), then the
        // two second ones. Linear tets are stiff in bending and converge as h² towards the
        // beam: the extrapolation of 4 and 6 cells lands within 2 %.
        let f1 = euler_bernoulli(l, t, &m, 4.7300);
        let f2 = euler_bernoulli(l, t, &m, 7.8532);
        let limit = extrapolate(fine.elastic(), coarse.elastic(), 1.5);
        for (i, want) in [f1, f1, f2, f2].into_iter().enumerate() {
            let (c, f, x) = (coarse.elastic()[i], fine.elastic()[i], limit[i]);
            assert!(c > f && f > want, "mode {i}: {c:.3} → {f:.3} Hz must fall towards {want:.3}");
            assert!(
                (x / want - 1.0).abs() < 0.02,
                "mode {i}: extrapolated {x:.3} Hz vs Euler–Bernoulli {want:.3} Hz"
            );
        }
        // Two disjoint beams: twice the rigid modes.
        let two = |p: &Vec3| inside(&Vec3::new(p.x, p.y.abs() - 2.0 * t, p.z));
        let mesh = TetMesh::voxelize(
            &two,
            Vec3::new(-0.5 * l, -2.5 * t, -0.5 * t),
            Vec3::new(0.5 * l, 2.5 * t, 0.5 * t),
            t / 2.0,
        )
        .unwrap();
        let body = FemBody::new(mesh, FemMaterial::linear(&m), m.density).unwrap();
        let modes = body.modes(&vec![false; body.vertex_count()], 2).unwrap();
        assert_eq!((modes.parts, modes.rigid), (2, 12));
    }
}
