//! The full-space reference the subspace simulator is measured against (issue 7): a
//! voxel tet mesh of the shape's interior, linear tets with the simulator's own materials
//! (one implementation of each, in `physskin-sim`), implicit Euler and statics by Newton
//! with a sparse Cholesky solve (faer), and the same gravity, floor and pins as the
//! runtime. Slow by design (every vertex is a degree of freedom); accurate as the mesh is
//! refined, which its convergence tests show.

mod body;
mod modal;
mod solver;
mod tetmesh;

pub use body::{FemBody, FemMaterial};
pub use modal::{FemModes, extrapolate};
pub use solver::{FemFloor, FemSettings, FemState, SolveReport};
pub use tetmesh::{MAX_CELLS, TetMesh};

/// Why a reference solve could not run.
#[derive(Debug, thiserror::Error)]
pub enum FemError {
    /// The mesh cannot be built at this resolution, or is degenerate.
    #[error("tet mesh: {0}")]
    Mesh(String),
    /// The linear solve failed.
    #[error("solver: {0}")]
    Solver(String),
    /// The state stopped being finite.
    #[error("diverged: {0}")]
    Diverged(String),
}
