//! The runtime users live in: load an exported model with an inference backend only (no
//! autodiff, no training code), infer W for a shape it never saw in one network pass, bake
//! it into the simulator's plain-data contract, run a scene with only the effects it lists,
//! and write frames in the input's units.

mod bake;
mod effects;
mod error;
mod model;
pub mod output;
mod placement;
mod recorder;
mod scene;
mod setup;
mod simulate;

pub use bake::{
    BakeSettings, BakeShape, Baked, DEFAULT_POLYNOMIAL_DEGREE, DEFAULT_SPECTRAL_COLUMNS,
    MAX_SPECTRAL_COLUMNS, bake, check_handles, interior_grid_resolution,
};
pub use effects::{
    BoxRegion, ContactScene, DampingScene, FloorScene, ForceScene, GravityScene, KeyframeScene,
    ObstacleScene, PinScene, SphereRegion, euler_degrees_to_rotation_vector,
};
pub use error::RuntimeError;
pub use model::LoadedModel;
pub use output::FrameWriter;
pub use placement::Placement;
pub use scene::{
    Anchor, OUTPUT_FORMATS, ObjectScene, ObjectSource, OutputFormat, OutputScene, RegionScene,
    Scene, SceneOverrides,
};
pub use setup::{OutputKind, PreparedObject, Setup, basis, build, up_axis};
pub use simulate::{FrameLog, SimulationSummary, Simulator, simulate};
