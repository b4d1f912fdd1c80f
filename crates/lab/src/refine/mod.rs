//! `physskin refine`: test-time refinement. A generalising model is fine-tuned on one new
//! shape for a wall-time budget, with the losses it was trained with (the same columns
//! convention, points per step and ConFIG), and exported as a model for that shape. The run
//! is an ordinary training run (`model.init_from` = the model, `data.shape` = the shape,
//! `train.time_limit_s` = the budget), so it resumes, logs and exports like any other.
//! The export is then the fine-tuned network only if its baked subspace rings no higher on
//! the shape than the start model's (the modal measure's bake, no FEM): a Ritz space's
//! frequencies bound the shape's from above, and fine-tuning can raise them.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use burn::prelude::*;
use physskin_model::ExportHeader;
use physskin_runtime::LoadedModel;
use physskin_train::{Start, TrainConfig, TrainSummary};

use crate::Progress;

mod plot;
pub mod study;

/// What to refine, on what, for how long.
#[derive(Debug, Clone)]
pub struct RefineOptions {
    /// The generalising model (`.psk`).
    pub model: PathBuf,
    /// The shape: a mesh any reader takes (.obj, .ply, .stl).
    pub shape: PathBuf,
    /// Wall-time budget of the optimisation, seconds (> 0).
    pub seconds: f64,
    /// Runs go under this folder, as `<out>/<name>/`, the model as `<out>/<name>/model.psk`.
    pub out: PathBuf,
    /// The run's name; default `refine_<shape stem>`.
    pub name: Option<String>,
    /// Adam's learning rate, constant (> 0).
    pub lr: f64,
    /// Fine-tune with L_modal beside the model's losses (`loss.modal_loss`): the subspace's
    /// lowest eigenvalues, which the modal measure judges. The gradients are then summed,
    /// L_modal weighted by [`MODAL_REFINE_WEIGHT`] (under ConFIG it did not move, README
    /// "The modal loss"), with 32 transforms a step. Off: the model's losses under ConFIG.
    pub modal: bool,
    /// With `modal`: the spectral fields L_modal puts in its subspace beside the learned
    /// columns and the monomials (`loss.modal_spectral`). The runtime's default
    /// (`physskin_runtime::DEFAULT_SPECTRAL_COLUMNS`) trains the learned columns for what
    /// the bake's other columns lack; 0 leaves them out, as before they joined the bake.
    pub modal_spectral: usize,
}

/// Adam's constant rate for refinement: the generalising recipe's final rate × 3, measured
/// against 1e-4 and 1e-5 on the test split (README).
pub const DEFAULT_REFINE_LR: f64 = 3e-5;

/// Adam's constant rate for a refinement with L_modal (measured on two test shapes).
pub const DEFAULT_MODAL_REFINE_LR: f64 = 1e-4;

/// L_modal's weight in a summed refinement: its gradient then about the elastic loss's
/// (both about 1e6 on the test shapes; L_modal's unweighted is about 20).
pub const MODAL_REFINE_WEIGHT: f64 = 1e5;

/// What a refinement produced.
#[derive(Debug, Clone)]
pub struct Refined {
    /// Whether the export is the fine-tuned network, or the start model because that one's
    /// baked subspace rang lower on the shape (`crate::eval::subspace_frequencies`).
    pub kept_refined: bool,
    /// The lowest non-rigid frequencies of the baked subspace, Hz, from the start model
    /// (the modal measure's bake, no FEM).
    pub start_hz: Vec<f64>,
    /// The same from the fine-tuned model.
    pub refined_hz: Vec<f64>,
    /// Why the two could not be compared (then both are empty and the fine-tuned network is
    /// kept).
    pub check_failed: Option<String>,
    /// The training run's summary.
    pub train: TrainSummary,
    /// The refined model.
    pub model: PathBuf,
    /// Wall time from reading the model to the written export, seconds.
    pub total_s: f64,
}

/// Fine-tunes `opts.model` on `opts.shape` for `opts.seconds` and exports the result.
pub fn refine(opts: &RefineOptions, device: &Device, progress: &dyn Progress) -> Result<Refined> {
    let start = Instant::now();
    anyhow::ensure!(
        opts.seconds.is_finite() && opts.seconds > 0.0,
        "--seconds {} must be a positive number of seconds",
        opts.seconds
    );
    anyhow::ensure!(opts.lr.is_finite() && opts.lr > 0.0, "--lr {} must be positive", opts.lr);
    let most = physskin_runtime::MAX_SPECTRAL_COLUMNS;
    anyhow::ensure!(
        opts.modal_spectral <= most,
        "--modal-spectral {} must lie in 0..={most}, as the bake's spectral_columns",
        opts.modal_spectral
    );
    let (header, _) = physskin_train::read_export(&opts.model)?;
    // The readers' own error names the file and what is wrong with it.
    let mesh = physskin_geom::read_mesh(&opts.shape)?;
    let stem = opts.shape.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let name = opts.name.clone().unwrap_or_else(|| format!("refine_{stem}"));
    let config = refine_config(opts, &header, &name)?;
    let mut printer = progress.train(config.train.log_every);
    let summary = physskin_train::train(&config, device, Start::Restart, &mut printer)?;
    progress.trained(&summary);
    let model = config.run_dir().join("model.psk");
    physskin_train::export_run(&config.run_dir(), &model, device)?;
    // Keep whichever basis rings lower on the shape: fine-tuning may raise the eigenvalues
    // the bake will simulate with, and the start model is as much a model for the shape.
    let modal = crate::eval::ModalOptions::default();
    let hz = |path: &Path, rigid: usize| -> Result<Vec<f64>> {
        let m = LoadedModel::load(path, device)?;
        crate::eval::subspace_frequencies(&m, &mesh, &opts.shape, &modal, rigid).with_context(
            || format!("the modal check of {} on {}", path.display(), opts.shape.display()),
        )
    };
    let both = || -> Result<(Vec<f64>, Vec<f64>)> {
        let rigid = crate::eval::rigid_modes(&mesh, &modal)
            .with_context(|| format!("the rigid modes of {}", opts.shape.display()))?;
        Ok((hz(&opts.model, rigid)?, hz(&model, rigid)?))
    };
    // A check that cannot run (a shape the FEM voxels miss) keeps the fine-tuned export: the
    // run is not lost for it.
    let (kept_refined, start_hz, refined_hz, check_failed) = match both() {
        Ok((a, b)) => (mean_log(&b) <= mean_log(&a), a, b, None),
        Err(e) => (true, Vec::new(), Vec::new(), Some(format!("{e:#}"))),
    };
    if !kept_refined {
        std::fs::copy(&opts.model, &model).with_context(|| {
            format!("cannot copy {} to {}", opts.model.display(), model.display())
        })?;
    }
    Ok(Refined {
        kept_refined,
        start_hz,
        refined_hz,
        check_failed,
        train: summary,
        model,
        total_s: start.elapsed().as_secs_f64(),
    })
}

/// The mean of ln f.
fn mean_log(hz: &[f64]) -> f64 {
    hz.iter().map(|f| f.ln()).sum::<f64>() / hz.len().max(1) as f64
}

/// The training run of a refinement: the model's columns convention, points per step and
/// nested prefixes, L_modal with `opts.modal`, 128 transforms of std 0.2 a step as in training, Adam at a constant
/// `opts.lr`, one checkpoint when the budget ends.
fn refine_config(opts: &RefineOptions, header: &ExportHeader, name: &str) -> Result<TrainConfig> {
    let absolute = |p: &Path| -> Result<String> {
        let p =
            std::path::absolute(p).with_context(|| format!("cannot resolve {}", p.display()))?;
        Ok(p.display().to_string())
    };
    let w = &header.weights;
    let text = format!(
        r#"[run]
name = {name:?}
seed = 0
out_dir = {out:?}

[data]
shape = {shape:?}
surface_points = {surface}
interior_resolution = 24

[model]
init_from = {model:?}

[train]
steps = 100000000
time_limit_s = {seconds}
points_per_step = {points}
transforms_per_step = {transforms}
transform_std = 0.2
lr = {lr:e}
lr_final = {lr:e}
warmup_fraction = 0.0
combine = {combine:?}
checkpoint_every = 100000000
keep_checkpoints = 1
log_every = 50
validation_points = 2000
tensorboard = false
nested_handles = {nested:?}

[loss]
normalize_columns = {normalize}
orthonormalize_columns = {ortho}
fd_step = {fd:e}
modal_loss = {modal}
modal_weight = {modal_weight:e}
modal_spectral = {modal_spectral}
"#,
        out = absolute(&opts.out)?,
        shape = absolute(&opts.shape)?,
        surface = header.model.encoder.input_points.max(2048),
        model = absolute(&opts.model)?,
        seconds = opts.seconds,
        points = w.normalization_points,
        lr = opts.lr,
        normalize = w.normalize_columns,
        ortho = w.orthonormalization_points > 0,
        fd = w.fd_step,
        nested = header.nested_handles,
        modal = opts.modal,
        modal_weight = MODAL_REFINE_WEIGHT,
        modal_spectral = opts.modal_spectral,
        transforms = if opts.modal { 32 } else { 128 },
        combine = if opts.modal { "sum" } else { "config" },
    );
    let source = opts.out.join(format!("{name}.toml"));
    Ok(TrainConfig::from_toml(&text, &source)?)
}
