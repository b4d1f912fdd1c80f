//! Encoder pre-training by occupancy reconstruction (PAPER.md §2): the perceiver encoder
//! and a light query decoder predict inside/outside at the prepared occupancy queries
//! (labels from the winding-number test), BCE; validation IoU on the held-out shapes. The
//! run writes `encoder.bpk`, which training then uses frozen.
//!
//! One concern per submodule: reading the prepared corpus (`corpus`), the IoU measure
//! (`iou`) and the step loop (`pretrainer`); [`pretrain`] strings them together.

mod corpus;
mod iou;
mod pretrainer;

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::Module;
use burn::prelude::*;

use crate::error::io_err;
use crate::{PretrainConfig, TrainError};

pub use iou::OccupancyIou;

use corpus::load_prepared;
use iou::shape_iou;
use pretrainer::{Occupancy, Pretrainer, ValidationIou};

/// One pre-training step, as reported to the progress callback.
#[derive(Debug, Clone)]
pub struct PretrainLog {
    /// Steps done.
    pub steps_done: usize,
    /// Planned steps.
    pub total_steps: usize,
    /// BCE of the step.
    pub bce: f64,
    /// Accuracy on the step's queries.
    pub accuracy: f64,
    /// Mean validation IoU, when validated at this step.
    pub validation_iou: Option<OccupancyIou>,
    /// Step time, ms.
    pub step_ms: f64,
}

/// What pre-training produced.
#[derive(Debug, Clone)]
pub struct PretrainSummary {
    /// Run directory.
    pub run_dir: PathBuf,
    /// The frozen encoder for training (`encoder.bpk`).
    pub encoder: PathBuf,
    /// Steps taken.
    pub steps_done: usize,
    /// Final mean validation IoU.
    pub validation_iou: OccupancyIou,
    /// Per validation shape IoU.
    pub per_shape: Vec<(String, OccupancyIou)>,
    /// Mean IoU on (up to 16 of) the training shapes: against `validation_iou`, tells
    /// under- from over-fitting.
    pub train_iou: OccupancyIou,
    /// Wall time, s.
    pub seconds: f64,
}

/// Runs pre-training on `device` (autodiff enabled here).
pub fn pretrain(
    config: &PretrainConfig,
    device: &Device,
    progress: &mut dyn FnMut(&PretrainLog),
) -> Result<PretrainSummary, TrainError> {
    let run_dir = config.run_dir();
    std::fs::create_dir_all(&run_dir).map_err(io_err(&run_dir))?;
    let cfg_path = run_dir.join("config.toml");
    let text = toml::to_string_pretty(config).map_err(|e| TrainError::Config {
        path: cfg_path.clone(),
        message: format!("cannot write the resolved config: {e}"),
    })?;
    std::fs::write(&cfg_path, text).map_err(io_err(&cfg_path))?;
    let (train, val) = load_prepared(&config.data)?;
    let ad = device.clone().autodiff();
    ad.seed(config.run.seed);
    let model = Occupancy::init(config, &ad);
    let pretrainer = Pretrainer::new(config, &cfg_path, &run_dir, ad, device)?;
    let start = Instant::now();
    let (model, steps_done, last_iou) = pretrainer.run(model, &train, &val, start, progress)?;

    let (enc, dec) = (model.encoder.valid(), model.decoder.valid());
    let seen: Vec<OccupancyIou> =
        train.iter().take(16).map(|e| shape_iou(&enc, &dec, e, &config.model, device)).collect();
    let train_iou = OccupancyIou::mean(seen.iter().copied());
    let encoder = write_outputs(&run_dir, &model, steps_done, &last_iou)?;
    Ok(PretrainSummary {
        run_dir,
        encoder,
        steps_done,
        validation_iou: last_iou.0,
        per_shape: last_iou.1,
        train_iou,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// Writes what pre-training leaves: the encoder (`encoder.bpk`, under a temporary name
/// and renamed into place) and the last validation per shape (`validation.csv`). Returns
/// the encoder's path.
fn write_outputs(
    run_dir: &Path,
    model: &Occupancy,
    steps_done: usize,
    last_iou: &ValidationIou,
) -> Result<PathBuf, TrainError> {
    let encoder_path = run_dir.join("encoder.bpk");
    let tmp = run_dir.join("encoder.bpk.tmp");
    model
        .encoder
        .valid()
        .into_record()
        .save(&tmp)
        .map_err(|e| TrainError::Checkpoint { path: tmp.clone(), message: e.to_string() })?;
    std::fs::rename(&tmp, &encoder_path).map_err(io_err(&encoder_path))?;
    let mut csv = String::from("steps_done,shape,iou,volume_iou,near_surface_iou\n");
    for (n, v) in &last_iou.1 {
        csv.push_str(&format!(
            "{steps_done},{n},{:.4},{:.4},{:.4}\n",
            v.all, v.volume, v.near_surface
        ));
    }
    let vpath = run_dir.join("validation.csv");
    std::fs::write(&vpath, csv).map_err(io_err(&vpath))?;
    Ok(encoder_path)
}
