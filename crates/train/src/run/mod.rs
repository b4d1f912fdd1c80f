//! The training loop (STYLE.md habit 4: backward → GradientsParams → optimiser step, the
//! model moved in and out), with the resolved config written before step 0, metrics
//! flushed every step and checkpoints on the policy's schedule. A checkpoint holds the
//! model, the optimiser and where the data stream stands, so `--resume` after a crash
//! continues bit for bit as if the run had never stopped.
//!
//! One concern per submodule: the run directory and its files (`run_dir`), what a
//! checkpoint holds and the best one (`checkpoints`), loading a checkpoint back
//! (`resume`), what a run writes per step (`logs`) and the step loop itself
//! (`training_loop`); [`train`] strings them together.

mod checkpoints;
mod logs;
mod resume;
mod run_dir;
mod training_loop;

use std::path::PathBuf;

use burn::module::Module;
use burn::prelude::*;

use crate::error::io_err;
use crate::{BestRecord, OrthogonalityMetrics, TrainConfig, TrainError};

pub use logs::StepLog;
pub use resume::check_resumable;
pub use run_dir::Start;

use checkpoints::RunCheckpoints;
use logs::RunLogs;
use resume::TrainState;
use run_dir::{prepare_run_dir, write_replacing};
use training_loop::{RunInputs, Trainer};

/// What a finished run produced.
#[derive(Debug, Clone)]
pub struct TrainSummary {
    /// `<out_dir>/<name>`.
    pub run_dir: PathBuf,
    /// Optimiser steps taken.
    pub steps_done: usize,
    /// Whether `train.time_limit_s` ended the run early.
    pub stopped_by_time_limit: bool,
    /// The last checkpoint written.
    pub last_checkpoint: PathBuf,
    /// The best checkpoint by `train.best_metric`, if a validation pass ran.
    pub best: Option<(BestRecord, PathBuf)>,
    /// Validation metrics per held-out shape, after the last step.
    pub validation: Vec<(String, OrthogonalityMetrics)>,
    /// Median step time, ms.
    pub median_step_ms: f64,
}

/// Runs a training job on `device` (autodiff is enabled here). `progress` sees every step.
pub fn train(
    config: &TrainConfig,
    device: &Device,
    start: Start,
    progress: &mut dyn FnMut(&StepLog),
) -> Result<TrainSummary, TrainError> {
    let run_dir = config.run_dir();
    std::fs::create_dir_all(&run_dir).map_err(io_err(&run_dir))?;
    let resume_from = prepare_run_dir(config, &run_dir, start)?;
    let cfg_path = run_dir.join("config.toml");
    write_replacing(&cfg_path, config.to_toml()?.as_bytes())?;

    let inputs = RunInputs::load(config, &cfg_path, device)?;
    let autodiff = device.clone().autodiff();
    autodiff.seed(config.run.seed);
    let mut state = TrainState::new(config, &autodiff, inputs.shapes.len());
    let mut checkpoints = RunCheckpoints::open(&run_dir, &config.train)?;
    if let Some(dir) = resume_from {
        state = state.restore(&dir, inputs.shapes.len())?;
        checkpoints.last = Some(dir);
    }
    checkpoints.find_best(state.steps_done);
    let mut logs = RunLogs::open(&run_dir, config.train.tensorboard, state.steps_done)?;
    let trainer = Trainer::new(config, &cfg_path, &inputs, device, autodiff)?;
    let replayed = trainer.replay_best(&state, &mut checkpoints)?;
    let (state, outcome) = trainer.run(state, &mut checkpoints, &mut logs, progress)?;

    let last_validation = match outcome.last_validation.or(replayed) {
        Some(v) => v,
        None => inputs.validation_set.run(&state.model.valid(), config, device)?,
    };
    Ok(TrainSummary {
        run_dir,
        steps_done: state.steps_done,
        stopped_by_time_limit: outcome.stopped_by_time_limit,
        last_checkpoint: checkpoints.last.ok_or_else(|| TrainError::Checkpoint {
            path: config.run_dir(),
            message: "no step completed, so no checkpoint was written".into(),
        })?,
        best: checkpoints.best,
        validation: last_validation.per_shape.into_iter().map(|(n, m, _)| (n, m)).collect(),
        median_step_ms: outcome.median_step_ms,
    })
}
