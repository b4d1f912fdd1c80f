//! Geometry for physskin: triangle meshes and their IO, the normalisation that maps a shape
//! to the network's [-1, 1]^3 frame and back, an inside test that copes with open meshes,
//! surface/interior sampling, cubature selection, procedural shapes, and the plain-data
//! [`BakedObject`] that the runtime hands to the simulator.
//!
//! No burn here: everything is `f64` plain data so that `sim` and `runtime` can share it.

mod baked;
mod cloud;
mod cubature;
mod error;
mod implicit;
mod inspect;
pub mod io;
mod lattice;
mod mesh;
mod normalize;
mod occupancy;
mod prepared;
mod primitives;
mod procedural;
mod sampling;
mod splats;
mod thickness;
mod winding;

pub use baked::{BakedObject, CubaturePoint, SurfaceBinding};
pub use cloud::PointCloud;
pub use cubature::{Cubature, MomentBasis};
pub use error::GeomError;
pub use implicit::{mesh_implicit, sdf};
pub use inspect::{Inspection, inspect};
pub use io::{
    MeshReport, PlyData, PlyScalar, Shape, read_mesh, read_mesh_with_report, read_obj, read_shape,
    write_obj, write_obj_positions, write_ply,
};
pub use lattice::{Lattice, Stencil};
pub use mesh::TriMesh;
pub use normalize::Normalization;
pub use occupancy::{OccupancyGrid, occupancy_interior, splat_interior};
pub use prepared::{
    PREPARED_VERSION, PrepareConfig, PreparedEntry, PreparedShape, decode_prepared,
    encode_prepared, fnv1a, prepare_corpus, prepare_shape,
};
pub use procedural::{ProceduralKind, ProceduralShape, write_procedural_corpus};
pub use sampling::{
    InteriorSamples, SamplingConfig, ShapeSamples, SurfaceSamples, farthest_point_indices,
    sample_interior, sample_sharp_edges, sample_surface,
};
pub use splats::GaussianSplats;
pub use thickness::inscribed_diameter;
pub use winding::{WINDING_BETA, WindingTree, winding_numbers, winding_numbers_exact};

/// A point or vector in 3D, `f64` everywhere in geometry (the network downcasts to f32).
pub type Vec3 = nalgebra::Vector3<f64>;
