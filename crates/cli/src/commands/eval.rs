//! `physskin eval`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use physskin_lab::eval::{EvalOptions, ModalOptions, eval};

use crate::args::BackendArg;

/// Flags of `physskin eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Exported model (.psk), or a run directory holding model.psk.
    #[arg(long)]
    checkpoint: PathBuf,
    /// A mesh (.obj/.ply/.stl), a folder of them, or a manifest.tsv.
    #[arg(long)]
    data: PathBuf,
    /// Only this split of a manifest (e.g. test).
    #[arg(long)]
    split: Option<String>,
    /// Evaluation points per shape (half surface, half interior).
    #[arg(long, default_value_t = 20000)]
    points: usize,
    /// Seed of the points and transforms.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Evaluate at most this many shapes (0 = all).
    #[arg(long, default_value_t = 0)]
    max_shapes: usize,
    /// Write the report as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Write each shape's learned W (N × k, before normalisation; an orthonormalised
    /// model's as the runtime maps it) and points as .npy.
    #[arg(long)]
    dump_weights: Option<PathBuf>,
    /// Skip the modal measure (the subspace's free-body frequencies against FEM's).
    #[arg(long)]
    no_modal: bool,
    /// Modal measure: polynomial degree of the baked (hybrid) basis.
    #[arg(long, default_value_t = physskin_runtime::DEFAULT_POLYNOMIAL_DEGREE)]
    modal_degree: usize,
    /// Modal measure: spectral columns of the baked basis (the shape's Laplacian
    /// eigenfunctions, `bake.spectral_columns`).
    #[arg(long, default_value_t = physskin_runtime::DEFAULT_SPECTRAL_COLUMNS)]
    modal_spectral: usize,
    /// Modal measure: leave the learned columns out (the monomials and spectral columns
    /// alone, `bake.basis = "polynomial"`): what the network adds to the physics.
    #[arg(long)]
    modal_no_learned: bool,
    /// Modal measure: cubature points of the bake.
    #[arg(long, default_value_t = 1000)]
    modal_cubature: usize,
    /// Modal measure: the bake's interior grid cells along the shape's longest side (the
    /// samples the cubature is drawn from; thin parts need several cells across).
    #[arg(long, default_value_t = physskin_lab::eval::MODAL_INTERIOR_RESOLUTION)]
    modal_interior_resolution: usize,
    /// Modal measure: at most this many filled FEM cells per shape (its cost).
    #[arg(long, default_value_t = 8000)]
    modal_fem_cells: usize,
    /// Modal measure: the FEM reference's cell side in metres, in place of its rule (⅙ of
    /// the shape's thickness, within --modal-fem-cells): to check its convergence.
    #[arg(long, value_name = "M")]
    modal_fem_cell: Option<f64>,
    /// Evaluate the subspace of the first K learned columns only (a nested model's prefix:
    /// the metrics and the modal measure).
    #[arg(long, value_name = "K")]
    handles: Option<usize>,
    /// Modal measure: Poisson's ratio of both bodies (E and ρ cancel in the ratios).
    #[arg(long, default_value_t = 0.3)]
    modal_poisson: f64,
    #[command(flatten)]
    backend: BackendArg,
}

/// Evaluates the model on the shapes (the report prints as it goes).
pub fn run(args: EvalArgs) -> Result<()> {
    let device = args.backend.device()?;
    let mut modal = ModalOptions::with_flags(
        !args.no_modal,
        args.modal_degree,
        args.modal_cubature,
        args.modal_fem_cells,
        args.modal_poisson,
    )?;
    modal.bake.handles = args.handles;
    anyhow::ensure!(
        (2..=1024).contains(&args.modal_interior_resolution),
        "--modal-interior-resolution {} must lie in 2..=1024",
        args.modal_interior_resolution
    );
    modal.bake.interior_resolution = args.modal_interior_resolution;
    if let Some(cell) = args.modal_fem_cell {
        anyhow::ensure!(
            cell.is_finite() && cell > 0.0,
            "--modal-fem-cell {cell} must be a positive length in metres"
        );
    }
    modal.fem_cell = args.modal_fem_cell;
    let most = physskin_runtime::MAX_SPECTRAL_COLUMNS;
    anyhow::ensure!(
        args.modal_spectral <= most,
        "--modal-spectral {} must lie in 0..={most}",
        args.modal_spectral
    );
    modal.bake.spectral_columns = args.modal_spectral;
    modal.bake.learned_columns = !args.modal_no_learned;
    anyhow::ensure!(
        !args.modal_no_learned || args.modal_degree + args.modal_spectral > 0,
        "--modal-no-learned needs --modal-degree ≥ 1 or --modal-spectral ≥ 1 (else only the rigid column is left)"
    );
    let opts = EvalOptions {
        checkpoint: args.checkpoint,
        data: args.data,
        split: args.split,
        points: args.points,
        seed: args.seed,
        json: args.json,
        dump_weights: args.dump_weights,
        max_shapes: args.max_shapes,
        modal,
        handles: args.handles,
    };
    eval(&opts, &device)?;
    Ok(())
}
