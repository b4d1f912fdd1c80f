//! Shape-aware columns: the lowest eigenfunctions of a graph Laplacian over the cubature
//! points, beside the learned and polynomial columns.
//!
//! Smooth global columns (a network's, monomials) cannot let one part of a shape move
//! against another where the two meet only through a thin neck or a thin wall, nor let
//! disjoint parts move apart: their lowest free-body frequency then comes out several
//! times FEM's. The Laplacian's low eigenfunctions are exactly the fields that change
//! little inside a part and fast across its narrow connections (the Cheeger cut), and
//! are indicators of disconnected parts, so a column w = f(X) gives each such part its
//! own affine handle.
//!
//! The graph: the cubature points X_p (at most [`MAX_NODES`] of them, farthest-point
//! sampled), with self-tuning affinities a_pq = exp(−|X_p − X_q|² / (σ_p σ_q)) (σ_p the
//! distance to the 7th neighbour, so uneven spacing does not matter) cut at
//! |X_p − X_q|² < 9 σ_p σ_q, and the random-walk eigenproblem L f = λ D f (Shi–Malik).
//!
//! Between the points a field is the moving least squares fit of the node values by a
//! linear function, weighted by Wendland's C² kernels of radius 2 σ_p, so W and ∇W
//! everywhere come from one smooth function with exact gradients, and a linear field is
//! reproduced exactly. Shepard's weighted mean has flat spots at the nodes, exactly where
//! the cubature samples it: on its own points a ball rang 5 % below the analytic
//! frequency, which no Ritz space can do.
//!
//! The fields are orthonormalised (Gram–Schmidt, twice) against every column already
//! there and each other in the cubature's volume inner product, and scaled to the rigid
//! column's norm as the polynomials are; a field the others already span is left out.

use faer::{Mat, Side};
use nalgebra::{Matrix4, Vector4};
use physskin_geom::BakedObject;
use rayon::prelude::*;

use super::Orthonormal;
use super::node_grid::NodeGrid;
use crate::Real;

/// The most fields a bake or a training run may ask for (each column adds 12 unknowns to
/// an object's Newton system); every flag and key that sets them is checked against it.
pub const MAX_SPECTRAL_COLUMNS: usize = 32;

/// σ_p is the distance to this neighbour (the self-tuning scale).
const SCALE_NEIGHBOUR: usize = 7;
/// Affinities are cut where |X_p − X_q|² ≥ this × σ_p σ_q (e⁻⁹ ≈ 1e-4).
const AFFINITY_CUT: Real = 9.0;
/// The kernel's radius at node p, × σ_p: wide enough for the moving least squares to see
/// every direction, narrow enough that a gap of two node spacings separates two parts.
const KERNEL_RADIUS: Real = 2.0;
/// At most this many graph nodes (a farthest-point subset of a larger cubature): the
/// eigenproblem is dense, O(n³) in time and O(n²) in memory (2,000 nodes: 32 MB, about
/// 1 s here).
const MAX_NODES: usize = 2000;
/// The moving least squares' ridge on the slopes, × Σ φ_q (a plate one node thick).
const RIDGE: Real = 1e-6;
/// A field whose part outside the earlier columns' span is below this fraction of its
/// norm is left out.
const DEPENDENT: Real = 1e-3;

/// The `count` lowest non-constant Laplacian eigenfunctions of the cubature points, as
/// smooth fields with exact gradients (module docs). The bake inserts them as columns;
/// training's L_modal puts the same fields in its subspace, so that refinement trains the
/// learned columns for what the fields and the monomials lack.
#[derive(Debug, Clone)]
pub struct SpectralFields {
    nodes: Vec<[Real; 3]>,
    /// Wendland radius per node.
    radius: Vec<Real>,
    /// Per node, the fields' values (row-major: nodes × count).
    values: Vec<Real>,
    count: usize,
    grid: NodeGrid,
}

impl SpectralFields {
    /// The fields of `nodes` (at least `count + 2` distinct points; else none).
    pub fn new(nodes: &[[Real; 3]], count: usize) -> SpectralFields {
        let n = nodes.len();
        let count = if n >= count + 2 && n > SCALE_NEIGHBOUR { count } else { 0 };
        let sigma = local_scales(nodes);
        let values =
            if count == 0 { Vec::new() } else { lowest_eigenvectors(nodes, &sigma, count) };
        let radius: Vec<Real> = sigma.iter().map(|s| KERNEL_RADIUS * s).collect();
        let grid = NodeGrid::new(nodes, radius.iter().copied().fold(0.0, Real::max));
        SpectralFields { nodes: nodes.to_vec(), radius, values, count, grid }
    }

    /// The fields of a cubature's `points`: of all of them up to `MAX_NODES` (2,000), else of a
    /// farthest-point subset of that many (the eigenproblem is dense).
    pub fn of_cubature(points: &[[Real; 3]], count: usize) -> SpectralFields {
        if points.len() > MAX_NODES {
            let nodes: Vec<[Real; 3]> =
                farthest_points(points, MAX_NODES).into_iter().map(|i| points[i]).collect();
            SpectralFields::new(&nodes, count)
        } else {
            SpectralFields::new(points, count)
        }
    }

    /// Fields per point.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Every field's value at each of `points`, row-major (points × [`Self::count`]), in
    /// parallel.
    pub fn values_at(&self, points: &[[Real; 3]]) -> Vec<Real> {
        let rows: Vec<Vec<Real>> = points.par_iter().map(|x| self.eval(x).0).collect();
        rows.concat()
    }

    /// Every field's value and gradient at `x`: moving least squares (module docs).
    pub fn eval(&self, x: &[Real; 3]) -> (Vec<Real>, Vec<[Real; 3]>) {
        let c = self.count;
        // The nodes whose kernels hold x: index, φ, ∇φ, X_q − x.
        let mut near: Vec<(usize, Real, [Real; 3], [Real; 3])> = Vec::with_capacity(64);
        let mut reach: Real = 0.0;
        self.grid.visit(x, |p| {
            let d: [Real; 3] = std::array::from_fn(|k| x[k] - self.nodes[p][k]);
            let r2 = d.iter().map(|v| v * v).sum::<Real>();
            let h = self.radius[p];
            if r2 >= h * h {
                return;
            }
            let t = r2.sqrt() / h;
            // Wendland C²: (1 − t)⁴ (4t + 1); its gradient −20 (1 − t)³ d / h².
            let phi = (1.0 - t).powi(4) * (4.0 * t + 1.0);
            let g = -20.0 * (1.0 - t).powi(3) / (h * h);
            reach = reach.max(h);
            near.push((p, phi, std::array::from_fn(|k| g * d[k]), d.map(|v| -v)));
        });
        // Outside every kernel (or no fit there): the nearest node's value, flat. Rare, so
        // a scan of all the nodes.
        let flat = || {
            let p = (0..self.nodes.len())
                .min_by(|&a, &b| dist2(&self.nodes[a], x).total_cmp(&dist2(&self.nodes[b], x)))
                .unwrap_or(0);
            (self.values[p * c..(p + 1) * c].to_vec(), vec![[0.0; 3]; c])
        };
        if near.is_empty() {
            return flat();
        }
        // Basis p_q = [1, (X_q − x) / reach], x held fixed: f(x) = a₀ and
        // ∇f = a_{1..3} / reach + Σ_q ∇φ_q e_q (gᵀ p_q), with a = A⁻¹ Σ φ_q f_q p_q,
        // e_q = f_q − p_qᵀ a and g = A⁻¹ e₀ (the derivative of A⁻¹ b at fixed basis).
        let basis: Vec<Vector4<Real>> = near
            .iter()
            .map(|(_, _, _, y)| Vector4::new(1.0, y[0] / reach, y[1] / reach, y[2] / reach))
            .collect();
        let mut a = Matrix4::<Real>::zeros();
        for (&(_, phi, _, _), b) in near.iter().zip(&basis) {
            a += phi * b * b.transpose();
        }
        // A plate one node thick has no spread across it: a little ridge there leaves
        // that slope at zero instead of failing.
        let ridge = RIDGE * a[(0, 0)];
        for k in 1..4 {
            a[(k, k)] += ridge;
        }
        let dsum: [Real; 3] =
            std::array::from_fn(|k| near.iter().map(|(_, _, dphi, _)| dphi[k]).sum());
        let Some(chol) = a.cholesky() else {
            return flat();
        };
        let g = chol.solve(&Vector4::new(1.0, 0.0, 0.0, 0.0));
        let (mut f, mut df) = (vec![0.0; c], vec![[0.0; 3]; c]);
        for j in 0..c {
            let mut rhs = Vector4::<Real>::zeros();
            for (&(p, phi, _, _), b) in near.iter().zip(&basis) {
                rhs += phi * self.values[p * c + j] * b;
            }
            let coef = chol.solve(&rhs);
            f[j] = coef[0];
            // The ridge follows Σ φ_q, so it has a derivative of its own.
            let slope_g: Real = (1..4).map(|k| g[k] * coef[k]).sum();
            let mut grad: [Real; 3] =
                std::array::from_fn(|k| coef[1 + k] / reach - RIDGE * dsum[k] * slope_g);
            for (&(p, _, dphi, _), b) in near.iter().zip(&basis) {
                let e = self.values[p * c + j] - b.dot(&coef);
                let w = e * g.dot(b);
                for k in 0..3 {
                    grad[k] += dphi[k] * w;
                }
            }
            df[j] = grad;
        }
        (f, df)
    }
}

/// σ_p: the distance from each node to its [`SCALE_NEIGHBOUR`]-th nearest other node
/// (floored at 1e-9 of the point set's extent, for repeated points).
fn local_scales(nodes: &[[Real; 3]]) -> Vec<Real> {
    let k = SCALE_NEIGHBOUR.min(nodes.len().saturating_sub(1)).max(1);
    let extent = (0..3)
        .map(|d| {
            let (lo, hi) = nodes
                .iter()
                .fold((Real::INFINITY, Real::NEG_INFINITY), |a, x| (a.0.min(x[d]), a.1.max(x[d])));
            hi - lo
        })
        .fold(0.0, Real::max);
    let floor = 1e-9 * extent.max(1e-300);
    nodes
        .par_iter()
        .enumerate()
        .map(|(p, x)| {
            let mut d2: Vec<Real> = nodes
                .iter()
                .enumerate()
                .filter(|&(q, _)| q != p)
                .map(|(_, y)| dist2(x, y))
                .collect();
            if d2.is_empty() {
                return floor;
            }
            let i = (k - 1).min(d2.len() - 1);
            let (_, v, _) = d2.select_nth_unstable_by(i, Real::total_cmp);
            v.sqrt().max(floor)
        })
        .collect()
}

/// The `count` eigenvectors of L f = λ D f after the lowest (nodes × count, row-major),
/// each scaled to unit mean square.
fn lowest_eigenvectors(nodes: &[[Real; 3]], sigma: &[Real], count: usize) -> Vec<Real> {
    let n = nodes.len();
    let rows: Vec<Vec<Real>> = (0..n)
        .into_par_iter()
        .map(|p| {
            (0..n)
                .map(|q| {
                    let s = sigma[p] * sigma[q];
                    let r2 = dist2(&nodes[p], &nodes[q]);
                    if q == p || r2 >= AFFINITY_CUT * s { 0.0 } else { (-r2 / s).exp() }
                })
                .collect()
        })
        .collect();
    // D^{-1/2} A D^{-1/2}: its largest eigenvectors u are the smallest of the normalised
    // Laplacian, and f = D^{-1/2} u solve L f = λ D f.
    let degree: Vec<Real> = rows.iter().map(|r| r.iter().sum::<Real>().max(1e-300)).collect();
    let inv_sqrt: Vec<Real> = degree.iter().map(|d| 1.0 / d.sqrt()).collect();
    let a = Mat::<Real>::from_fn(n, n, |p, q| inv_sqrt[p] * rows[p][q] * inv_sqrt[q]);
    let Ok(eig) = a.self_adjoint_eigen(Side::Lower) else { return vec![0.0; n * count] };
    let u = eig.U();
    let mut out = vec![0.0; n * count];
    for j in 0..count {
        // Nondecreasing order: the largest (the constant's) is last, then the next ones.
        let col = n - 2 - j;
        let f: Vec<Real> = (0..n).map(|p| u[(p, col)] * inv_sqrt[p]).collect();
        let rms = (f.iter().map(|v| v * v).sum::<Real>() / n as Real).sqrt().max(1e-300);
        for p in 0..n {
            out[p * count + j] = f[p] / rms;
        }
    }
    out
}

fn dist2(a: &[Real; 3], b: &[Real; 3]) -> Real {
    (0..3).map(|d| (a[d] - b[d]).powi(2)).sum()
}

/// `baked` with up to `count` Laplacian eigenfunctions of its cubature points inserted
/// before the rigid (last) column, orthonormalised against every column already there
/// (module docs). Fields the other columns already span are left out. 0 returns `baked`.
pub fn with_spectral_columns(baked: &BakedObject, count: usize) -> BakedObject {
    if count == 0 {
        return baked.clone();
    }
    let points: Vec<[Real; 3]> = baked.cubature.iter().map(|c| c.rest).collect();
    with_fields(baked, &SpectralFields::of_cubature(&points, count))
}

/// `k` of `points` by farthest-point sampling, from the first.
fn farthest_points(points: &[[Real; 3]], k: usize) -> Vec<usize> {
    let k = k.min(points.len());
    let mut chosen = Vec::with_capacity(k);
    let mut d2 = vec![Real::INFINITY; points.len()];
    let mut next = 0;
    while chosen.len() < k {
        chosen.push(next);
        let x = points[next];
        let mut best = (Real::NEG_INFINITY, 0);
        for (i, p) in points.iter().enumerate() {
            d2[i] = d2[i].min(dist2(&x, p));
            if d2[i] > best.0 {
                best = (d2[i], i);
            }
        }
        next = best.1;
    }
    chosen
}

/// `baked` with `fields` inserted before the rigid column, orthonormalised against the
/// other columns (module docs).
fn with_fields(baked: &BakedObject, fields: &SpectralFields) -> BakedObject {
    if fields.count() == 0 {
        return baked.clone();
    }
    let k = baked.columns;
    let volumes: Vec<Real> = baked.cubature.iter().map(|c| c.volume).collect();
    let inner = |a: &[Real], b: &[Real]| -> Real {
        a.iter().zip(b).zip(&volumes).map(|((x, y), v)| v * x * y).sum()
    };
    // The fields at every point at once (the one costly part, for 10⁵ vertices): the
    // cubature points first, then the surface vertices, as `map_columns_indexed` counts.
    let points: Vec<&[Real; 3]> =
        baked.cubature.iter().map(|c| &c.rest).chain(&baked.surface.rest).collect();
    let at: Vec<(Vec<Real>, Vec<[Real; 3]>)> = points.par_iter().map(|x| fields.eval(x)).collect();
    // Every vector as coefficients over [the K columns, the fields]: Gram–Schmidt of the
    // columns first (an orthonormal basis of their span), then of each field against it.
    let at_cubature: Vec<Vec<Real>> = baked
        .cubature
        .iter()
        .zip(&at)
        .map(|(c, (fw, _))| c.weights.iter().chain(fw).copied().collect())
        .collect();
    let total = k + fields.count();
    let column = |j: usize| -> Vec<Real> { at_cubature.iter().map(|r| r[j]).collect() };
    let mut set = Orthonormal::new(inner);
    let mut added = Vec::new();
    for j in 0..total {
        let mut c = vec![0.0; total];
        c[j] = 1.0;
        let tolerance = if j < k { 1e-10 } else { DEPENDENT };
        if set.push(column(j), c, tolerance) && j >= k {
            added.push(set.coefficients.last().cloned().unwrap_or_default());
        }
    }
    if added.is_empty() {
        return baked.clone();
    }
    // Scaled to the rigid column's norm, as the polynomial columns are.
    let rigid = baked.cubature[0].weights[k - 1];
    let scale = rigid.abs() * volumes.iter().sum::<Real>().sqrt();
    added.iter_mut().for_each(|c| c.iter_mut().for_each(|a| *a *= scale));
    let n = added.len();
    baked.map_columns_indexed(k + n, |i, _, w, g| {
        let (fw, fg) = &at[i];
        let mut weights = w[..k - 1].to_vec();
        let mut grads = if g.is_empty() { Vec::new() } else { g[..k - 1].to_vec() };
        for c in &added {
            let (cw, cf) = c.split_at(k);
            weights.push(dot(cw, w) + dot(cf, fw));
            if !g.is_empty() {
                grads.push(std::array::from_fn(|d| {
                    cw.iter().zip(g).map(|(a, gj)| a * gj[d]).sum::<Real>()
                        + cf.iter().zip(fg).map(|(a, gj)| a * gj[d]).sum::<Real>()
                }));
            }
        }
        weights.push(w[k - 1]);
        if !g.is_empty() {
            grads.push(g[k - 1]);
        }
        (weights, grads)
    })
}

fn dot(a: &[Real], b: &[Real]) -> Real {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_fixture::{assert_gradients_match, body_of, toy_bake};
    use crate::{rayleigh_ritz, with_polynomial_columns};
    use physskin_geom::{CubaturePoint, SurfaceBinding};

    /// Points on a grid of spacing `h` filling each box (lo, hi), with unit-volume cells.
    fn boxes(parts: &[([Real; 3], [Real; 3])], h: Real) -> BakedObject {
        let mut cubature = Vec::new();
        for (lo, hi) in parts {
            let n: [usize; 3] = std::array::from_fn(|d| ((hi[d] - lo[d]) / h).round() as usize);
            for i in 0..n[0] {
                for j in 0..n[1] {
                    for l in 0..n[2] {
                        let c = [i, j, l];
                        let x = std::array::from_fn(|d| lo[d] + (c[d] as Real + 0.5) * h);
                        cubature.push(CubaturePoint {
                            rest: x,
                            volume: h * h * h,
                            weights: vec![0.5],
                            weight_gradients: vec![[0.0; 3]],
                        });
                    }
                }
            }
        }
        let rest: Vec<[Real; 3]> = cubature.iter().step_by(7).map(|c| c.rest).collect();
        let weights = vec![0.5; rest.len()];
        BakedObject {
            columns: 1,
            cubature,
            surface: SurfaceBinding { rest, faces: vec![], weights, weight_gradients: vec![] },
            contact_vertices: vec![0],
        }
    }

    #[test]
    fn added_columns_are_orthonormal_to_all_others_with_exact_gradients() {
        let b = toy_bake();
        let s = with_spectral_columns(&b, 4);
        assert!(s.columns > b.columns && s.columns <= b.columns + 4, "{}", s.columns);
        assert!(s.check().is_ok());
        let k = s.columns;
        let gram = |i: usize, j: usize| -> Real {
            s.cubature.iter().map(|c| c.volume * c.weights[i] * c.weights[j]).sum()
        };
        let norm = gram(k - 1, k - 1);
        for i in b.columns - 1..k - 1 {
            for j in 0..k {
                let expected = if i == j { norm } else { 0.0 };
                assert!((gram(i, j) - expected).abs() < 1e-9 * norm, "({i}, {j}): {}", gram(i, j));
            }
        }
        // The fields' gradients against central differences of the fields themselves.
        let nodes: Vec<[Real; 3]> = b.cubature.iter().map(|c| c.rest).collect();
        let f = SpectralFields::new(&nodes, 3);
        for x in [[0.03, -0.07, 0.11], [0.0, 0.0, 0.0], [0.21, 0.2, -0.19]] {
            assert_gradients_match(|x| f.eval(&x), x, 1e-5);
        }
    }

    #[test]
    fn a_large_cubature_builds_its_graph_on_a_subset() {
        // 8,000 points: the graph takes MAX_NODES of them and the columns still come out
        // orthonormal over all of them.
        let b = boxes(&[([0.0; 3], [0.4, 0.2, 0.2])], 0.01);
        assert!(b.cubature.len() > MAX_NODES);
        let s = with_spectral_columns(&b, 4);
        assert_eq!(s.columns, 5);
        let gram = |i: usize, j: usize| -> Real {
            s.cubature.iter().map(|c| c.volume * c.weights[i] * c.weights[j]).sum()
        };
        let norm = gram(4, 4);
        for i in 0..4 {
            assert!((gram(i, i) / norm - 1.0).abs() < 1e-9 && gram(i, 4).abs() < 1e-9 * norm);
        }
    }

    #[test]
    fn a_point_outside_every_kernel_takes_its_nearest_node() {
        let b = boxes(&[([0.0; 3], [0.2; 3])], 0.025);
        let nodes: Vec<[Real; 3]> = b.cubature.iter().map(|c| c.rest).collect();
        let f = SpectralFields::new(&nodes, 2);
        // Far off a corner: the corner node's values, with no slope.
        let far = [-3.0, 0.1, 0.1];
        let p = (0..nodes.len())
            .min_by(|&a, &b| dist2(&nodes[a], &far).total_cmp(&dist2(&nodes[b], &far)))
            .unwrap();
        let (w, g) = f.eval(&far);
        assert_eq!(w, f.values[2 * p..2 * p + 2].to_vec());
        assert_eq!(g, vec![[0.0; 3]; 2]);
    }

    #[test]
    fn disjoint_parts_get_their_own_column() {
        // Two cubes 0.1 m apart: the indicator of one of them must be in the span of the
        // rigid column and the first added one.
        let b = boxes(&[([0.0; 3], [0.2; 3]), ([0.3, 0.0, 0.0], [0.5, 0.2, 0.2])], 0.025);
        let s = with_spectral_columns(&b, 1);
        assert_eq!(s.columns, 2);
        let ind: Vec<Real> = s.cubature.iter().map(|c| (c.rest[0] < 0.25) as u8 as Real).collect();
        let v: Vec<Real> = s.cubature.iter().map(|c| c.volume).collect();
        // Least squares of the indicator on the two (orthogonal) columns.
        let mut residual = ind.clone();
        for j in 0..2 {
            let w = |c: &CubaturePoint| c.weights[j];
            let num: Real =
                s.cubature.iter().zip(&v).zip(&ind).map(|((c, v), f)| v * f * w(c)).sum();
            let den: Real = s.cubature.iter().zip(&v).map(|(c, v)| v * w(c) * w(c)).sum();
            for (r, c) in residual.iter_mut().zip(&s.cubature) {
                *r -= num / den * w(c);
            }
        }
        let left: Real = residual.iter().zip(&v).map(|(r, v)| v * r * r).sum();
        let all: Real = ind.iter().zip(&v).map(|(r, v)| v * r * r).sum();
        assert!(left < 1e-2 * all, "{left} of {all} left outside the span");
    }

    /// A ball of radius 0.1 m on a grid of spacing `h`.
    fn ball(h: Real) -> BakedObject {
        let mut b = boxes(&[([-0.1; 3], [0.1; 3])], h);
        b.cubature.retain(|c| c.rest.iter().map(|v| v * v).sum::<Real>() < 0.01);
        b
    }

    #[test]
    fn a_ball_rings_alike_on_its_own_cubature_and_a_finer_one() {
        // The fields built on a coarse ball's points, integrated by those points and by a
        // 27× finer grid: the same frequency, at the analytic torsional ₀T₂ (ω a / c_s =
        // 2.501). Shepard's interpolant came out 5 % soft on its own points (flat spots at
        // the nodes, where the cubature samples it); the moving least squares does not.
        let f1 = |o: &BakedObject| rayleigh_ritz(&body_of(o, 1e5)).unwrap().elastic(6, 1)[0];
        let (coarse, dense) = (ball(0.2 / 12.0), ball(0.2 / 36.0));
        let nodes: Vec<[Real; 3]> = coarse.cubature.iter().map(|c| c.rest).collect();
        let fields = SpectralFields::new(&nodes, 8);
        let poly = with_polynomial_columns(&coarse, 2);
        let on_own = f1(&with_fields(&poly, &fields));
        let on_fine = f1(&with_fields(&with_polynomial_columns(&dense, 2), &fields));
        let cs = (1e5 / (2.0 * 1.4) / 1000.0_f64).sqrt();
        let analytic = 2.501 * cs / (2.0 * std::f64::consts::PI * 0.1);
        assert!(
            (on_own / on_fine - 1.0).abs() < 0.01,
            "{on_own} Hz on its points, {on_fine} finer"
        );
        assert!((on_fine / analytic - 1.0).abs() < 0.01, "{on_fine} Hz vs analytic {analytic}");
        assert!(f1(&poly) > 1.04 * analytic, "the monomials alone: {}", f1(&poly));
    }

    #[test]
    fn a_hinge_through_a_thin_neck_rings_far_lower() {
        // Two 0.2 m cubes joined by a 0.04 × 0.04 m neck 0.08 m long: the lowest mode bends
        // or twists the neck. Monomials of degree 2 cannot follow it; the fields can, and a
        // Ritz space with more columns can only go lower.
        let h = 0.02;
        let b = boxes(
            &[
                ([0.0; 3], [0.2; 3]),
                ([0.2, 0.08, 0.08], [0.28, 0.12, 0.12]),
                ([0.28, 0.0, 0.0], [0.48, 0.2, 0.2]),
            ],
            h,
        );
        let poly = with_polynomial_columns(&b, 2);
        let both = with_spectral_columns(&poly, 4);
        assert!(both.columns > poly.columns);
        let f1 = |o: &BakedObject| rayleigh_ritz(&body_of(o, 1e5)).unwrap().elastic(6, 1)[0];
        let (p, s) = (f1(&poly), f1(&both));
        assert!(s < 0.7 * p, "f1 {s} Hz with the fields against {p} Hz without");
    }
}
