//! `physskin simulate`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use physskin_lab::Progress;
use physskin_runtime::{ObjectSource, Scene};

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
    #[command(flatten)]
    backend: BackendArg,
}

/// Simulates the scene and prints the summary.
pub fn run(args: SimulateArgs) -> Result<()> {
    let mut scene = Scene::from_file(&args.scene)?;
    if let Some(f) = args.frames {
        scene.output.frames = f;
    }
    if let Some(o) = args.out {
        scene.output.dir = o;
    }
    if let Some(obj) = args.object {
        if let Some(stem) = obj.file_stem() {
            scene.objects[0].name = stem.to_string_lossy().into_owned();
        }
        scene.objects[0].source = ObjectSource::File(obj);
    }
    if let Some(m) = args.model {
        scene.objects.iter_mut().for_each(|o| o.model = m.clone());
    }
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
