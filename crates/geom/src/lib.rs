//! Geometry for physskin: triangle meshes and their IO, the normalisation that maps a shape
//! to the network's [-1, 1]^3 frame and back, an inside test that copes with open meshes,
//! surface/interior sampling, cubature selection, procedural shapes, and the plain-data
//! [`BakedObject`] that the runtime hands to the simulator.
//!
//! No burn here: everything is `f64` plain data so that `sim` and `runtime` can share it.

mod baked;
mod error;
mod mesh;
mod normalize;
mod obj;
mod procedural;
mod sampling;
mod winding;

pub use baked::{BakedObject, CubaturePoint, SurfaceBinding};
pub use error::GeomError;
pub use mesh::TriMesh;
pub use normalize::Normalization;
pub use obj::{parse_obj, read_obj, write_obj, write_obj_positions};
pub use procedural::{ProceduralKind, ProceduralShape, write_procedural_corpus};
pub use sampling::{
    InteriorSamples, SamplingConfig, ShapeSamples, SurfaceSamples, farthest_point_indices,
    sample_interior, sample_surface,
};
pub use winding::winding_numbers;

/// A point or vector in 3D, `f64` everywhere in geometry (the network downcasts to f32).
pub type Vec3 = nalgebra::Vector3<f64>;
