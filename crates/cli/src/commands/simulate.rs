//! `physskin simulate`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use physskin_lab::Progress;
use physskin_runtime::{Scene, SceneOverrides};

use crate::args::BackendArg;
use crate::progress::Printer;

/// Flags of `physskin simulate`.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Scene file (see configs/scenes/).
    scene: PathBuf,
    /// Override the number of frames.
    #[arg(long)]
    frames: Option<usize>,
    /// Override the output directory.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Replace the first object's shape with this mesh, point cloud or splat file.
    #[arg(long)]
    object: Option<PathBuf>,
    /// Use this exported model for every object.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Keep only the first K learned columns of every object's basis: cheaper steps, a
    /// smaller subspace. The model must be nested (trained with `train.nested_handles`).
    #[arg(long, value_name = "K")]
    handles: Option<usize>,
    #[command(flatten)]
    backend: BackendArg,
}

/// Simulates the scene and prints the summary.
pub fn run(args: SimulateArgs) -> Result<()> {
    let overrides = SceneOverrides {
        frames: args.frames,
        out: args.out,
        object: args.object,
        model: args.model,
        handles: args.handles,
    };
    let scene = Scene::from_file_with(&args.scene, &overrides)?;
    let device = args.backend.device()?;
    let summary = physskin_runtime::simulate(&scene, &device, &mut Printer.frames())
        .with_context(|| format!("simulating {}", scene.path.display()))?;
    Printer.simulated(&summary);
    if let Some(f) = &scene.floor
        && summary.initial_min_height < f.height
    {
        eprintln!(
            "warning: an object started {:.3} m below the floor (height {}); place it with \
             `anchor = \"bottom_center\"` and `position` in the scene",
            f.height - summary.initial_min_height,
            f.height
        );
    }
    Ok(())
}
