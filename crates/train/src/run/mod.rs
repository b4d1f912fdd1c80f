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

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::prelude::*;

use crate::distributed::{Collective, SingleProcess, agree, check_parameters, check_same_config};
use crate::error::io_err;
use crate::{BestRecord, OrthogonalityMetrics, TrainConfig, TrainError};

pub use logs::StepLog;
pub use resume::check_resumable;
pub use run_dir::Start;
pub(crate) use run_dir::config_differences;

use checkpoints::RunCheckpoints;
use logs::RunLogs;
use resume::TrainState;
use run_dir::{prepare_run_dir, write_replacing};
use training_loop::{RunInputs, RunWriters, Trainer};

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
    /// The gradient all-reduce of a run over several ranks.
    pub all_reduce: Option<AllReduceStats>,
}

/// What the ranks of a data-parallel run exchanged each step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AllReduceStats {
    /// Ranks that trained together.
    pub ranks: usize,
    /// Bytes of flattened gradient each rank all-reduced per step (f32, every loss the
    /// step computed: 4 × parameters × losses).
    pub bytes_per_step: usize,
    /// Median wall time of a step's gradient and loss all-reduce, ms.
    pub median_ms: f64,
}

/// Runs a training job on `device` (autodiff is enabled here) in one process. `progress`
/// sees every step.
pub fn train(
    config: &TrainConfig,
    device: &Device,
    start: Start,
    progress: &mut dyn FnMut(&StepLog),
) -> Result<TrainSummary, TrainError> {
    train_on(config, device, start, progress, &SingleProcess)?.ok_or_else(|| {
        TrainError::Checkpoint {
            path: config.run_dir(),
            message: "one process is always rank 0".into(),
        }
    })
}

/// Runs a training job as one rank of `ranks` (data parallel: see the `distributed`
/// module), every rank with the same config and its own `device`. Rank 0 writes the run
/// directory, sees `progress` and returns the summary; the other ranks return `None`.
/// Whatever fails where every rank must succeed (the config, the data, the checkpoint
/// resumed from, the parameters) fails every rank with the same error, before any file is
/// written for it.
pub fn train_on(
    config: &TrainConfig,
    device: &Device,
    start: Start,
    progress: &mut dyn FnMut(&StepLog),
    ranks: &dyn Collective,
) -> Result<Option<TrainSummary>, TrainError> {
    check_same_config(ranks, config)?;
    let root = ranks.is_root();
    let run_dir = config.run_dir();
    let cfg_path = run_dir.join("config.toml");
    let prepared = if root { prepare(config, &run_dir, &cfg_path, start) } else { Ok(None) };
    let resume_from = agree(ranks, "preparing the run directory", prepared)?;
    // Rank 0 chose the checkpoint; the others read the same one (a shared run directory).
    let resume_from = share_root_choice(ranks, resume_from);

    let inputs = agree(
        ranks,
        "loading the data and the encoder",
        RunInputs::load(config, &cfg_path, device),
    )?;
    let autodiff = device.clone().autodiff();
    autodiff.seed(config.run.seed);
    let mut state = TrainState::new(config, &autodiff, inputs.shapes.len());
    if let Some(dir) = &resume_from {
        let restored = state.restore(dir, inputs.shapes.len());
        state = agree(ranks, &format!("resuming from {}", dir.display()), restored)?;
    } else if let Some(init) = &config.model.init_from {
        // Fine-tuning: the exported model's decoder is the step-0 weights.
        let loaded = crate::export::load_export_field(init, &autodiff);
        state.model = agree(ranks, &format!("loading {}", init.display()), loaded)?.1.decoder;
    }
    check_parameters(ranks, &state.model, state.steps_done)?;
    let trainer = Trainer::new(config, &cfg_path, &inputs, device, autodiff, ranks)?;
    let opened = if root {
        open_writers(config, &run_dir, &state, resume_from.clone()).map(Some)
    } else {
        Ok(None)
    };
    let Some((mut checkpoints, mut logs)) = agree(ranks, "opening the run's logs", opened)? else {
        trainer.run(state, None, progress)?;
        return Ok(None);
    };
    let replayed = trainer.replay_best(&state, &mut checkpoints)?;
    let writers = RunWriters { checkpoints: &mut checkpoints, logs: &mut logs };
    let (state, outcome) = trainer.run(state, Some(writers), progress)?;

    let last_validation = match outcome.last_validation.or(replayed) {
        Some(v) => v,
        None => inputs.validation_set.run(&state.model.valid(), config, device)?,
    };
    Ok(Some(TrainSummary {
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
        all_reduce: outcome.all_reduce,
    }))
}

/// Rank 0's part before step 0: the run directory checked against `start`, and the
/// resolved config written. Returns the checkpoint to resume from.
fn prepare(
    config: &TrainConfig,
    run_dir: &Path,
    cfg_path: &Path,
    start: Start,
) -> Result<Option<PathBuf>, TrainError> {
    std::fs::create_dir_all(run_dir).map_err(io_err(run_dir))?;
    let resume_from = prepare_run_dir(config, run_dir, start)?;
    write_replacing(cfg_path, config.to_toml()?.as_bytes())?;
    Ok(resume_from)
}

/// Rank 0's checkpoints (with the best one found) and logs, opened at `state`'s step.
fn open_writers(
    config: &TrainConfig,
    run_dir: &Path,
    state: &TrainState,
    resumed_from: Option<PathBuf>,
) -> Result<(RunCheckpoints, RunLogs), TrainError> {
    let mut checkpoints = RunCheckpoints::open(run_dir, &config.train)?;
    checkpoints.last = resumed_from;
    checkpoints.find_best(state.steps_done);
    let logs = RunLogs::open(run_dir, config.train.tensorboard, state.steps_done)?;
    Ok((checkpoints, logs))
}

/// Rank 0's `choice` on every rank.
fn share_root_choice(ranks: &dyn Collective, choice: Option<PathBuf>) -> Option<PathBuf> {
    if ranks.size() == 1 {
        return choice;
    }
    let mine = choice.map(|p| p.to_string_lossy().into_owned()).unwrap_or_default();
    let all = ranks.all_gather_bytes(if ranks.is_root() { mine.as_bytes() } else { b"" });
    let root = String::from_utf8_lossy(&all[0]).into_owned();
    (!root.is_empty()).then(|| PathBuf::from(root))
}
