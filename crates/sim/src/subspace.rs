//! The reduced kinematics of one body (PAPER.md §1): with the row-block layout of z
//! (crate docs), x_p = X_p + Zmat q_p and F_p = I + Zmat A_p, where
//! q_p = W(X_p) ⊗ [X_p; 1] (4K) and A_p = W(X_p) ⊗ [I₃; 0] + ∇W(X_p) ⊗ [X_p; 1] (4K × 3)
//! are precomputed once per bake.
//!
//! A_p is stored column-major (4K × 3, one column per s), the points side by side, so all
//! of them form one 4K × 3P matrix: the elastic gradient and Hessian are then GEMMs over it
//! (see `solver::body`), and deforming the surface is one GEMM Zmat · [q_v]_v.

use nalgebra::{DMatrix, DVector};
use physskin_geom::BakedObject;
use rayon::prelude::*;

use crate::Real;

/// Precomputed per-point maps and the reduced mass matrix of one body.
#[derive(Debug, Clone)]
pub struct Subspace {
    /// K columns (m learned + rigid).
    pub columns: usize,
    /// Cubature rest positions, m.
    pub rest: Vec<[Real; 3]>,
    /// Cubature volumes, m³.
    pub volumes: Vec<Real>,
    /// Cubature masses ρ v_p, kg.
    pub masses: Vec<Real>,
    /// q_p per cubature point, `[p][a]`, flattened (P × 4K).
    pub q: Vec<Real>,
    /// A_p per cubature point, `[p][s][a]`, flattened: column-major 4K × 3P.
    pub a: Vec<Real>,
    /// `a` in f32, for the Hessian's GEMM (see `solver::body`).
    pub a32: Vec<f32>,
    /// Contact point rest positions, m.
    pub contact_rest: Vec<[Real; 3]>,
    /// q at contact points (C × 4K).
    pub contact_q: Vec<Real>,
    /// Surface rest positions, m.
    pub surface_rest: Vec<[Real; 3]>,
    /// W at surface vertices (V × K). Their q = w ⊗ [x; 1] is never stored: at 4K values a
    /// vertex it would be 54 MB for a 100k-vertex mesh and make skinning memory-bound.
    pub surface_weights: Vec<Real>,
    /// `surface_weights` in f32, read by [`Subspace::surface_positions`]: skinning streams
    /// W once a frame, so its bytes are its cost (the sums stay f64).
    surface_weights32: Vec<f32>,
    /// Surface triangles (empty for point clouds and splats).
    pub surface_faces: Vec<[u32; 3]>,
    /// One 4K × 4K block of the reduced mass matrix Σ_p ρ v_p q_p q_pᵀ; the full matrix is
    /// this block repeated on the diagonal for the three rows of Zmat.
    pub mass_block: DMatrix<Real>,
    /// Total mass, kg.
    pub total_mass: Real,
    /// Largest bounding-box side of the rest surface, m (sets tolerances).
    pub size: Real,
    /// Area of the rest surface, m² (wind drag shares).
    pub surface_area: Real,
    /// Σ_p m_p q_p (4K): gravity and uniform forces are linear in z through it.
    mass_q: Vec<Real>,
    /// Σ_p m_p X_p, kg·m.
    moment: [Real; 3],
}

/// q = w ⊗ [x; 1], written into `out` (4K).
fn lift(w: &[Real], x: &[Real; 3], out: &mut [Real]) {
    for (i, wi) in w.iter().enumerate() {
        out[4 * i] = wi * x[0];
        out[4 * i + 1] = wi * x[1];
        out[4 * i + 2] = wi * x[2];
        out[4 * i + 3] = *wi;
    }
}

impl Subspace {
    /// Builds the maps from a checked bake and a density (kg/m³).
    pub fn new(baked: &BakedObject, density: Real) -> Subspace {
        Self::with_densities(baked, &vec![density; baked.cubature.len()])
    }

    /// Builds the maps with a density per cubature point (kg/m³), for objects whose
    /// material varies by region.
    pub fn with_densities(baked: &BakedObject, densities: &[Real]) -> Subspace {
        let k = baked.columns;
        let n4 = 4 * k;
        let np = baked.cubature.len();
        let mut q = vec![0.0; np * n4];
        let mut a = vec![0.0; np * n4 * 3];
        for (p, c) in baked.cubature.iter().enumerate() {
            lift(&c.weights, &c.rest, &mut q[p * n4..(p + 1) * n4]);
            let ap = &mut a[p * n4 * 3..(p + 1) * n4 * 3];
            for i in 0..k {
                let g = c.weight_gradients[i];
                let xh = [c.rest[0], c.rest[1], c.rest[2], 1.0];
                for cc in 0..4 {
                    for s in 0..3 {
                        let mut v = xh[cc] * g[s];
                        if cc == s {
                            v += c.weights[i];
                        }
                        ap[s * n4 + 4 * i + cc] = v;
                    }
                }
            }
        }
        let masses: Vec<Real> =
            baked.cubature.iter().zip(densities).map(|(c, d)| d * c.volume).collect();
        let mut mass_block = DMatrix::zeros(n4, n4);
        for p in 0..np {
            let qp = DVector::from_column_slice(&q[p * n4..(p + 1) * n4]);
            mass_block.ger(masses[p], &qp, &qp, 1.0);
        }
        let surface_rest = baked.surface.rest.clone();
        let contact_rest: Vec<[Real; 3]> =
            baked.contact_vertices.iter().map(|&v| surface_rest[v as usize]).collect();
        let mut contact_q = vec![0.0; contact_rest.len() * n4];
        for (j, &v) in baked.contact_vertices.iter().enumerate() {
            let v = v as usize;
            lift(
                &baked.surface.weights[v * k..(v + 1) * k],
                &surface_rest[v],
                &mut contact_q[j * n4..(j + 1) * n4],
            );
        }
        let (mut lo, mut hi) = ([Real::INFINITY; 3], [Real::NEG_INFINITY; 3]);
        for x in surface_rest.iter().chain(baked.cubature.iter().map(|c| &c.rest)) {
            for d in 0..3 {
                lo[d] = lo[d].min(x[d]);
                hi[d] = hi[d].max(x[d]);
            }
        }
        let size = (0..3).map(|d| hi[d] - lo[d]).fold(0.0, Real::max);
        let mut mass_q = vec![0.0; n4];
        let mut moment = [0.0; 3];
        for p in 0..np {
            for (acc, v) in mass_q.iter_mut().zip(&q[p * n4..(p + 1) * n4]) {
                *acc += masses[p] * v;
            }
            for d in 0..3 {
                moment[d] += masses[p] * baked.cubature[p].rest[d];
            }
        }
        let surface_area = baked
            .surface
            .faces
            .iter()
            .filter_map(|f| {
                let [a, b, c] = f.map(|i| surface_rest.get(i as usize).copied());
                let (a, b, c) = (a?, b?, c?);
                let u = nalgebra::Vector3::from(b) - nalgebra::Vector3::from(a);
                let v = nalgebra::Vector3::from(c) - nalgebra::Vector3::from(a);
                Some(0.5 * u.cross(&v).norm())
            })
            .sum();
        Subspace {
            columns: k,
            rest: baked.cubature.iter().map(|c| c.rest).collect(),
            volumes: baked.cubature.iter().map(|c| c.volume).collect(),
            total_mass: masses.iter().sum(),
            masses,
            q,
            a32: a.iter().map(|&x| x as f32).collect(),
            a,
            contact_rest,
            contact_q,
            surface_rest,
            surface_weights: baked.surface.weights.clone(),
            surface_weights32: baked.surface.weights.iter().map(|&w| w as f32).collect(),
            surface_faces: baked.surface.faces.clone(),
            mass_block,
            size,
            surface_area,
            mass_q,
            moment,
        }
    }

    /// Σ_p m_p q_p (4K).
    pub fn mass_weighted_q(&self) -> &[Real] {
        &self.mass_q
    }

    /// Σ_p m_p X_p, kg·m.
    pub fn first_moment(&self) -> nalgebra::Vector3<Real> {
        nalgebra::Vector3::from(self.moment)
    }

    /// Linear momentum Σ_p m_p ẋ_p of velocity `zdot`, kg·m/s.
    pub fn momentum(&self, zdot: &DVector<Real>) -> nalgebra::Vector3<Real> {
        let n4 = self.block();
        nalgebra::Vector3::from_fn(|r, _| dot(&zdot.as_slice()[r * n4..(r + 1) * n4], &self.mass_q))
    }

    /// 4K, the width of one row block of z.
    pub fn block(&self) -> usize {
        4 * self.columns
    }

    /// 12K, the dimension of z.
    pub fn dim(&self) -> usize {
        12 * self.columns
    }

    /// Deformation gradient of cubature point `p` at `z`.
    pub fn deformation_gradient(&self, p: usize, z: &DVector<Real>) -> [[Real; 3]; 3] {
        let n4 = self.block();
        deformation_gradient(&self.a[p * n4 * 3..(p + 1) * n4 * 3], z.as_slice(), n4)
    }

    /// A_p of cubature point `p`, column-major 4K × 3.
    pub fn a_p(&self, p: usize) -> &[Real] {
        let n4 = self.block();
        &self.a[p * n4 * 3..(p + 1) * n4 * 3]
    }

    /// x = X + Zmat q for one point given its rest position and q.
    pub fn map_point(&self, rest: &[Real; 3], q: &[Real], z: &DVector<Real>) -> [Real; 3] {
        let n4 = self.block();
        let zs = z.as_slice();
        std::array::from_fn(|r| rest[r] + dot(&zs[r * n4..(r + 1) * n4], q))
    }

    /// q of contact point `c` (4K).
    pub fn contact_q(&self, c: usize) -> &[Real] {
        let n4 = self.block();
        &self.contact_q[c * n4..(c + 1) * n4]
    }

    /// World position of contact point `c` at `z`, m.
    pub fn contact_position(&self, c: usize, z: &DVector<Real>) -> nalgebra::Vector3<Real> {
        nalgebra::Vector3::from(self.map_point(&self.contact_rest[c], self.contact_q(c), z))
    }

    /// World positions of every contact point at `z`, m: X_c + Zmat q_c for all c as one
    /// GEMM (C × 4K by 4K × 3, z's row blocks being Zmat's rows), where a loop of
    /// [`Subspace::contact_position`] is C × 3 dot products.
    pub fn contact_positions(&self, z: &DVector<Real>) -> Vec<nalgebra::Vector3<Real>> {
        let (n4, count) = (self.block(), self.contact_rest.len());
        let mut out = vec![0.0; 3 * count];
        if count > 0 {
            faer::linalg::matmul::matmul(
                faer::MatMut::from_column_major_slice_mut(&mut out, count, 3),
                faer::Accum::Replace,
                faer::MatRef::from_column_major_slice(&self.contact_q, n4, count).transpose(),
                faer::MatRef::from_column_major_slice(z.as_slice(), n4, 3),
                1.0,
                faer::Par::Seq,
            );
        }
        self.contact_rest
            .iter()
            .enumerate()
            .map(|(c, x)| {
                nalgebra::Vector3::new(
                    x[0] + out[c],
                    x[1] + out[count + c],
                    x[2] + out[2 * count + c],
                )
            })
            .collect()
    }

    /// Velocity of contact point `c` for reduced velocity `zdot`, m/s (ẋ = Żmat q).
    pub fn contact_velocity(&self, c: usize, zdot: &DVector<Real>) -> nalgebra::Vector3<Real> {
        nalgebra::Vector3::from(self.map_point(&[0.0; 3], self.contact_q(c), zdot))
    }

    /// Adds `scale` · M (the mass block on the three diagonal blocks) to `a` (12K × 12K).
    pub fn add_mass(&self, a: &mut DMatrix<Real>, scale: Real) {
        let n4 = self.block();
        for r in 0..3 {
            let mut block = a.view_mut((r * n4, r * n4), (n4, n4));
            block.zip_apply(&self.mass_block, |x, m| *x += scale * m);
        }
    }

    /// q of surface vertex `v` (4K).
    pub fn surface_q(&self, v: usize) -> Vec<Real> {
        let k = self.columns;
        let mut q = vec![0.0; 4 * k];
        lift(&self.surface_weights[v * k..(v + 1) * k], &self.surface_rest[v], &mut q);
        q
    }

    /// Deformed positions of all surface vertices into `out` (resized as needed), on every
    /// core: x = X + Σ_i w_i Z_i [X; 1] = X + Y [X; 1] with Y = Σ_i w_i Z_i (3 × 4) summed
    /// per vertex from W alone (K reads a vertex, not 4K).
    pub fn surface_positions(&self, z: &DVector<Real>, out: &mut Vec<[Real; 3]>) {
        let (k, n4) = (self.columns, self.block());
        let zs = z.as_slice();
        // Z_i as 12 contiguous values [r * 4 + c] per column i.
        let zt: Vec<[Real; 12]> =
            (0..k).map(|i| std::array::from_fn(|rc| zs[(rc / 4) * n4 + 4 * i + rc % 4])).collect();
        // Every entry is overwritten below: a buffer of the right length is not cleared
        // first (at 127k vertices that would be 3 MB more memory traffic a frame, where
        // skinning is bound by its memory traffic).
        out.resize(self.surface_rest.len(), [0.0; 3]);
        const CHUNK: usize = 2048;
        out.par_chunks_mut(CHUNK).enumerate().for_each(|(c, block)| {
            let first = c * CHUNK;
            let w = &self.surface_weights32[first * k..(first + block.len()) * k];
            skin(w, &zt, &self.surface_rest[first..first + block.len()], block);
        });
    }

    /// zᵀ M y with the block-diagonal reduced mass matrix.
    pub fn mass_inner(&self, x: &DVector<Real>, y: &DVector<Real>) -> Real {
        let my = self.mass_apply(y);
        crate::subspace::dot(x.as_slice(), my.as_slice())
    }

    /// M y: the mass block times y's three row blocks at once, one 4K × 4K × 3 GEMM (it
    /// runs several times per Newton iteration: Φ, step lengths, speeds, contact κ).
    pub fn mass_apply(&self, y: &DVector<Real>) -> DVector<Real> {
        let n4 = self.block();
        let mut out = DVector::zeros(self.dim());
        faer::linalg::matmul::matmul(
            faer::MatMut::from_column_major_slice_mut(out.as_mut_slice(), n4, 3),
            faer::Accum::Replace,
            faer::MatRef::from_column_major_slice(self.mass_block.as_slice(), n4, n4),
            faer::MatRef::from_column_major_slice(y.as_slice(), n4, 3),
            1.0,
            faer::Par::Seq,
        );
        out
    }
}

/// x = X + Y [X; 1] with Y = Σ_i w_i Z_i (3 × 4 row-major, Z_i = `zt[i]`) for each vertex
/// of `rest` (weights `w`, K per vertex). With AVX2 + FMA where the CPU has them (checked
/// at run time; the default x86-64 target compiles this loop for SSE2, half the width).
fn skin(w: &[f32], zt: &[[Real; 12]], rest: &[[Real; 3]], out: &mut [[Real; 3]]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU supports AVX2 and FMA, checked just above.
        return unsafe { skin_avx2(w, zt, rest, out) };
    }
    skin_portable(w, zt, rest, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn skin_avx2(w: &[f32], zt: &[[Real; 12]], rest: &[[Real; 3]], out: &mut [[Real; 3]]) {
    use std::arch::x86_64::{
        __m256d, _mm256_fmadd_pd, _mm256_loadu_pd, _mm256_set1_pd, _mm256_setzero_pd,
        _mm256_storeu_pd,
    };
    /// x = X + Y [X; 1] from Y's three rows in registers.
    #[target_feature(enable = "avx2,fma")]
    fn finish(rows: [__m256d; 3], r0: &[Real; 3]) -> [Real; 3] {
        let mut y = [[0.0; 4]; 3];
        for (yr, row) in y.iter_mut().zip(rows) {
            // SAFETY: each row of `y` holds 4 f64.
            unsafe { _mm256_storeu_pd(yr.as_mut_ptr(), row) };
        }
        std::array::from_fn(|r| {
            r0[r] + y[r][0] * r0[0] + y[r][1] * r0[1] + y[r][2] * r0[2] + y[r][3]
        })
    }
    let k = zt.len();
    // Two vertices at a time: one vertex's three FMA chains (one register per row of Y)
    // wait on the FMA latency, two vertices' six keep both FMA units busy, and each Z_i is
    // loaded once for both. Each vertex still sums its columns in order: the same bits.
    let pairs = out.len() / 2;
    for v in 0..pairs {
        let (i, j) = (2 * v, 2 * v + 1);
        let (wa, wb) = (&w[i * k..(i + 1) * k], &w[j * k..(j + 1) * k]);
        let mut acc = [_mm256_setzero_pd(); 6];
        for ((zi, &ai), &bi) in zt.iter().zip(wa).zip(wb) {
            let (sa, sb) = (_mm256_set1_pd(Real::from(ai)), _mm256_set1_pd(Real::from(bi)));
            // SAFETY: `zi` holds 12 f64, so 4-wide loads at 0, 4 and 8 stay inside it.
            let rows = unsafe {
                [
                    _mm256_loadu_pd(zi.as_ptr()),
                    _mm256_loadu_pd(zi.as_ptr().add(4)),
                    _mm256_loadu_pd(zi.as_ptr().add(8)),
                ]
            };
            for r in 0..3 {
                acc[r] = _mm256_fmadd_pd(sa, rows[r], acc[r]);
                acc[3 + r] = _mm256_fmadd_pd(sb, rows[r], acc[3 + r]);
            }
        }
        out[i] = finish([acc[0], acc[1], acc[2]], &rest[i]);
        out[j] = finish([acc[3], acc[4], acc[5]], &rest[j]);
    }
    if out.len() % 2 == 1 {
        let i = out.len() - 1;
        let mut acc = [_mm256_setzero_pd(); 3];
        for (zi, &wi) in zt.iter().zip(&w[i * k..(i + 1) * k]) {
            let s = _mm256_set1_pd(Real::from(wi));
            for (r, a) in acc.iter_mut().enumerate() {
                // SAFETY: as above, 4-wide loads at 0, 4 and 8 of 12 f64.
                *a = _mm256_fmadd_pd(s, unsafe { _mm256_loadu_pd(zi.as_ptr().add(4 * r)) }, *a);
            }
        }
        out[i] = finish(acc, &rest[i]);
    }
}

#[inline(always)]
fn skin_portable(w: &[f32], zt: &[[Real; 12]], rest: &[[Real; 3]], out: &mut [[Real; 3]]) {
    let k = zt.len();
    for ((x, r0), wv) in out.iter_mut().zip(rest).zip(w.chunks_exact(k)) {
        // One 4-wide accumulator per row of Y: each maps onto a single SIMD register.
        let (mut a, mut b, mut c) = ([0.0; 4], [0.0; 4], [0.0; 4]);
        for (wi, zi) in wv.iter().zip(zt) {
            let wi = Real::from(*wi);
            for l in 0..4 {
                a[l] += wi * zi[l];
                b[l] += wi * zi[4 + l];
                c[l] += wi * zi[8 + l];
            }
        }
        let row = |y: &[Real; 4], x0: Real| x0 + y[0] * r0[0] + y[1] * r0[1] + y[2] * r0[2] + y[3];
        *x = [row(&a, r0[0]), row(&b, r0[1]), row(&c, r0[2])];
    }
}

/// F = I + Zmat A_p for A_p column-major 4K × 3 and z in the row-block layout.
#[inline]
pub(crate) fn deformation_gradient(ap: &[Real], z: &[Real], n4: usize) -> [[Real; 3]; 3] {
    let mut f = displacement_gradient(ap, z, n4);
    for (r, row) in f.iter_mut().enumerate() {
        row[r] += 1.0;
    }
    f
}

/// D = F − I = Zmat A_p, without the identity (so small strains keep their digits).
#[inline]
pub(crate) fn displacement_gradient(ap: &[Real], z: &[Real], n4: usize) -> [[Real; 3]; 3] {
    std::array::from_fn(|r| {
        let zr = &z[r * n4..(r + 1) * n4];
        std::array::from_fn(|s| dot(zr, &ap[s * n4..(s + 1) * n4]))
    })
}

/// a · b with eight independent partial sums, so the compiler can keep them in two SIMD
/// registers (a single running sum is a serial chain it may not reorder).
#[inline]
pub(crate) fn dot(a: &[Real], b: &[Real]) -> Real {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..8 {
            acc[l] += x[l] * y[l];
        }
    }
    let mut s = ((acc[0] + acc[4]) + (acc[2] + acc[6])) + ((acc[1] + acc[5]) + (acc[3] + acc[7]));
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::test_fixture::toy_bake;
    use rand::{Rng, SeedableRng};

    #[test]
    fn zero_z_is_the_identity() {
        let s = Subspace::new(&toy_bake(), 1000.0);
        let z = DVector::zeros(s.dim());
        let mut out = Vec::new();
        s.surface_positions(&z, &mut out);
        assert_eq!(out, s.surface_rest);
        assert_eq!(
            s.deformation_gradient(7, &z),
            [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
        );
    }

    #[test]
    fn deformation_gradient_matches_finite_differences_of_the_map() {
        // F from A_p must equal ∂φ/∂X of φ(X) = X + Σ W_i(X) Z_i [X; 1] (the analytic field).
        let b = toy_bake();
        let s = Subspace::new(&b, 1000.0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let z = DVector::from_fn(s.dim(), |_, _| rng.random_range(-0.3..0.3));
        let phi = |x: [f64; 3]| {
            let w = [x[0] + 0.3 * x[1], x[1] * x[1] - 0.2 * x[2], (2.0 * x[2]).sin(), 0.5];
            let mut q = vec![0.0; 16];
            lift(&w, &x, &mut q);
            s.map_point(&x, &q, &z)
        };
        let p = 37;
        let x = b.cubature[p].rest;
        let f = s.deformation_gradient(p, &z);
        let h = 1e-6;
        for c in 0..3 {
            let (mut xp, mut xm) = (x, x);
            xp[c] += h;
            xm[c] -= h;
            let (a, bb) = (phi(xp), phi(xm));
            for r in 0..3 {
                let d = (a[r] - bb[r]) / (2.0 * h);
                assert!((d - f[r][c]).abs() < 1e-7, "F[{r}][{c}] {} vs {d}", f[r][c]);
            }
        }
    }

    #[test]
    fn contact_positions_in_one_gemm_equal_each_point_mapped_alone() {
        let s = Subspace::new(&toy_bake(), 1000.0);
        assert!(!s.contact_rest.is_empty());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let z = DVector::from_fn(s.dim(), |_, _| rng.random_range(-0.3..0.3));
        let all = s.contact_positions(&z);
        assert_eq!(all.len(), s.contact_rest.len());
        for (c, x) in all.iter().enumerate() {
            let one = s.contact_position(c, &z);
            assert!((x - one).norm() < 1e-13, "contact point {c}: {x} vs {one}");
        }
    }

    /// The kernel skinning two vertices at a time gives each vertex the bits it gets alone
    /// (the odd one out takes the single path), and both match the plain formula.
    #[test]
    fn skinning_two_at_a_time_matches_one_at_a_time_and_the_formula() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let k = 7;
        let zt: Vec<[Real; 12]> =
            (0..k).map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0))).collect();
        let n = 5;
        let w: Vec<f32> = (0..n * k).map(|_| rng.random_range(-1.0..1.0)).collect();
        let rest: Vec<[Real; 3]> =
            (0..n).map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0))).collect();
        let mut all = vec![[0.0; 3]; n];
        skin(&w, &zt, &rest, &mut all);
        for v in 0..n {
            let mut one = [[0.0; 3]];
            skin(&w[v * k..(v + 1) * k], &zt, &rest[v..v + 1], &mut one);
            assert_eq!(all[v], one[0], "vertex {v}");
            let x = rest[v];
            for r in 0..3 {
                let y = |c: usize| {
                    (0..k).map(|i| Real::from(w[v * k + i]) * zt[i][4 * r + c]).sum::<Real>()
                };
                let expected = x[r] + y(0) * x[0] + y(1) * x[1] + y(2) * x[2] + y(3);
                assert!((all[v][r] - expected).abs() < 1e-12, "vertex {v} row {r}");
            }
        }
    }

    #[test]
    fn mass_matrix_gives_total_mass_for_rigid_translation() {
        let s = Subspace::new(&toy_bake(), 1000.0);
        // Translation by t along x: the rigid column (0.5 everywhere) with Z_3[0][3] = t/0.5.
        let mut z = DVector::zeros(s.dim());
        z[15] = 2.0;
        let ke = s.mass_inner(&z, &z);
        assert!((ke - s.total_mass).abs() < 1e-9 * s.total_mass);
    }
}
