//! A run's checkpoints: writing one from the [`TrainState`] on the policy's schedule, the
//! last one written, and `checkpoints/best`, chosen among them by their validation pass.

use std::path::{Path, PathBuf};

use burn::module::Module;

use super::resume::TrainState;
use crate::checkpoint::{CheckpointFiles, CheckpointWriter, StreamState};
use crate::validation::Validation;
use crate::{BestMetric, BestRecord, CheckpointPolicy, TrainError, TrainSettings, best_checkpoint};

/// The checkpoints of one run: where they go, when, the last and the best.
pub(super) struct RunCheckpoints {
    run_dir: PathBuf,
    writer: CheckpointWriter,
    /// When to write and how many to keep (`train.checkpoint_every`, `keep_checkpoints`).
    pub policy: CheckpointPolicy,
    /// The newest checkpoint written (or resumed from).
    pub last: Option<PathBuf>,
    /// `checkpoints/best` and its record.
    pub best: Option<(BestRecord, PathBuf)>,
}

impl RunCheckpoints {
    /// The checkpoints of the run in `run_dir` under the `[train]` policy; none known yet.
    pub(super) fn open(run_dir: &Path, t: &TrainSettings) -> Result<Self, TrainError> {
        Ok(RunCheckpoints {
            run_dir: run_dir.to_path_buf(),
            writer: CheckpointWriter::new(run_dir)?,
            policy: CheckpointPolicy { every: t.checkpoint_every, keep_last: t.keep_checkpoints },
            last: None,
            best: None,
        })
    }

    /// Takes up the run's `checkpoints/best` unless it is later than `steps_done` (a resume
    /// from an earlier checkpoint forgets a best chosen after it).
    pub(super) fn find_best(&mut self, steps_done: usize) {
        self.best = best_checkpoint(&self.run_dir).filter(|(b, _)| b.steps_done <= steps_done);
    }

    /// Writes `state` as the checkpoint of its step (and prunes old ones by the policy);
    /// returns its directory.
    pub(super) fn write(&self, state: &TrainState) -> Result<PathBuf, TrainError> {
        let files = CheckpointFiles {
            model: state
                .model
                .clone()
                .into_record()
                .into_bytes()
                .map_err(|e| ckpt_err(&self.run_dir, e))?
                .to_vec(),
            optimizer: state
                .optim
                .inner()
                .into_bytes()
                .map_err(|e| ckpt_err(&self.run_dir, e))?
                .to_vec(),
            combiner: state.optim.combiner_state(),
        };
        let stream = StreamState {
            rng_word_pos: state.rng.get_word_pos().to_string(),
            order: state.order.clone(),
        };
        self.writer.write(state.steps_done, &files, &stream, &self.policy)
    }

    /// Makes `checkpoint` the run's best if its validation beats the best so far.
    pub(super) fn consider_best(
        &mut self,
        checkpoint: &Path,
        validation: &Validation,
        metric: BestMetric,
        steps_done: usize,
    ) -> Result<(), TrainError> {
        let value = validation.metric(metric);
        if value.is_finite() && self.best.as_ref().is_none_or(|(b, _)| value < b.value) {
            let record = BestRecord { metric: metric.name().into(), value, steps_done };
            let path = self.writer.write_best(checkpoint, &record)?;
            self.best = Some((record, path));
        }
        Ok(())
    }
}

/// A checkpoint part that cannot be serialised.
fn ckpt_err(run: &Path, e: impl std::fmt::Display) -> TrainError {
    TrainError::Checkpoint { path: run.to_path_buf(), message: format!("cannot serialise: {e}") }
}
