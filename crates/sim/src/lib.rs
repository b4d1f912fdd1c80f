//! Subspace simulation for physskin (PAPER.md §1, §6): a body's deformation is
//! φ(X, z) = X + Σ_i W_i(X) Z_i [X; 1], integrated with implicit Euler in z (12K dims) by
//! Newton's method. Pure numerics on plain data from [`physskin_geom::BakedObject`].
//!
//! Layout of z used everywhere in this crate: `z[r * 4K + 4i + c] = Z_i[r][c]`, i.e. one
//! 4K-block per spatial row r, so F_p = I + Zmat A_p and x_p = X_p + Zmat q_p with
//! Zmat the 3 × 4K matrix of z.

mod basis;
mod effect;
mod material;
mod modal;
mod region;
mod solver;
mod spd;
mod subspace;
#[cfg(test)]
mod test_fixture;

pub use basis::{
    Clamp, ClampRamp, ClampSpec, MAX_SPECTRAL_COLUMNS, RampShape, SpectralFields, clamp_basis,
    monomial_exponents, polynomial_columns, rigid_column_only, with_polynomial_columns,
    with_spectral_columns,
};
pub use effect::{
    BodyContact, ContactCloud, ContactLaw, Effect, EffectTerms, Floor, Force, ForceKind, Gravity,
    Keyframe, Motion, Obstacle, ObstacleShape, Obstacles, Pin, RayleighDamping, StepContext,
};
pub use material::{ElasticMaterial, LinearElastic, Mat3, Mat9, Material, NeoHookean, levi_civita};
pub use modal::{ModalReport, rayleigh_ritz};
pub use region::{PinRegion, PointGrid, RegionDistance};
pub use solver::{
    Body, BodyReport, EffectEnergy, ElasticTerms, Factor, NewtonMode, ParamsError, Simulation,
    SolverParams, StepReport, StepStatus,
};
pub use spd::{project_spd, project_spd_isotropic};
pub use subspace::Subspace;

/// The scalar type of the simulator (one alias, one place).
pub type Real = f64;

/// The linear-algebra crate of the simulator's API (one `Vector3` type for every caller).
pub use nalgebra;
