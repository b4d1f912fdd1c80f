//! One simulated body: state, material, effects, and its elastic energy with gradient and
//! SPD-projected Hessian summed over cubature points in a fixed partition.

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use super::factor::FastFactor;
use crate::effect::{BodyContact, contact_spacing};
use crate::spd::spd_correction_isotropic;
use crate::{Clamp, ContactLaw, Effect, ElasticMaterial, Mat9, NeoHookean, Real, Subspace};

/// One simulated object: its subspace, material, state (z, ż) and its own effects.
///
/// Generic over its elastic model `M` (static dispatch); `Body` alone is the stable
/// Neo-Hookean body the runtime simulates.
#[derive(Debug)]
pub struct Body<M: ElasticMaterial = NeoHookean> {
    /// Name used in reports.
    pub name: String,
    /// Precomputed kinematics.
    pub space: Subspace,
    /// Elastic model.
    pub material: M,
    /// Per-cubature-point models where the material varies by region (else `material`).
    pub point_materials: Option<Vec<M>>,
    /// Reduced coordinates z (layout: crate docs).
    pub z: DVector<Real>,
    /// Reduced velocity ż.
    pub zdot: DVector<Real>,
    /// The scene's effects acting on this body (each with its own lagged state).
    pub effects: Vec<Box<dyn Effect>>,
    /// Object–object contact, when the scene lists it.
    pub contact: Option<BodyContact>,
    /// Clamps built into the basis: their handle columns are prescribed by their motions
    /// and are not Newton unknowns (see [`Body::with_clamps`]).
    clamps: Vec<Clamp>,
    /// The z indices the clamps prescribe, ascending.
    fixed: Vec<usize>,
    /// Fast mode's factorised system matrix and when / for which step it was built.
    pub(super) fast_factor: Option<FastFactor>,
    /// Fast mode: the last step ran out of Newton iterations with the kept factor, so the
    /// next one refreshes it at its start state.
    pub(super) fast_stalled: bool,
    /// Steps taken.
    pub(super) steps: usize,
    /// The elastic energy where the last solve ended (z, J), which the next one starts
    /// from; `None` after anything else moved z.
    pub(super) end_elastic: Option<(DVector<Real>, Real)>,
    /// The Hessian's per-point buffer (3 × 6·4K per point, ~10 MB at m = 16 and 1000
    /// points), kept between calls: a fresh one costs a page fault per 4 KB every Newton
    /// iteration, and those do not run in parallel.
    scratch: std::sync::Mutex<Vec<f32>>,
}

/// Cubature points per partition of the elastic sums (fixed, for determinism).
const PARTITION: usize = 64;

impl<M: ElasticMaterial> Body<M> {
    /// A body at rest in its rest shape, with no effects.
    pub fn new(name: impl Into<String>, space: Subspace, material: M) -> Body<M> {
        let d = space.dim();
        Body {
            name: name.into(),
            space,
            material,
            point_materials: None,
            z: DVector::zeros(d),
            zdot: DVector::zeros(d),
            effects: Vec::new(),
            contact: None,
            clamps: Vec::new(),
            fixed: Vec::new(),
            fast_factor: None,
            fast_stalled: false,
            steps: 0,
            end_elastic: None,
            scratch: std::sync::Mutex::new(Vec::new()),
        }
    }

    /// Adds an effect acting on this body.
    pub fn with_effect(mut self, e: Box<dyn Effect>) -> Body<M> {
        self.effects.push(e);
        self
    }

    /// Builds the clamps of [`crate::clamp_basis`] into the body: each handle's z rows are
    /// set from its motion at the end of every step and masked out of Newton's system, and
    /// z starts at the handles' poses at t = 0.
    pub fn with_clamps(mut self, clamps: Vec<Clamp>) -> Body<M> {
        let n4 = self.space.block();
        let mut fixed: Vec<usize> = clamps
            .iter()
            .flat_map(|c| {
                (0..3).flat_map(move |r| (0..4).map(move |col| r * n4 + 4 * c.column + col))
            })
            .collect();
        fixed.sort_unstable();
        fixed.dedup();
        self.fixed = fixed;
        self.clamps = clamps;
        let mut z = self.z.clone();
        self.prescribe(&mut z, 0.0);
        self.z = z;
        self
    }

    /// The clamps built into the basis.
    pub fn clamps(&self) -> &[Clamp] {
        &self.clamps
    }

    /// The z indices the clamps prescribe, ascending.
    pub fn fixed_dofs(&self) -> &[usize] {
        &self.fixed
    }

    /// Whether a clamp moves (and so may feed energy into the body).
    pub fn clamps_move(&self) -> bool {
        self.clamps.iter().any(|c| !c.motion().is_static())
    }

    /// Writes each clamp's handle transform at `time` into `z`.
    pub(super) fn prescribe(&self, z: &mut DVector<Real>, time: Real) {
        let n4 = self.space.block();
        for c in &self.clamps {
            let t = c.transform(time);
            for (r, row) in t.iter().enumerate() {
                for (col, v) in row.iter().enumerate() {
                    z[r * n4 + 4 * c.column + col] = *v;
                }
            }
        }
    }

    /// Zeroes the prescribed entries of a gradient.
    pub(super) fn mask_gradient(&self, g: &mut DVector<Real>) {
        for &i in &self.fixed {
            g[i] = 0.0;
        }
    }

    /// Decouples the prescribed coordinates in a system matrix: their rows and columns
    /// zeroed and `diagonal` on the diagonal, so the Newton step leaves them where they are.
    pub(super) fn mask_matrix(&self, a: &mut DMatrix<Real>, diagonal: Real) {
        for &i in &self.fixed {
            a.row_mut(i).fill(0.0);
            a.column_mut(i).fill(0.0);
            a[(i, i)] = diagonal;
        }
    }

    /// Turns on object–object contact for this body; `radius_scale` × its contact-point
    /// spacing is each point's contact radius.
    pub fn enable_contact(&mut self, law: ContactLaw, radius_scale: Real) {
        let spacing = contact_spacing(&self.space);
        self.contact = Some(BodyContact::new(law, spacing, radius_scale));
    }

    /// Gives the body a rigid velocity: `linear` (m/s) at `centre` (m) and `angular`
    /// (rad/s), through the rigid (last, constant) column. A clamped body has no constant
    /// column: its free coordinates get the mass-weighted least-squares fit of that
    /// velocity field, with the clamps at rest.
    pub fn set_velocity(&mut self, linear: [Real; 3], angular: [Real; 3], centre: [Real; 3]) {
        if !self.clamps.is_empty() {
            return self.fit_velocity(linear, angular, centre);
        }
        let s = &self.space;
        let rigid = s.columns - 1;
        let w = s.q[4 * rigid + 3]; // the rigid column's constant value
        let (v, om, c) = (
            nalgebra::Vector3::from(linear),
            nalgebra::Vector3::from(angular),
            nalgebra::Vector3::from(centre),
        );
        // ẋ = v + ω × (X − c) = [ω]× X + (v − ω × c).
        let skew = om.cross_matrix();
        let offset = v - om.cross(&c);
        for r in 0..3 {
            for col in 0..3 {
                self.zdot[r * s.block() + 4 * rigid + col] = skew[(r, col)] / w;
            }
            self.zdot[r * s.block() + 4 * rigid + 3] = offset[r] / w;
        }
    }

    /// ż over the free coordinates minimising Σ_p m_p ‖ẋ_p − v(X_p)‖², clamps at rest.
    fn fit_velocity(&mut self, linear: [Real; 3], angular: [Real; 3], centre: [Real; 3]) {
        let s = &self.space;
        let n4 = s.block();
        let free: Vec<usize> = (0..n4).filter(|a| self.fixed.binary_search(a).is_err()).collect();
        self.zdot.fill(0.0);
        if free.is_empty() {
            return;
        }
        let (v, om, c) = (
            nalgebra::Vector3::from(linear),
            nalgebra::Vector3::from(angular),
            nalgebra::Vector3::from(centre),
        );
        let m = DMatrix::from_fn(free.len(), free.len(), |i, j| s.mass_block[(free[i], free[j])]);
        let Some(chol) =
            (m + DMatrix::identity(free.len(), free.len()) * 1e-12 * s.total_mass).cholesky()
        else {
            return;
        };
        for r in 0..3 {
            let rhs = nalgebra::DVector::from_fn(free.len(), |i, _| {
                (0..s.rest.len())
                    .map(|p| {
                        let x = nalgebra::Vector3::from(s.rest[p]);
                        let vel = v + om.cross(&(x - c));
                        s.masses[p] * s.q[p * n4 + free[i]] * vel[r]
                    })
                    .sum::<Real>()
            });
            let sol = chol.solve(&rhs);
            for (i, &a) in free.iter().enumerate() {
                self.zdot[r * n4 + a] = sol[i];
            }
        }
    }

    /// Gives the body a uniform velocity (m/s).
    pub fn set_linear_velocity(&mut self, v: [Real; 3]) {
        self.set_velocity(v, [0.0; 3], [0.0; 3]);
    }

    /// Elastic energy Σ_p v_p ψ(F_p) (J), with gradient and SPD-projected Hessian on request
    /// (see [`Body::elastic_terms`]).
    pub fn elastic(
        &self,
        z: &DVector<Real>,
        gradient: bool,
        hessian: bool,
    ) -> (Real, Option<DVector<Real>>, Option<DMatrix<Real>>) {
        let t = self.elastic_terms(z, gradient, hessian);
        let projection = if hessian { self.spd_projection(z).1 } else { None };
        let h = t.hessian.map(|mut h| {
            if let Some(c) = &projection {
                h += c;
            }
            h
        });
        (t.energy, t.gradient, h)
    }

    /// Energy, gradient and the exact Hessian (its SPD projection separately:
    /// [`Body::spd_projection`]), so Newton can try the exact Hessian first: where
    /// M/h² + K is positive definite as a whole (most steps, even with some points compressed
    /// past their convexity), the exact Newton step converges quadratically; the projected
    /// one only linearly.
    ///
    /// Per point (in parallel, fixed partitions): F_p, ψ, S_p = v_p P(F_p), G_p = v_p ∂²ψ/∂F².
    /// Then with A = \[A_p\]_p (4K × 3P, see [`Subspace`]): gradient block r = A · [S_p row r]_p,
    /// one GEMM; Hessian block (r, t) = Σ_p A_p G_p^{rt} A_pᵀ = M_t · Aᵀ with
    /// M_t = [A_p G_p^{rt}]_p, three GEMMs (r ≥ t, mirrored). That is the Kronecker structure
    /// of B_p = I₃ ⊗ A_pᵀ: no 9 × 12K matrix is ever formed.
    pub fn elastic_terms(&self, z: &DVector<Real>, gradient: bool, hessian: bool) -> ElasticTerms {
        let s = &self.space;
        let (n4, dim) = (s.block(), s.dim());
        let np = s.rest.len();
        let zs = z.as_slice();
        // Per point: energy; S_p (9, row-major 3P × 3 overall: [(3p+s)*3 + r] = v P[r][s]);
        // M columns (3 × 6·4K: rows 0..3·4K are M_0, then 2·4K of M_1, then 4K of M_2).
        let rows_m = 6 * n4;
        let mut energies = vec![0.0; np];
        let mut stress = vec![0.0; if gradient { 9 * np } else { 0 }];
        // Every entry is overwritten below, so a kept buffer needs no clearing. A caller on
        // another thread holding it (never in the solver) just gets a fresh one.
        let mut kept = self.scratch.try_lock().ok();
        let mut fresh = Vec::new();
        let buffer: &mut Vec<f32> = kept.as_deref_mut().unwrap_or(&mut fresh);
        // Grown, never shrunk: a gradient-only call between two Hessians must not make the
        // next one zero 10 MB again.
        let need = if hessian { 3 * rows_m * np } else { 0 };
        if buffer.len() < need {
            buffer.resize(need, 0.0);
        }
        let m = &mut buffer[..need];
        let chunk = PARTITION;
        let parts = np.div_ceil(chunk);
        type Chunk<'a> = (usize, (&'a mut [Real], (&'a mut [Real], &'a mut [f32])));
        let d_all = displacement_gradients(s, zs);
        let work = |(part, (e, (st, mm))): Chunk<'_>| {
            for (j, ej) in e.iter_mut().enumerate() {
                let p = part * chunk + j;
                let ap = s.a_p(p);
                let d: [[Real; 3]; 3] =
                    std::array::from_fn(|r| std::array::from_fn(|c| d_all[r * 3 * np + 3 * p + c]));
                let mut f = d;
                (0..3).for_each(|r| f[r][r] += 1.0);
                let v = s.volumes[p];
                let material = self.point_materials.as_ref().map_or(&self.material, |m| &m[p]);
                *ej = v * material.energy_of_displacement_gradient(&d);
                if gradient {
                    let pk = material.stress(&f);
                    let sp = &mut st[9 * j..9 * j + 9];
                    for r in 0..3 {
                        for c in 0..3 {
                            sp[3 * c + r] = v * pk[r][c];
                        }
                    }
                }
                if hessian {
                    let g = material.hessian(&f);
                    point_columns(ap, &g, v, n4, &mut mm[3 * rows_m * j..3 * rows_m * (j + 1)]);
                }
            }
        };
        let stress_chunk = if gradient { 9 * chunk } else { 1 };
        let m_chunk = if hessian { 3 * rows_m * chunk } else { 1 };
        // Empty buffers still need one (empty) chunk per partition to zip with.
        let mut empty_s: Vec<Vec<Real>> = Vec::new();
        let mut empty_m: Vec<Vec<f32>> = Vec::new();
        let st_chunks: Vec<&mut [Real]> = if gradient {
            stress.chunks_mut(stress_chunk).collect()
        } else {
            empty_s.resize(parts, Vec::new());
            empty_s.iter_mut().map(|v| v.as_mut_slice()).collect()
        };
        let m_chunks: Vec<&mut [f32]> = if hessian {
            m.chunks_mut(m_chunk).collect()
        } else {
            empty_m.resize(parts, Vec::new());
            empty_m.iter_mut().map(|v| v.as_mut_slice()).collect()
        };
        if hessian || gradient {
            energies
                .par_chunks_mut(chunk)
                .zip(st_chunks.into_par_iter().zip(m_chunks.into_par_iter()))
                .enumerate()
                .for_each(work);
        } else {
            // After the GEMM above, a point's energy is a few dozen flops: less than waking
            // the thread pool costs (the stress, measured, is worth two threads).
            energies
                .chunks_mut(chunk)
                .zip(st_chunks.into_iter().zip(m_chunks))
                .enumerate()
                .for_each(work);
        }
        // Summed in point order: the same bits whatever the thread count.
        let energy: Real = energies.iter().sum();
        let gradient = gradient.then(|| {
            let mut g = DVector::zeros(dim);
            let a_all = faer::MatRef::from_column_major_slice(&s.a, n4, 3 * np);
            let dst = faer::MatMut::from_column_major_slice_mut(g.as_mut_slice(), n4, 3);
            let rhs = faer::MatRef::from_row_major_slice(&stress, 3 * np, 3);
            faer::linalg::matmul::matmul(
                dst,
                faer::Accum::Replace,
                a_all,
                rhs,
                1.0,
                // One thread: 9·4K·P multiply-adds are too few to split, and a split sum
                // would make the bits depend on the thread count.
                faer::Par::Seq,
            );
            g
        });
        let hessian_exact = hessian.then(|| lower_gemm(m, &s.a32, np, n4));
        ElasticTerms { energy, gradient, hessian: hessian_exact }
    }

    /// What the per-point SPD projection adds to the exact elastic Hessian at `z`:
    /// Σ_p B_pᵀ v_p (Π_SPD(H_p) − H_p) B_p (PSD), over the points whose Hessian has negative
    /// eigenvalues, and how many they are (`None` when none). Newton asks for it only when
    /// the system is not positive definite with the exact Hessian, so the SVD per point is
    /// not paid in the common case.
    pub fn spd_projection(&self, z: &DVector<Real>) -> (usize, Option<DMatrix<Real>>) {
        let s = &self.space;
        let n4 = s.block();
        let zs = z.as_slice();
        let fixes: Vec<(usize, Mat9)> = (0..s.rest.len())
            .into_par_iter()
            .with_min_len(PARTITION)
            .filter_map(|p| {
                let f = crate::subspace::deformation_gradient(s.a_p(p), zs, n4);
                let material = self.point_materials.as_ref().map_or(&self.material, |m| &m[p]);
                let v = s.volumes[p];
                spd_correction_isotropic(&material.hessian(&f), &f)
                    .map(|c| (p, c.map(|row| row.map(|x| x * v))))
            })
            .collect();
        if fixes.is_empty() {
            return (0, None);
        }
        let rows_m = 6 * n4;
        let count = fixes.len();
        let mut mc = vec![0.0; 3 * rows_m * count];
        let mut ac = vec![0.0; 3 * n4 * count];
        for (j, (p, c)) in fixes.iter().enumerate() {
            point_columns(s.a_p(*p), c, 1.0, n4, &mut mc[3 * rows_m * j..3 * rows_m * (j + 1)]);
            ac[3 * n4 * j..3 * n4 * (j + 1)].copy_from_slice(&s.a32[3 * n4 * p..3 * n4 * (p + 1)]);
        }
        (count, Some(lower_gemm(&mc, &ac, count, n4)))
    }

    /// Kinetic energy ½ żᵀ M ż, J.
    pub fn kinetic(&self) -> Real {
        0.5 * self.space.mass_inner(&self.zdot, &self.zdot)
    }

    /// Lowest coordinate of the surface along `axis`, m.
    pub fn surface_min(&self, axis: usize) -> Real {
        let mut x = Vec::new();
        self.space.surface_positions(&self.z, &mut x);
        x.iter().map(|p| p[axis]).fold(Real::INFINITY, Real::min)
    }

    /// World positions of the contact points at the current state.
    pub fn contact_positions(&self) -> Vec<nalgebra::Vector3<Real>> {
        self.space.contact_positions(&self.z)
    }
}

/// Every cubature point's displacement gradient D_p = Zmat A_p at once, as one GEMM
/// A_allᵀ Zmatᵀ (3P × 4K by 4K × 3): D_p\[r\]\[c\] at `[r · 3P + 3p + c]`. On one
/// thread it makes the energy pass as fast as nine 4K-long dot products per point were on
/// two (`bench kernels`, m = 16: 0.13 ms, where the dot products took 0.31 on one thread),
/// so an energy-only pass stays on the calling thread.
fn displacement_gradients(s: &Subspace, zs: &[Real]) -> Vec<Real> {
    let (n4, np) = (s.block(), s.rest.len());
    let mut d_all = vec![0.0; 9 * np];
    faer::linalg::matmul::matmul(
        faer::MatMut::from_column_major_slice_mut(&mut d_all, 3 * np, 3),
        faer::Accum::Replace,
        faer::MatRef::from_column_major_slice(&s.a, n4, 3 * np).transpose(),
        faer::MatRef::from_column_major_slice(zs, n4, 3),
        1.0,
        // One thread: its bits do not depend on the thread count, and 9 · 4K · P
        // multiply-adds are too few to split.
        faer::Par::Seq,
    );
    d_all
}

/// [`Body::elastic_terms`]' result.
#[derive(Debug, Clone)]
pub struct ElasticTerms {
    /// Σ_p v_p ψ(F_p), J.
    pub energy: Real,
    /// ∂E/∂z, when asked for.
    pub gradient: Option<DVector<Real>>,
    /// The exact ∂²E/∂z², when asked for (the SPD projection: [`Body::spd_projection`]).
    pub hessian: Option<DMatrix<Real>>,
}

/// Writes one point's three columns of M (see [`Body::elastic_terms`]): block (r, t),
/// column u is (A_p G^{rt})[·, u] scaled by `v`, at row offset off(t) + (r − t)·4K.
fn point_columns(ap: &[Real], g: &Mat9, v: Real, n4: usize, cols: &mut [f32]) {
    let rows_m = 6 * n4;
    let (a0, a1, a2) = (&ap[..n4], &ap[n4..2 * n4], &ap[2 * n4..3 * n4]);
    for t in 0..3 {
        let off = [0, 3 * n4, 5 * n4][t];
        for r in t..3 {
            for u in 0..3 {
                let col = &mut cols[u * rows_m + off + (r - t) * n4..][..n4];
                let c = [0, 1, 2].map(|s_| v * g[3 * r + s_][3 * t + u]);
                for a in 0..n4 {
                    col[a] = (a0[a] * c[0] + a1[a] * c[1] + a2[a] * c[2]) as f32;
                }
            }
        }
    }
}

/// Σ_p B_pᵀ G_p B_p from the M columns of `points` points and their A_p (column-major
/// 4K × 3 each, side by side): the lower block triangle by GEMM, then mirrored.
///
/// In f32, twice the SIMD lanes of f64: the Hessian only sets Newton's direction, while
/// the gradient, the energy and so the solution Newton converges to stay f64 (a relative
/// Hessian error δ turns quadratic convergence into a contraction by about δ per step).
fn lower_gemm(m: &[f32], a: &[f32], points: usize, n4: usize) -> DMatrix<Real> {
    let (dim, rows_m) = (3 * n4, 6 * n4);
    let mut h = vec![0.0f32; dim * dim];
    {
        let a_all = faer::MatRef::from_column_major_slice(a, n4, 3 * points);
        let mm = faer::MatRef::from_column_major_slice(m, rows_m, 3 * points);
        let par = points * 18 * n4 * n4 > 2_000_000;
        let block = |cols: &mut [f32], t: usize| {
            use faer::linalg::matmul::triangular::{BlockStructure, matmul as tri};
            let mut v = faer::MatMut::from_column_major_slice_mut(cols, dim, n4);
            let off = [0, 3 * n4, 5 * n4][t];
            // The diagonal block (t, t) is symmetric: its lower triangle only.
            tri(
                v.as_mut().submatrix_mut(t * n4, 0, n4, n4),
                BlockStructure::TriangularLower,
                faer::Accum::Replace,
                mm.subrows(off, n4),
                BlockStructure::Rectangular,
                a_all.transpose(),
                BlockStructure::Rectangular,
                1.0,
                faer::Par::Seq,
            );
            let below = (2 - t) * n4;
            if below > 0 {
                faer::linalg::matmul::matmul(
                    v.submatrix_mut((t + 1) * n4, 0, below, n4),
                    faer::Accum::Replace,
                    mm.subrows(off + n4, below),
                    a_all.transpose(),
                    1.0,
                    faer::Par::Seq,
                );
            }
        };
        // Column block t = 0 (half a diagonal block + two) and t = 1, 2 (half + one, half)
        // are nearly equal work: one GEMM chain per core.
        let (first, rest) = h.split_at_mut(n4 * dim);
        let (second, third) = rest.split_at_mut(n4 * dim);
        let mut other = || {
            block(second, 1);
            block(third, 2);
        };
        if par {
            rayon::join(|| block(first, 0), other);
        } else {
            block(first, 0);
            other();
        }
    }
    // Only the lower triangle was filled: mirror it up.
    DMatrix::from_fn(dim, dim, |r, c| {
        let (r, c) = if r >= c { (r, c) } else { (c, r) };
        Real::from(h[c * dim + r])
    })
}
