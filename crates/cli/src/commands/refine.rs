//! `physskin refine`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use physskin_lab::refine::study::{StudyOptions, read_rows, study, write_report};
use physskin_lab::refine::{DEFAULT_MODAL_REFINE_LR, DEFAULT_REFINE_LR, RefineOptions, refine};
use physskin_runtime::DEFAULT_SPECTRAL_COLUMNS;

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
    /// Run name (default: `refine_<shape file stem>`).
    #[arg(long)]
    name: Option<String>,
    /// Adam's constant learning rate [default: 3e-5, with --modal 1e-4].
    #[arg(long)]
    lr: Option<f64>,
    /// Fine-tune with L_modal too, the subspace's lowest eigenvalues (README "The modal
    /// loss"): the gradients summed, 32 transforms a step.
    #[arg(long)]
    modal: bool,
    /// With --modal: the spectral fields L_modal puts in its subspace beside the learned
    /// columns and the monomials, as the bake's `spectral_columns` (0: none, as before they
    /// joined the bake).
    #[arg(long, default_value_t = DEFAULT_SPECTRAL_COLUMNS)]
    modal_spectral: usize,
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
        lr: args.lr.unwrap_or(refine_lr(args.modal)),
        modal: args.modal,
        modal_spectral: args.modal_spectral,
    };
    let done = refine(&opts, &device, &Printer)?;
    let mean = |f: &[f64]| f.iter().sum::<f64>() / f.len().max(1) as f64;
    let (a, b) = (mean(&done.start_hz), mean(&done.refined_hz));
    if let Some(why) = &done.check_failed {
        println!(
            "could not compare the refined basis with the start model's on the shape ({why}): kept the refined model"
        );
    } else if done.kept_refined {
        println!(
            "the refined basis rings at {b:.4} Hz on the shape's lowest modes (mean), the start model's at {a:.4} Hz: kept the refined model"
        );
    } else {
        println!(
            "the refined basis rang at {b:.4} Hz on the shape's lowest modes (mean), higher than the start model's {a:.4} Hz: kept the start model"
        );
    }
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

/// Flags of `physskin refine-study`.
#[derive(Debug, Args)]
pub struct RefineStudyArgs {
    /// The generalising model (.psk).
    #[arg(long)]
    model: PathBuf,
    /// The shapes: a mesh, a folder of meshes or a manifest.tsv.
    #[arg(long)]
    data: PathBuf,
    /// Only this split of a manifest (e.g. test).
    #[arg(long)]
    split: Option<String>,
    /// At most this many shapes, in file-name order (0 = all).
    #[arg(long, default_value_t = 4)]
    max_shapes: usize,
    /// Wall-time budgets, seconds, comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = [15.0, 60.0])]
    budgets: Vec<f64>,
    /// The per-object baseline's training config.
    #[arg(long, default_value = "configs/simplicits.toml")]
    scratch: PathBuf,
    /// Refinement's constant learning rate [default: 3e-5, with --modal 1e-4].
    #[arg(long)]
    lr: Option<f64>,
    /// Refine with L_modal too (as `refine --modal`).
    #[arg(long)]
    modal: bool,
    /// With --modal: the spectral fields L_modal puts in its subspace beside the learned
    /// columns and the monomials, as the bake's `spectral_columns` (0: none, as before they
    /// joined the bake).
    #[arg(long, default_value_t = DEFAULT_SPECTRAL_COLUMNS)]
    modal_spectral: usize,
    /// Report, rows, plot and runs go here.
    #[arg(long, default_value = "runs/refine_study")]
    out: PathBuf,
    /// Only rewrite report.md and curves.png from the study's rows.json in --out.
    #[arg(long)]
    redraw: bool,
    #[command(flatten)]
    backend: BackendArg,
}

/// Refines and trains from scratch on each shape for each budget, evaluates every result
/// and writes report.md, rows.json and curves.png.
pub fn run_study(args: RefineStudyArgs) -> Result<()> {
    let device = args.backend.device()?;
    let mut shapes = physskin_lab::eval::list_files(&args.data, args.split.as_deref())?;
    if args.max_shapes > 0 {
        shapes.truncate(args.max_shapes);
    }
    let opts = StudyOptions {
        model: args.model,
        shapes,
        budgets: args.budgets,
        scratch: args.scratch,
        lr: args.lr.unwrap_or(refine_lr(args.modal)),
        modal: args.modal,
        modal_spectral: args.modal_spectral,
        out: args.out,
    };
    let rows = if args.redraw {
        let rows = read_rows(&opts.out)?;
        write_report(&opts, &rows)?;
        rows
    } else {
        study(&opts, &device, &Printer)?
    };
    let wrote = if args.redraw {
        "report.md and curves.png"
    } else {
        "report.md, rows.json and curves.png"
    };
    println!("{} rows; wrote {wrote} in {}", rows.len(), opts.out.display());
    Ok(())
}

/// Refinement's default learning rate, with or without L_modal.
fn refine_lr(modal: bool) -> f64 {
    if modal { DEFAULT_MODAL_REFINE_LR } else { DEFAULT_REFINE_LR }
}
