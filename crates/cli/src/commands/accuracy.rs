//! `physskin accuracy`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use physskin_lab::accuracy::{self, StudyRequest};

use crate::args::BackendArg;

/// Flags of `physskin accuracy`.
#[derive(Debug, Args)]
pub struct AccuracyArgs {
    /// Study config (see configs/accuracy.toml); defaults apply without one.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Study this scene file instead of the config's scenes: any scene with one
    /// deformable object (its model is measured unless --config or --model name others).
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Replace the scene's object with this mesh, point cloud or splat file.
    #[arg(long, requires = "scene")]
    object: Option<PathBuf>,
    /// The small variant (a few minutes; the test suite runs it).
    #[arg(long)]
    quick: bool,
    /// Measure this exported model instead of the config's list.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Output directory. Default: `runs/accuracy`, `runs/accuracy/<scene>` with --scene, and a
    /// `quick` folder below either with --quick (the committed reports stay as they are).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Write report.md and pareto.png again from this rows.json (no simulation).
    #[arg(long)]
    from_rows: Option<PathBuf>,
    #[command(flatten)]
    backend: BackendArg,
}

/// Runs the study (or rewrites a report) and says where it went.
pub fn run(args: AccuracyArgs) -> Result<()> {
    let request = StudyRequest {
        config: args.config,
        scene: args.scene,
        object: args.object,
        quick: args.quick,
        model: args.model,
        out: args.out,
    };
    let out = request.out_dir();
    if let Some(rows) = args.from_rows {
        accuracy::rewrite(&request.file_config()?, &rows, &out)?;
        println!(
            "wrote {} and {}",
            out.join("report.md").display(),
            out.join("pareto.png").display()
        );
        return Ok(());
    }
    let cfg = request.resolve()?;
    let device = args.backend.device()?;
    let t0 = std::time::Instant::now();
    accuracy::run(&cfg, &out, &device, &mut |line| println!("{line}"))?;
    println!(
        "wrote {} and {} in {:.0} s",
        out.join("report.md").display(),
        out.join("rows.json").display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
