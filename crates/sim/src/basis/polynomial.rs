//! The hybrid basis: analytic low-order columns beside the learned ones. A learned field
//! that is too high-frequency makes the subspace too stiff in bending (its lowest free-beam
//! frequency 3× FEM's); the monomials ξ^a η^b ζ^c (1 ≤ a + b + c ≤ degree) of the object's
//! normalised frame always carry the smooth, low-order deformations. A monomial column w
//! moves points by w(X) Z [X; 1], so degree d with the rigid column spans every
//! displacement polynomial of degree d + 1.
//!
//! The columns are orthonormalised (modified Gram–Schmidt, twice) against the rigid column
//! and each other in the cubature's volume inner product ⟨f, g⟩ = Σ_p v_p f(X_p) g(X_p),
//! and scaled to the rigid column's norm, so the mass matrix stays well conditioned. Their
//! gradients are exact (no finite differences).

use physskin_geom::BakedObject;

use super::Orthonormal;
use crate::Real;

/// The exponents (a, b, c) of the monomials of degree 1 to `degree`, lowest degree first.
pub fn monomial_exponents(degree: usize) -> Vec<[usize; 3]> {
    let mut out = Vec::new();
    for total in 1..=degree {
        for a in (0..=total).rev() {
            for b in (0..=total - a).rev() {
                out.push([a, b, total - a - b]);
            }
        }
    }
    out
}

/// Number of columns degree `degree` adds: 3, 9, 19, 34 for degrees 1 to 4.
pub fn polynomial_columns(degree: usize) -> usize {
    monomial_exponents(degree).len()
}

/// The normalised frame ξ = (X − centre) / scale: the centre of the bounding box of the
/// cubature points and surface, and half its longest side (the bake's normalisation).
#[derive(Debug, Clone, Copy)]
struct Frame {
    centre: [Real; 3],
    scale: Real,
}

impl Frame {
    fn of(baked: &BakedObject) -> Frame {
        let (lo, hi) = baked.bounds();
        let scale = 0.5 * (0..3).map(|d| hi[d] - lo[d]).fold(0.0, Real::max);
        Frame { centre: std::array::from_fn(|d| 0.5 * (lo[d] + hi[d])), scale: scale.max(1e-300) }
    }

    /// Every monomial's value and gradient (1/m) at `x`.
    fn monomials(&self, exps: &[[usize; 3]], x: &[Real; 3]) -> (Vec<Real>, Vec<[Real; 3]>) {
        let xi: [Real; 3] = std::array::from_fn(|d| (x[d] - self.centre[d]) / self.scale);
        let pow = |v: Real, n: usize| if n == 0 { 1.0 } else { v.powi(n as i32) };
        let values = exps.iter().map(|e| (0..3).map(|d| pow(xi[d], e[d])).product()).collect();
        let grads = exps
            .iter()
            .map(|e| {
                std::array::from_fn(|d| {
                    if e[d] == 0 {
                        return 0.0;
                    }
                    let mut g = e[d] as Real * pow(xi[d], e[d] - 1) / self.scale;
                    for o in (0..3).filter(|&o| o != d) {
                        g *= pow(xi[o], e[o]);
                    }
                    g
                })
            })
            .collect();
        (values, grads)
    }
}

/// The added columns: orthonormal combinations of 1 and the monomials.
#[derive(Debug, Clone)]
struct Polynomials {
    frame: Frame,
    exps: Vec<[usize; 3]>,
    /// Per column, the coefficients of [1, monomials...], times the rigid column's norm.
    coefficients: Vec<Vec<Real>>,
}

impl Polynomials {
    /// Orthonormalises 1 and the monomials of `degree` over `baked`'s cubature (module docs).
    fn new(baked: &BakedObject, degree: usize) -> Polynomials {
        let exps = monomial_exponents(degree);
        let k = baked.columns;
        let frame = Frame::of(baked);
        let rigid = baked.cubature[0].weights[k - 1];
        let volumes: Vec<Real> = baked.cubature.iter().map(|c| c.volume).collect();
        let inner = |a: &[Real], b: &[Real]| -> Real {
            a.iter().zip(b).zip(&volumes).map(|((x, y), v)| v * x * y).sum()
        };
        let at_cubature: Vec<Vec<Real>> =
            baked.cubature.iter().map(|c| frame.monomials(&exps, &c.rest).0).collect();
        // φ_0 = 1, φ_j = monomial j.
        let phi = |j: usize| -> Vec<Real> {
            at_cubature.iter().map(|m| if j == 0 { 1.0 } else { m[j - 1] }).collect()
        };
        let total: Real = volumes.iter().sum();
        let mut set = Orthonormal::new(inner);
        for j in 0..=exps.len() {
            let mut c = vec![0.0; exps.len() + 1];
            c[j] = 1.0;
            set.push(phi(j), c, 1e-8);
        }
        let mut coefficients = set.coefficients;
        // Scaled to the rigid column's norm, so every column weighs alike in M.
        let scale = rigid.abs() * total.sqrt();
        coefficients.remove(0);
        coefficients.iter_mut().for_each(|c| c.iter_mut().for_each(|a| *a *= scale));
        Polynomials { frame, exps, coefficients }
    }

    fn len(&self) -> usize {
        self.coefficients.len()
    }

    /// The added columns' values and gradients (1/m) at `x`.
    fn eval(&self, x: &[Real; 3]) -> (Vec<Real>, Vec<[Real; 3]>) {
        let (m, g) = self.frame.monomials(&self.exps, x);
        let w = self.coefficients.iter().map(|c| c[0] + dot(&c[1..], &m)).collect();
        let grads = self
            .coefficients
            .iter()
            .map(|c| std::array::from_fn(|d| c[1..].iter().zip(&g).map(|(a, g)| a * g[d]).sum()))
            .collect();
        (w, grads)
    }
}

/// `baked` with the monomials up to `degree` inserted before the rigid (last) column,
/// orthonormalised as the module docs say. Monomials that are (numerically) a combination
/// of the earlier ones over the cubature points are left out. Degree 0 returns `baked`.
pub fn with_polynomial_columns(baked: &BakedObject, degree: usize) -> BakedObject {
    if degree == 0 || baked.cubature.is_empty() {
        return baked.clone();
    }
    let k = baked.columns;
    let poly = Polynomials::new(baked, degree);
    let n = poly.len();
    /// The rigid column stays last: the learned ones, then the polynomials, then it.
    fn insert<T: Copy>(row: &[T], extra: Vec<T>) -> Vec<T> {
        let Some((last, rest)) = row.split_last() else { return Vec::new() };
        let mut out = Vec::with_capacity(row.len() + extra.len());
        out.extend_from_slice(rest);
        out.extend(extra);
        out.push(*last);
        out
    }
    baked.map_columns(k + n, |x, w, g| {
        let (pw, pg) = poly.eval(x);
        (insert(w, pw), insert(g, pg))
    })
}

/// `baked` with only its rigid (last) column: the start of a polynomial-only basis, the
/// baseline that says what the learned columns add over monomials.
pub fn rigid_column_only(baked: &BakedObject) -> BakedObject {
    baked.map_columns(1, |_, w, g| {
        (
            w.last().map(|w| vec![*w]).unwrap_or_default(),
            g.last().map(|g| vec![*g]).unwrap_or_default(),
        )
    })
}

fn dot(a: &[Real], b: &[Real]) -> Real {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_fixture::{assert_gradients_match, toy_bake};

    #[test]
    fn counts_of_monomials() {
        assert_eq!((0..5).map(polynomial_columns).collect::<Vec<_>>(), vec![0, 3, 9, 19, 34]);
        assert!(monomial_exponents(2).iter().all(|e| (1..=2).contains(&e.iter().sum::<usize>())));
    }

    #[test]
    fn added_columns_are_orthonormal_to_the_rigid_one_with_exact_gradients() {
        let b = toy_bake();
        let h = with_polynomial_columns(&b, 2);
        assert_eq!(h.columns, b.columns + 9);
        assert!(h.check().is_ok());
        let k = h.columns;
        let rigid = b.cubature[0].weights[b.columns - 1];
        let gram = |i: usize, j: usize| -> Real {
            h.cubature.iter().map(|c| c.volume * c.weights[i] * c.weights[j]).sum()
        };
        let norm = gram(k - 1, k - 1);
        for i in b.columns - 1..k - 1 {
            for j in b.columns - 1..k {
                let expected = if i == j { norm } else { 0.0 };
                assert!((gram(i, j) - expected).abs() < 1e-9 * norm, "({i}, {j}): {}", gram(i, j));
            }
        }
        // The learned and rigid columns are untouched.
        for (c, o) in h.cubature.iter().zip(&b.cubature) {
            assert_eq!(c.weights[..b.columns - 1], o.weights[..b.columns - 1]);
            assert_eq!(c.weights[k - 1], rigid);
        }
        // Gradients against central differences of the columns themselves.
        let poly = Polynomials::new(&b, 2);
        assert_gradients_match(|x| poly.eval(&x), [0.05, -0.11, 0.17], 1e-6);
        // The bake carries the same gradients.
        let p = 17;
        let (w, g) = poly.eval(&h.cubature[p].rest);
        assert_eq!(h.cubature[p].weights[b.columns - 1..k - 1], w[..]);
        assert_eq!(h.cubature[p].weight_gradients[b.columns - 1..k - 1], g[..]);
    }

    #[test]
    fn degree_zero_changes_nothing_and_a_flat_direction_drops_its_monomials() {
        let b = toy_bake();
        assert_eq!(with_polynomial_columns(&b, 0), b);
        // Every cubature point at z = 0: the monomials in ζ vanish there and are dropped.
        let mut flat = b.clone();
        flat.cubature.iter_mut().for_each(|c| c.rest[2] = 0.0);
        flat.surface.rest.iter_mut().for_each(|x| x[2] = 0.0);
        let h = with_polynomial_columns(&flat, 2);
        // Degree ≤ 2 in (ξ, η) only: ξ, η, ξ², ξη, η².
        assert_eq!(h.columns, b.columns + 5);
    }
}
