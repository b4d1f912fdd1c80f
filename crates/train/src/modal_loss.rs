//! L_modal: the subspace's lowest free-vibration eigenvalues, the quantity the modal measure
//! judges. The elastic loss rewards fields that are soft on average over random z; this one
//! rewards subspaces that contain the softest deformations, which is what makes a body bend
//! as FEM does.
//!
//! The subspace is the one the runtime simulates: the learned columns, the monomials of the
//! hybrid basis (`loss.modal_degree`, physskin-sim's `basis::polynomial`) and the rigid
//! column. At rest, linear elasticity's energy of z is ½ zᵀKz and its kinetic energy ½ zᵀMz,
//! both quadratic, with K = Σ_n B_nᵀ C B_n and M = Σ_n I₃ ⊗ s_n s_nᵀ over the step's points
//! (s_n = W(X_n) ⊗ [X_n; 1]). The Rayleigh–Ritz eigenvalues λ_i of (K, M) are upper bounds
//! of the shape's own (the subspace is a Ritz space), so lowering them is moving towards
//! FEM, never past it (up to the points' quadrature).
//!
//! burn has no differentiable eigensolver, and none is needed: the eigenvectors v_i are
//! solved on the host in f64 from the step's values, and the graph evaluates the Rayleigh
//! quotients vᵢᵀK(θ)vᵢ / vᵢᵀM(θ)vᵢ at those fixed vᵢ. At an eigenvector the quotient's
//! gradient in θ is the eigenvalue's (Hellmann–Feynman: the v-derivative vanishes there), so
//! L_modal = w · mean_i ln λ_i has the exact gradient of the mean log eigenvalue, for one
//! network forward. The log makes it invariant to the shape's size and the material's E.

use burn::prelude::*;
use burn::tensor::TensorData;
use nalgebra::{DMatrix, SymmetricEigen};
use physskin_model::SkinningDecoder;
use physskin_sim::monomial_exponents;

use crate::LossConfig;
use crate::loss::{
    Columns, LossPoints, centre_maps, identity_brns, lame, probe_weights, rigid_value,
};

/// Rigid-body modes of a free body, skipped before the compared ones (linear elasticity's
/// infinitesimal rotations and translations have zero energy exactly).
const RIGID_MODES: usize = 6;

/// With the spectral fields in the subspace, a disjoint part of the shape (an assembly's)
/// gets its own affine handle, so its six rigid modes join the body's at (nearly) zero
/// energy, and the log would chase them towards −∞. Eigenvalues below this fraction of the
/// lowest non-rigid one of the subspace without the fields are skipped as rigid too, as
/// FEM's mesh of the parts has them. Measured, as fractions of that eigenvalue: the three
/// parts of `shape_0049_assembly` give 12 such modes at 1e-11 to 4e-4 and then 12.2; the
/// softest real mode the fields free, the cup `shape_0084_csg`'s floppy part, is at 0.15.
const NEAR_RIGID: f64 = 1e-2;

/// M's eigenvalues below this fraction of its largest are round-off: those directions of
/// z move no point (dependent columns) and are left out of the eigenproblem.
const MASS_NULL_FRACTION: f64 = 1e-10;

/// The monomials of `degree` at `points` (`[R, 3]`, the normalised frame), scaled to the
/// rigid column's size over `n` points so that M stays well conditioned; `[R, P]`.
fn monomial_columns(points: Tensor<2>, degree: usize, n: usize) -> Option<Tensor<2>> {
    let [r, _] = points.dims();
    let axis = |d: usize| points.clone().narrow(1, d, 1);
    let columns: Vec<Tensor<2>> = monomial_exponents(degree)
        .into_iter()
        .map(|e| {
            let mut v = Tensor::<2>::ones([r, 1], &points.device());
            for (d, &k) in e.iter().enumerate() {
                for _ in 0..k {
                    v = v * axis(d);
                }
            }
            v.mul_scalar(rigid_value(n))
        })
        .collect();
    (!columns.is_empty()).then(|| Tensor::cat(columns, 1))
}

/// The subspace's per-point maps at the N centres: A_n (`[N, 4K, 3]`, z ↦ ∇u) and s_n
/// (`[N, 4K]`, z ↦ u), K = learned + monomial + fixed + rigid columns, and which columns
/// are the fixed fields (`LossPoints::fixed`).
struct SubspaceMaps {
    a: Tensor<3>,
    s: Tensor<2>,
    fixed: std::ops::Range<usize>,
}

fn subspace_maps(
    decoder: &SkinningDecoder,
    latents: Tensor<3>,
    points: &LossPoints,
    columns: Columns,
    degree: usize,
    prefix: Option<usize>,
) -> SubspaceMaps {
    let n = points.n;
    let learned = probe_weights(decoder, latents, points.probe.clone(), n, columns, prefix);
    let monomials = monomial_columns(points.probe.clone(), degree, n);
    let before = learned.dims()[1] + monomials.as_ref().map_or(0, |m| m.dims()[1]);
    let fixed = before..before + points.fixed.as_ref().map_or(0, |f| f.dims()[1]);
    let analytic = [monomials, points.fixed.clone()];
    let w =
        Tensor::cat(std::iter::once(learned).chain(analytic.into_iter().flatten()).collect(), 1);
    let (wk, a) = centre_maps(w, points);
    let [_, k] = wk.dims();
    let xh = Tensor::cat(vec![points.centers(), Tensor::ones([n, 1], &wk.device())], 1);
    let s = (wk.unsqueeze_dim::<3>(2) * xh.unsqueeze_dim::<3>(1)).reshape([n, 4 * k]);
    SubspaceMaps { a, s, fixed }
}

/// The eigenvalue below which a mode counts as rigid ([`NEAR_RIGID`] × the lowest non-rigid
/// one of the subspace without the `fixed` columns); 0 without fixed columns, or when that
/// subspace cannot be solved.
fn rigid_floor(
    a: &[f64],
    s: &[f64],
    (n, k4): (usize, usize),
    lame: (f64, f64),
    fixed: &std::ops::Range<usize>,
) -> f64 {
    if fixed.is_empty() {
        return 0.0;
    }
    let kept: Vec<usize> = (0..k4).filter(|c| !fixed.contains(&(c / 4))).collect();
    let k4_kept = kept.len();
    let a_kept: Vec<f64> = (0..n)
        .flat_map(|p| kept.iter().flat_map(move |&c| (0..3).map(move |d| (p * k4 + c) * 3 + d)))
        .map(|i| a[i])
        .collect();
    let s_kept: Vec<f64> = (0..n).flat_map(|p| kept.iter().map(move |&c| s[p * k4 + c])).collect();
    lowest_modes(&a_kept, &s_kept, (n, k4_kept), lame, (0.0, 1))
        .map_or(0.0, |(values, _)| NEAR_RIGID * values[0])
}

fn host(t: Tensor<2>) -> Vec<f64> {
    let v = t.into_data().convert::<f32>().try_into_vec::<f32>().unwrap_or_default();
    v.into_iter().map(f64::from).collect()
}

/// K of linear elasticity at rest, `3·4K` square (z index r · 4K + c), from A (`[N, 4K, 3]`
/// row-major): with ∇u_rs = z_r · a_s (z_r row r of Zmat, a_s = A[n, :, s]),
/// zᵀKz = Σ_n 2μ ε:ε + λ tr² = 2 Σ_n ψ_LE gives the blocks
/// K_rs = δ_rs μ Σ_t G_tt + μ G_sr + λ G_rs with the Grams G_st = Σ_n a_s a_tᵀ: one GEMM of
/// the N × 3·4K matrix [a_0 a_1 a_2] with itself.
fn rest_stiffness(a: &[f64], n: usize, k4: usize, (mu, lambda): (f64, f64)) -> DMatrix<f64> {
    let columns = DMatrix::from_fn(n, 3 * k4, |p, j| a[(p * k4 + j % k4) * 3 + j / k4]);
    let g = columns.tr_mul(&columns);
    let block = |s: usize, t: usize, i: usize, j: usize| g[(s * k4 + i, t * k4 + j)];
    DMatrix::from_fn(3 * k4, 3 * k4, |row, col| {
        let (r, i, s, j) = (row / k4, row % k4, col / k4, col % k4);
        let diagonal =
            if r == s { mu * (0..3).map(|t| block(t, t, i, j)).sum::<f64>() } else { 0.0 };
        diagonal + mu * block(s, r, i, j) + lambda * block(r, s, i, j)
    })
}

/// The `modes` lowest eigenpairs of (K, M) after the rigid ones (the six lowest, and any
/// other below `floor`), from the maps' values, in f64: the eigenvalues and the eigenvectors
/// as Zmat rows (`3 × 4K` each, row r at r · 4K), M-unit. `None` when the values are not
/// finite or the subspace has too few coordinates.
fn lowest_modes(
    a: &[f64],
    s: &[f64],
    (n, k4): (usize, usize),
    (mu, lambda): (f64, f64),
    (floor, modes): (f64, usize),
) -> Option<(Vec<f64>, Vec<Vec<f64>>)> {
    if !a.iter().chain(s).all(|v| v.is_finite()) {
        return None;
    }
    let dim = 3 * k4;
    let k = rest_stiffness(a, n, k4, (mu, lambda));
    // M = I₃ ⊗ SᵀS; its per-row block's eigenvectors, scaled to unit mass, are the
    // coordinates of the reduced problem.
    let sm = DMatrix::from_row_slice(n, k4, s);
    let me = SymmetricEigen::new(sm.tr_mul(&sm));
    let top = me.eigenvalues.iter().copied().fold(0.0, f64::max);
    let keep: Vec<usize> =
        (0..k4).filter(|&i| me.eigenvalues[i] > MASS_NULL_FRACTION * top).collect();
    let q = keep.len();
    if 3 * q < RIGID_MODES + modes {
        return None;
    }
    let mut t = DMatrix::<f64>::zeros(dim, 3 * q);
    for r in 0..3 {
        for (j, &i) in keep.iter().enumerate() {
            let scale = 1.0 / me.eigenvalues[i].sqrt();
            for c in 0..k4 {
                t[(r * k4 + c, r * q + j)] = me.eigenvectors[(c, i)] * scale;
            }
        }
    }
    let reduced = t.tr_mul(&(k * &t));
    let reduced = (&reduced + reduced.transpose()) * 0.5;
    let eig = SymmetricEigen::new(reduced);
    let mut order: Vec<usize> = (0..3 * q).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let below = order.iter().filter(|&&i| eig.eigenvalues[i] < floor).count();
    let rigid = below.max(RIGID_MODES);
    let chosen = order.get(rigid..rigid + modes)?;
    let values = chosen.iter().map(|&i| eig.eigenvalues[i]).collect::<Vec<_>>();
    let vectors = chosen
        .iter()
        .map(|&i| (&t * eig.eigenvectors.column(i)).iter().copied().collect())
        .collect();
    values.iter().all(|v| v.is_finite() && *v > 0.0).then_some((values, vectors))
}

/// L_modal = w · mean_i ln λ_i over the `loss.modal_modes` lowest non-rigid Rayleigh–Ritz
/// eigenvalues of the step's subspace (module docs); NaN, so that the step is skipped,
/// when they cannot be solved (non-finite values, too few coordinates).
///
/// # Shapes
/// - latents: `[1, K, width]` (frozen encoder output), output: `[1]`
pub fn prefix_modal_loss(
    decoder: &SkinningDecoder,
    latents: Tensor<3>,
    points: &LossPoints,
    loss: &LossConfig,
    prefix: Option<usize>,
) -> Tensor<1> {
    let n = points.n;
    let maps =
        subspace_maps(decoder, latents, points, Columns::of(loss), loss.modal_degree, prefix);
    let [_, k4, _] = maps.a.dims();
    let device = maps.s.device();
    let modes = loss.modal_modes;
    let (mu, lambda) = lame(loss);
    let a_values = host(maps.a.clone().reshape([n * k4, 3]));
    let a2 = maps.a.swap_dims(0, 1).reshape([k4, 3 * n]);
    let s_values = host(maps.s.clone());
    let floor = rigid_floor(&a_values, &s_values, (n, k4), (mu, lambda), &maps.fixed);
    let solved = lowest_modes(&a_values, &s_values, (n, k4), (mu, lambda), (floor, modes));
    let Some((_, vectors)) = solved else {
        return Tensor::<1>::from_floats([f32::NAN], &device);
    };
    let z: Vec<f32> = vectors.iter().flatten().map(|&v| v as f32).collect();
    let z = Tensor::<2>::from_data(TensorData::new(z, [3 * modes, k4]), &device);
    // ∇u[b, r, n, s] and u[b, r, n] of each eigenvector.
    let g = z.clone().matmul(a2).reshape([modes, 3, n, 3]);
    let eps = (g.clone() + g.clone().swap_dims(1, 3)).mul_scalar(0.5);
    let trace = (g * identity_brns(&device)).sum_dim(3).sum_dim(1).reshape([modes, n]);
    let eps_sq = eps.powi_scalar(2).sum_dim(3).sum_dim(1).reshape([modes, n]);
    let stiffness = (eps_sq.mul_scalar(2.0 * mu) + trace.powi_scalar(2).mul_scalar(lambda))
        .sum_dim(1)
        .reshape([modes]);
    let u = z.matmul(maps.s.transpose()).reshape([modes, 3 * n]);
    let mass = u.powi_scalar(2).sum_dim(1).reshape([modes]);
    (stiffness.log() - mass.log()).mean().mul_scalar(loss.modal_weight)
}

/// The `modes` lowest non-rigid eigenvalues λ_i of the subspace at `points`, for
/// validation and tests (no graph is kept); `None` where [`prefix_modal_loss`] gives NaN.
pub(crate) fn subspace_eigenvalues(
    decoder: &SkinningDecoder,
    latents: Tensor<3>,
    points: &LossPoints,
    loss: &LossConfig,
) -> Option<Vec<f64>> {
    let n = points.n;
    let maps = subspace_maps(decoder, latents, points, Columns::of(loss), loss.modal_degree, None);
    let [_, k4, _] = maps.a.dims();
    let a = host(maps.a.reshape([n * k4, 3]));
    let s = host(maps.s);
    let floor = rigid_floor(&a, &s, (n, k4), lame(loss), &maps.fixed);
    lowest_modes(&a, &s, (n, k4), lame(loss), (floor, loss.modal_modes)).map(|(v, _)| v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::optim::{GradientsParams, SgdConfig};
    use physskin_sim::SpectralFields;

    use crate::flatten_gradients;
    use crate::loss::tests::tiny_field;

    /// Cell centres of a `counts` grid over the box of half-sides `half`.
    fn grid(half: [f64; 3], counts: [usize; 3]) -> Vec<[f64; 3]> {
        let mut out = Vec::new();
        for i in 0..counts[0] {
            for j in 0..counts[1] {
                for k in 0..counts[2] {
                    let at = |d: usize, t: usize| {
                        half[d] * (2.0 * (t as f64 + 0.5) / counts[d] as f64 - 1.0)
                    };
                    out.push([at(0, i), at(1, j), at(2, k)]);
                }
            }
        }
        out
    }

    /// Euler–Bernoulli, a second method for the host assembly of K and M: the subspace of
    /// the degree-2 monomials (and the rigid column) moves points by every polynomial of
    /// degree 3, so a free slender beam's lowest bending field in it is w = x² − ⟨x²⟩ (the
    /// cubic is odd, the free-free mode even), with u_x = −z w'. Its Rayleigh quotient is
    /// E ⟨z²⟩ ⟨w''²⟩ / (⟨w²⟩ + ⟨z² w'²⟩) (ν = 0, the last term the rotary inertia), twice
    /// (the two bending planes). The means ⟨·⟩ are over the same grid points, whose
    /// midpoint rule takes ⟨z²⟩ (1/n)² below h²/12 with n cells across: 60 E h² / L⁴ less
    /// 2.8 % at n = 6. Shear lowers it by about (E/G)(h/L)², 0.08 % here.
    #[test]
    fn a_polynomial_beam_bends_as_euler_bernoulli_says() {
        let (length, h, e) = (1.0, 0.02, 1e3);
        let points = grid([length / 2.0, h / 2.0, h / 2.0], [60, 6, 6]);
        let exps = monomial_exponents(2);
        let k = exps.len() + 1;
        let k4 = 4 * k;
        let n = points.len();
        let (mut a, mut s) = (vec![0.0; n * k4 * 3], vec![0.0; n * k4]);
        for (p, x) in points.iter().enumerate() {
            let xh = [x[0], x[1], x[2], 1.0];
            // Values and gradients of the monomials, then the constant (rigid) column.
            let pow = |v: f64, m: usize| if m == 0 { 1.0 } else { v.powi(m as i32) };
            let mut w = Vec::new();
            let mut g = Vec::new();
            for ex in &exps {
                w.push((0..3).map(|d| pow(x[d], ex[d])).product::<f64>());
                g.push(std::array::from_fn::<f64, 3, _>(|d| {
                    if ex[d] == 0 {
                        return 0.0;
                    }
                    let rest: f64 = (0..3).filter(|&o| o != d).map(|o| pow(x[o], ex[o])).product();
                    ex[d] as f64 * pow(x[d], ex[d] - 1) * rest
                }));
            }
            w.push(1.0);
            g.push([0.0; 3]);
            for i in 0..k {
                for c in 0..4 {
                    s[p * k4 + 4 * i + c] = w[i] * xh[c];
                    for sd in 0..3 {
                        let identity = if c == sd { w[i] } else { 0.0 };
                        a[(p * k4 + 4 * i + c) * 3 + sd] = identity + g[i][sd] * xh[c];
                    }
                }
            }
        }
        let (values, vectors) = lowest_modes(&a, &s, (n, k4), (e / 2.0, 0.0), (0.0, 2)).unwrap();
        let mean = |f: &dyn Fn(&[f64; 3]) -> f64| points.iter().map(f).sum::<f64>() / n as f64;
        let (x2, z2) = (mean(&|p| p[0] * p[0]), mean(&|p| p[2] * p[2]));
        let w2 = mean(&|p| (p[0] * p[0] - x2).powi(2));
        let rotary = mean(&|p| (2.0 * p[0] * p[2]).powi(2));
        let want = e * z2 * 4.0 / (w2 + rotary);
        assert!((want / (60.0 * e * h * h / length.powi(4)) - 0.972).abs() < 0.002, "{want}");
        for v in &values {
            assert!((v / want - 1.0).abs() < 2e-3, "λ = {v}, Euler–Bernoulli with w = x²: {want}");
        }
        // The vectors are M-unit: Σ_n |u_n|² = 1.
        for v in &vectors {
            let mass: f64 = (0..n)
                .map(|p| {
                    (0..3)
                        .map(|r| {
                            (0..k4).map(|c| v[r * k4 + c] * s[p * k4 + c]).sum::<f64>().powi(2)
                        })
                        .sum::<f64>()
                })
                .sum();
            assert!((mass - 1.0).abs() < 1e-9, "vᵀMv = {mass}");
        }
    }

    /// The Gram form of K equals the one built row by row from the strains: √(2μ) ε_rs for
    /// the nine (r, s) and √λ tr ∇u per point, K = Σ rowsᵀ rows.
    #[test]
    fn the_gram_stiffness_is_the_strain_rows_one() {
        let (n, k4, mu, lambda) = (7, 8, 0.7f64, 1.9f64);
        let a: Vec<f64> = (0..n * k4 * 3).map(|i| ((i * 37 % 23) as f64 - 11.0) / 7.0).collect();
        let dim = 3 * k4;
        let mut y = DMatrix::<f64>::zeros(10 * n, dim);
        let (sm, sl) = ((2.0 * mu).sqrt(), lambda.sqrt());
        for p in 0..n {
            let at = |c: usize, s: usize| a[(p * k4 + c) * 3 + s];
            for r in 0..3 {
                for sc in 0..3 {
                    for c in 0..k4 {
                        y[(10 * p + 3 * r + sc, r * k4 + c)] += 0.5 * sm * at(c, sc);
                        y[(10 * p + 3 * r + sc, sc * k4 + c)] += 0.5 * sm * at(c, r);
                    }
                }
                for c in 0..k4 {
                    y[(10 * p + 9, r * k4 + c)] += sl * at(c, r);
                }
            }
        }
        let want = y.tr_mul(&y);
        let got = rest_stiffness(&a, n, k4, (mu, lambda));
        assert!(
            (&got - &want).abs().max() <= 1e-12 * want.abs().max(),
            "{}",
            (&got - &want).abs().max()
        );
    }

    /// Points of an irregular slab, so that no two modes are degenerate.
    fn slab_points() -> Vec<[f32; 3]> {
        (0..300)
            .map(|i| {
                let t = i as f32;
                [
                    0.9 * ((t * 0.618).fract() * 2.0 - 1.0),
                    0.4 * ((t * 0.414).fract() * 2.0 - 1.0),
                    0.15 * ((t * 0.732).fract() * 2.0 - 1.0),
                ]
            })
            .collect()
    }

    /// Rayleigh–Ritz depends on the span only: normalised and orthonormalised columns (one
    /// span) give the same eigenvalues, and the loss is the weight times their mean log.
    #[test]
    fn the_eigenvalues_are_those_of_the_span() {
        let device = physskin_testkit::test_device();
        let (field, code) = tiny_field(4, 5, &device);
        let lp = LossPoints::new(&slab_points(), 1e-3, &device);
        let normal = LossConfig { modal_loss: true, modal_weight: 2.0, ..LossConfig::default() };
        let ortho = LossConfig { orthonormalize_columns: true, ..normal.clone() };
        let a = subspace_eigenvalues(&field.decoder, code.clone(), &lp, &normal).unwrap();
        let b = subspace_eigenvalues(&field.decoder, code.clone(), &lp, &ortho).unwrap();
        assert_eq!(a.len(), 6);
        for (x, y) in a.iter().zip(&b) {
            assert!((x / y - 1.0).abs() < 2e-3, "{a:?} against {b:?}");
        }
        assert!(a.windows(2).all(|w| w[0] <= w[1]) && a[0] > 0.0, "{a:?}");
        let want = 2.0 * a.iter().map(|v| v.ln()).sum::<f64>() / 6.0;
        let got =
            prefix_modal_loss(&field.decoder, code, &lp, &normal, None).into_scalar::<f32>() as f64;
        assert!((got - want).abs() < 1e-3 * want.abs().max(1.0), "{got} against {want}");
    }

    /// The shape's spectral fields as fixed columns. On one slab they enlarge a Ritz space,
    /// so no eigenvalue rises and the lowest falls. On two slabs far apart they give each
    /// slab its own handle: the second slab's six rigid modes (near zero energy, which the
    /// log would chase towards −∞) are skipped with the body's, and without that skip they
    /// would be the "lowest" modes.
    #[test]
    fn spectral_fields_lower_the_eigenvalues_and_a_parts_rigid_modes_are_skipped() {
        let device = physskin_testkit::test_device();
        let (field, code) = tiny_field(4, 5, &device);
        let loss = LossConfig { modal_loss: true, ..LossConfig::default() };
        let with = |points: &[[f32; 3]], fields: Option<&SpectralFields>| {
            LossPoints::with_fields(points, 1e-3, fields, &device)
        };
        let eigenvalues = |lp: &LossPoints| {
            subspace_eigenvalues(&field.decoder, code.clone(), lp, &loss).unwrap()
        };
        let nodes = |points: &[[f32; 3]]| -> Vec<[f64; 3]> {
            points.iter().map(|p| p.map(f64::from)).collect()
        };

        let slab = slab_points();
        let fields = SpectralFields::of_cubature(&nodes(&slab), 4);
        let without = eigenvalues(&with(&slab, None));
        let spectral = eigenvalues(&with(&slab, Some(&fields)));
        for (a, b) in without.iter().zip(&spectral) {
            assert!(*b <= a * (1.0 + 1e-4), "with the fields {spectral:?}, without {without:?}");
        }
        assert!(spectral[0] < 0.99 * without[0], "{spectral:?} against {without:?}");

        let apart: Vec<[f32; 3]> = slab
            .iter()
            .flat_map(|p| [[p[0] - 1.7, p[1], p[2]], [p[0] + 1.7, p[1], p[2]]])
            .collect();
        let fields = SpectralFields::of_cubature(&nodes(&apart), 4);
        let smooth = eigenvalues(&with(&apart, None));
        let lp = with(&apart, Some(&fields));
        let split = eigenvalues(&lp);
        assert!(split.iter().all(|v| v.is_finite() && *v > 1e-2 * smooth[0]), "{split:?}");
        // The same subspace with only the body's six rigid modes skipped.
        let maps = subspace_maps(&field.decoder, code.clone(), &lp, Columns::of(&loss), 2, None);
        let [_, k4, _] = maps.a.dims();
        let (a, s) = (host(maps.a.reshape([lp.n * k4, 3])), host(maps.s));
        let (unskipped, _) = lowest_modes(&a, &s, (lp.n, k4), lame(&loss), (0.0, 6)).unwrap();
        assert!(unskipped[0] < 1e-4 * smooth[0], "{unskipped:?} against {smooth:?}");
    }

    /// Hellmann–Feynman: the graph's gradient (eigenvectors held fixed) is the gradient of
    /// the mean log eigenvalue. A small step −η g changes the loss, recomputed with fresh
    /// eigenvectors, by −η |g|² to first order.
    #[test]
    fn the_gradient_is_the_eigenvalues_gradient() {
        let device = physskin_testkit::test_device().autodiff();
        let (field, code) = tiny_field(3, 11, &device);
        let code = code.detach();
        let lp = LossPoints::new(&slab_points(), 1e-3, &device);
        let loss = LossConfig { modal_loss: true, modal_degree: 1, ..LossConfig::default() };
        let decoder = field.decoder;
        let value = |d: &SkinningDecoder| {
            prefix_modal_loss(d, code.clone(), &lp, &loss, None).into_scalar::<f32>() as f64
        };
        let l = prefix_modal_loss(&decoder, code.clone(), &lp, &loss, None);
        let grads = GradientsParams::from_grads(l.backward(), &decoder);
        let (flat, _) = flatten_gradients(&decoder, &grads);
        let g2: f64 = flat.iter().map(|&v| (v as f64).powi(2)).sum();
        assert!(g2 > 0.0 && g2.is_finite(), "|g|² = {g2}");
        let before = value(&decoder);
        let eta = 1e-3 / g2.sqrt();
        let mut sgd = SgdConfig::new().init();
        let stepped = sgd.step(eta, decoder.clone(), grads);
        let after = value(&stepped);
        let predicted = -eta * g2;
        assert!(
            ((after - before) / predicted - 1.0).abs() < 0.2,
            "Δ = {} against −η|g|² = {predicted}",
            after - before
        );
    }
}
