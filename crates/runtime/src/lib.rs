//! The runtime users live in: load an exported model with an inference backend only (no
//! autodiff, no training code), infer W for a shape it never saw in one network pass, bake
//! it into the simulator's plain-data contract, run a scene with only the effects it lists,
//! and write frames in the input's units.

mod bake;
mod error;
mod model;
mod output;
mod scene;
mod simulate;

pub use bake::{BakeSettings, Baked, bake};
pub use error::RuntimeError;
pub use model::LoadedModel;
pub use output::FrameWriter;
pub use scene::{
    Anchor, FloorScene, GravityScene, ObjectScene, ObjectSource, OutputScene, Scene, SolverScene,
};
pub use simulate::{FrameLog, SimulationSummary, simulate};
