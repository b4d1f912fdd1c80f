//! Samples the network and the simulator need (PAPER.md §4): area-weighted surface points
//! with normals (the encoder's input and half of the loss points) and interior points with a
//! volume each (the other half, and the cubature pool), all in the normalised frame.
//!
//! Files: `shape.rs` (one shape's samples and the draws from them), `surface.rs` (surface
//! and sharp-edge points), `interior.rs` (grid points inside, with volumes), `farthest.rs`
//! (farthest-point sampling).

mod farthest;
mod interior;
mod shape;
mod surface;

pub use farthest::farthest_point_indices;
pub use interior::sample_interior;
pub use shape::{InteriorSamples, SamplingConfig, ShapeSamples, SurfaceSamples};
pub use surface::{sample_sharp_edges, sample_surface};
