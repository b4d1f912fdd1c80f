//! Bake-time changes of a body's basis, applied to the [`physskin_geom::BakedObject`]
//! before the simulator's maps are built: analytic polynomial columns beside the learned
//! ones (`polynomial.rs`), the shape's Laplacian eigenfunctions (`spectral.rs`, with its
//! point buckets in `node_grid.rs`), and boundary conditions in the basis (`clamp.rs`).
//! All keep the bake contract: K columns with values and exact gradients at every
//! cubature point and surface vertex.

mod clamp;
mod node_grid;
mod polynomial;
mod spectral;

pub use clamp::{Clamp, ClampRamp, ClampSpec, RampShape, clamp_basis};
pub use polynomial::{
    monomial_exponents, polynomial_columns, rigid_column_only, with_polynomial_columns,
};
pub use spectral::{MAX_SPECTRAL_COLUMNS, SpectralFields, with_spectral_columns};

use crate::Real;

/// An orthonormal set of functions sampled at the cubature points, each with its
/// coefficients over the functions it was built from, grown by Gram–Schmidt (twice, for
/// round-off) in a volume inner product. The analytic columns (polynomial, spectral) are
/// built so, and evaluated anywhere through their coefficients.
pub(crate) struct Orthonormal<F: Fn(&[Real], &[Real]) -> Real> {
    inner: F,
    /// The accepted functions' values at the cubature points.
    pub values: Vec<Vec<Real>>,
    /// Their coefficients over the source functions.
    pub coefficients: Vec<Vec<Real>>,
}

impl<F: Fn(&[Real], &[Real]) -> Real> Orthonormal<F> {
    pub fn new(inner: F) -> Self {
        Orthonormal { inner, values: Vec::new(), coefficients: Vec::new() }
    }

    /// Adds source function `v` (coefficients `c`) made orthonormal to the set, unless
    /// less than `tolerance` of its norm is left outside the set's span; true if added.
    pub fn push(&mut self, mut v: Vec<Real>, mut c: Vec<Real>, tolerance: Real) -> bool {
        let start = (self.inner)(&v, &v).sqrt();
        for _ in 0..2 {
            for (u, cu) in self.values.iter().zip(&self.coefficients) {
                let proj = (self.inner)(&v, u);
                v.iter_mut().zip(u).for_each(|(a, b)| *a -= proj * b);
                c.iter_mut().zip(cu).for_each(|(a, b)| *a -= proj * b);
            }
        }
        let norm = (self.inner)(&v, &v).sqrt();
        if !(norm > tolerance * start) {
            return false;
        }
        v.iter_mut().for_each(|a| *a /= norm);
        c.iter_mut().for_each(|a| *a /= norm);
        self.values.push(v);
        self.coefficients.push(c);
        true
    }
}
