//! Bake-time changes of a body's basis, applied to the [`physskin_geom::BakedObject`]
//! before the simulator's maps are built: analytic polynomial columns beside the learned
//! ones (`polynomial.rs`), and boundary conditions in the basis (`clamp.rs`). Both keep the
//! bake contract: K columns with values and exact gradients at every cubature point and
//! surface vertex.

mod clamp;
mod polynomial;

pub use clamp::{Clamp, ClampRamp, ClampSpec, RampShape, clamp_basis};
pub use polynomial::{
    monomial_exponents, polynomial_columns, rigid_column_only, with_polynomial_columns,
};
