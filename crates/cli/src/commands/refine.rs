//! `physskin refine`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use physskin_lab::refine::{DEFAULT_REFINE_LR, RefineOptions, refine};

use crate::args::BackendArg;
use crate::progress::Printer;

/// Flags of `physskin refine`.
#[derive(Debug, Args)]
pub struct RefineArgs {
    /// The generalising model to start from (.psk).
    #[arg(long)]
    model: PathBuf,
    /// The shape to refine it on (.obj, .ply or .stl).
    #[arg(long)]
    shape: PathBuf,
    /// Wall-time budget of the fine-tuning, seconds (> 0).
    #[arg(long)]
    seconds: f64,
    /// Folder of the refinement runs; the model goes to `<out>/<name>/model.psk`.
    #[arg(long, default_value = "runs/refine")]
    out: PathBuf,
    /// Run name (default: refine_<shape file stem>).
    #[arg(long)]
    name: Option<String>,
    /// Adam's constant learning rate.
    #[arg(long, default_value_t = DEFAULT_REFINE_LR)]
    lr: f64,
    #[command(flatten)]
    backend: BackendArg,
}

/// Fine-tunes the model on the shape for the budget and exports the refined model.
pub fn run(args: RefineArgs) -> Result<()> {
    let device = args.backend.device()?;
    let opts = RefineOptions {
        model: args.model,
        shape: args.shape,
        seconds: args.seconds,
        out: args.out,
        name: args.name,
        lr: args.lr,
    };
    let done = refine(&opts, &device, &Printer)?;
    println!(
        "refined {} on {} for {} steps ({:.1} s in all); model {}",
        opts.model.display(),
        opts.shape.display(),
        done.train.steps_done,
        done.total_s,
        done.model.display()
    );
    Ok(())
}
