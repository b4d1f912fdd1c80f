//! The step loop: each step draws a shape, loss points and transforms, computes the
//! forwards of the losses the combiner asks for, skips a non-finite step, steps the
//! optimiser, logs, and validates and checkpoints when due.

use std::path::Path;
use std::time::Instant;

use burn::module::Module;
use burn::optim::GradientsParams;
use burn::prelude::*;
use burn::tensor::TensorData;
use physskin_model::SkinningDecoder;
use rand::seq::SliceRandom;
use rand_distr::{Distribution, Normal};

use super::checkpoints::RunCheckpoints;
use super::logs::{RunLogs, StepLog, StepRecord, metrics_row};
use super::resume::TrainState;
use crate::latents::{FrozenEncoder, latents_tensor};
use crate::loss::{LossInput, loss_term};
use crate::validation::{Validation, ValidationSet};
use crate::{
    LearningRateSchedule, LossPoints, LossTerm, TrainConfig, TrainError, TrainingShape, load_shapes,
};

/// What a run reads before its first step: the training shapes with their frozen-encoder
/// latents, and the validation set.
pub(super) struct RunInputs {
    /// The training shapes.
    pub shapes: Vec<TrainingShape>,
    /// Each training shape's latents (values, dims), computed once.
    latents: Vec<(Vec<f32>, [usize; 3])>,
    /// The held-out shapes with their fixed points and transforms.
    pub validation_set: ValidationSet,
}

impl RunInputs {
    /// Loads the data and the pre-trained encoder (`model.encoder_run`, on `device`) and
    /// encodes every shape; `cfg_path` names the config in errors.
    pub(super) fn load(
        config: &TrainConfig,
        cfg_path: &Path,
        device: &Device,
    ) -> Result<Self, TrainError> {
        let (shapes, validation) = load_shapes(&config.data, config.run.seed)?;
        let encoder_run = config.model.encoder_run.clone().ok_or_else(|| TrainError::Value {
            path: cfg_path.to_path_buf(),
            key: "model.encoder_run".into(),
            value: "(missing)".into(),
            reason: "training needs a pre-trained encoder run".into(),
        })?;
        let frozen = FrozenEncoder::load(&encoder_run, &config.model.encoder, device)?;
        let latents = shapes.iter().map(|s| frozen.latents(s)).collect::<Result<Vec<_>, _>>()?;
        let validation_set = ValidationSet::new(config, &validation, &frozen)?;
        Ok(RunInputs { shapes, latents, validation_set })
    }
}

/// One step's draw: the shape, what its losses read, and the learning rate.
struct Batch<'a> {
    shape: &'a TrainingShape,
    input: LossInput,
    lr: f64,
}

/// The losses of one step on the autodiff graph.
struct StepLosses {
    /// Gradients, one set per loss computed, in the order asked for.
    grads: Vec<GradientsParams>,
    /// Values by [`LossTerm`]; NaN for a loss not computed (inactive, or not this step's).
    values: [f64; 3],
    /// Whether every computed value is finite.
    finite: bool,
}

/// How the loop ended.
pub(super) struct LoopOutcome {
    /// Whether `train.time_limit_s` ended it early.
    pub stopped_by_time_limit: bool,
    /// The last validation pass it ran, if any.
    pub last_validation: Option<Validation>,
    /// Median step time, ms (NaN without steps).
    pub median_step_ms: f64,
}

/// The fixed parts of a run's loop: config, inputs, losses, schedule and devices.
pub(super) struct Trainer<'a> {
    config: &'a TrainConfig,
    inputs: &'a RunInputs,
    terms: Vec<LossTerm>,
    schedule: LearningRateSchedule,
    normal: Normal<f32>,
    /// Columns of a transform: 4 × (handles + the rigid one).
    k4: usize,
    /// The inference device validation runs on.
    base: Device,
    /// The autodiff device the model trains on.
    device: Device,
}

impl<'a> Trainer<'a> {
    /// The loop for `config` on `inputs`, training on `device` (autodiff) and validating on
    /// `base`; `cfg_path` names the config in errors.
    pub(super) fn new(
        config: &'a TrainConfig,
        cfg_path: &Path,
        inputs: &'a RunInputs,
        base: &Device,
        device: Device,
    ) -> Result<Self, TrainError> {
        let t = &config.train;
        let normal =
            Normal::new(0.0f32, t.transform_std as f32).map_err(|e| TrainError::Value {
                path: cfg_path.to_path_buf(),
                key: "train.transform_std".into(),
                value: t.transform_std.to_string(),
                reason: e.to_string(),
            })?;
        Ok(Trainer {
            config,
            inputs,
            terms: config.loss.active(),
            schedule: LearningRateSchedule {
                peak: t.lr,
                final_lr: t.lr_final,
                warmup_steps: ((t.warmup_fraction * t.steps as f64).round() as usize).max(1),
                total_steps: t.steps,
            },
            normal,
            k4: 4 * (config.model.decoder.handles + 1),
            base: base.clone(),
            device,
        })
    }

    /// After a resume, replays the best-checkpoint decision for the checkpoint resumed
    /// from: a crash between a checkpoint and its `best/` update would lose it. Validation
    /// is seeded, so the restored model scores exactly what it scored then. Returns that
    /// pass (also the last validation if no step is left to run).
    pub(super) fn replay_best(
        &self,
        state: &TrainState,
        checkpoints: &mut RunCheckpoints,
    ) -> Result<Option<Validation>, TrainError> {
        let Some(dir) = checkpoints.last.clone() else {
            return Ok(None);
        };
        let v = self.inputs.validation_set.run(&state.model.valid(), self.config, &self.base)?;
        checkpoints.consider_best(&dir, &v, self.config.train.best_metric, state.steps_done)?;
        Ok(Some(v))
    }

    /// Trains from `state` until `train.steps` (or the time limit), logging every step and
    /// checkpointing on the policy's schedule; `progress` sees every step.
    pub(super) fn run(
        &self,
        mut state: TrainState,
        checkpoints: &mut RunCheckpoints,
        logs: &mut RunLogs,
        progress: &mut dyn FnMut(&StepLog),
    ) -> Result<(TrainState, LoopOutcome), TrainError> {
        let t = &self.config.train;
        let started = Instant::now();
        let (mut bad_steps, mut stopped_by_time_limit) = (0, false);
        let mut step_times = Vec::with_capacity(t.steps);
        let mut last_validation = None;
        while state.steps_done < t.steps {
            let step = state.steps_done;
            let step_start = Instant::now();
            let batch = self.draw(&mut state, step);
            // The combiner says which losses this step needs (M-ConFIG: one).
            let which = state.optim.losses_for_step(step);
            let losses = self.forward_losses(&state.model, &batch, &which);
            if !losses.finite {
                bad_steps += 1;
                self.skip_step(logs, step, &losses.values, &batch.shape.name, bad_steps)?;
                continue;
            }
            bad_steps = 0;
            let (next, conflict) =
                state.optim.step_losses(batch.lr, state.model, &which, losses.grads);
            state.model = next;
            state.steps_done += 1;
            let steps_done = state.steps_done;
            let step_ms = step_start.elapsed().as_secs_f64() * 1e3;
            step_times.push(step_ms);
            let (shape, lr, blend) = (batch.shape.name.as_str(), batch.lr, batch.input.blend);
            let row = metrics_row(&losses.values, &self.terms, &conflict);
            logs.step(&StepRecord { step, shape, lr, blend, row, step_ms })?;
            stopped_by_time_limit = t.time_limit_s > 0.0
                && started.elapsed().as_secs_f64() > t.time_limit_s
                && steps_done < t.steps;
            let checkpoint_now =
                checkpoints.policy.due(steps_done, t.steps) || stopped_by_time_limit;
            // Validation first: its rows are on disk before the checkpoint they describe, so
            // a crash between the two leaves rows that the resume drops and redoes, never a
            // checkpoint without them.
            let validation_now = self.validate_if_due(&state, checkpoint_now, logs)?;
            if checkpoint_now {
                self.checkpoint(&state, validation_now.as_ref(), checkpoints, logs)?;
            }
            logs.flush_events()?;
            progress(&StepLog {
                steps_done,
                total_steps: t.steps,
                shape: shape.to_string(),
                lr,
                blend,
                elastic: losses.values[0],
                orthogonality: losses.values[1],
                smoothness: losses.values[2],
                conflict,
                step_ms,
                validation: validation_now.clone(),
            });
            if validation_now.is_some() {
                last_validation = validation_now;
            }
            if stopped_by_time_limit {
                break;
            }
        }
        step_times.sort_by(f64::total_cmp);
        let median_step_ms = step_times.get(step_times.len() / 2).copied().unwrap_or(f64::NAN);
        Ok((state, LoopOutcome { stopped_by_time_limit, last_validation, median_step_ms }))
    }

    /// Draws step `step`'s shape (reshuffling the order at each epoch's start), loss points
    /// and transforms from the state's sampler, in that order.
    fn draw(&self, state: &mut TrainState, step: usize) -> Batch<'a> {
        let t = &self.config.train;
        let shapes = &self.inputs.shapes;
        if step.is_multiple_of(shapes.len()) {
            state.order.shuffle(&mut state.rng);
        }
        let index = state.order[step % shapes.len()];
        let shape = &shapes[index];
        let latents = latents_tensor(&self.inputs.latents[index], &self.device);
        let points = LossPoints::new(
            &shape.draw_points(t.points_per_step, &mut state.rng),
            self.config.loss.fd_step,
            &self.device,
        );
        let rows = 3 * t.transforms_per_step;
        let z: Vec<f32> = (0..rows * self.k4).map(|_| self.normal.sample(&mut state.rng)).collect();
        let z = Tensor::<2>::from_data(TensorData::new(z, [rows, self.k4]), &self.device);
        let blend = step as f64 / t.steps as f64;
        let input = LossInput { latents, points, z, blend };
        Batch { shape, input, lr: self.schedule.at(step) }
    }

    /// The forwards and backwards of the losses `which` (indices into the active losses).
    /// burn has no retain_graph: one forward per loss.
    fn forward_losses(
        &self,
        model: &SkinningDecoder,
        batch: &Batch,
        which: &[usize],
    ) -> StepLosses {
        let mut grads = Vec::with_capacity(which.len());
        let mut finite = true;
        let mut values = [f64::NAN; 3];
        for &i in which {
            let term = self.terms[i];
            let l = loss_term(term, model, &batch.input, &self.config.loss);
            let v = l.clone().into_scalar::<f32>() as f64;
            values[term as usize] = v;
            finite &= v.is_finite();
            grads.push(GradientsParams::from_grads(l.backward(), model));
        }
        StepLosses { grads, values, finite }
    }

    /// Logs a step skipped for a non-finite loss; an error once `bad_steps` in a row reach
    /// `train.max_bad_steps`.
    fn skip_step(
        &self,
        logs: &RunLogs,
        step: usize,
        values: &[f64; 3],
        shape: &str,
        bad_steps: usize,
    ) -> Result<(), TrainError> {
        logs.skipped(&format!(
            "step {step}: non-finite loss (elastic {}, orthogonality {}, smoothness {}) on {shape}; step skipped",
            values[0], values[1], values[2]
        ))?;
        let max = self.config.train.max_bad_steps;
        if bad_steps >= max {
            return Err(TrainError::Diverged {
                step,
                message: format!(
                    "{bad_steps} consecutive non-finite losses (train.max_bad_steps = {max}); the last checkpoint is intact. Lower train.lr or loss.youngs_modulus, or check the shapes"
                ),
            });
        }
        Ok(())
    }

    /// The validation pass after a step, when one is due (at every checkpoint and every
    /// `train.validate_every` steps), written to the logs.
    fn validate_if_due(
        &self,
        state: &TrainState,
        checkpoint_now: bool,
        logs: &mut RunLogs,
    ) -> Result<Option<Validation>, TrainError> {
        let (t, steps_done) = (&self.config.train, state.steps_done);
        if !(checkpoint_now
            || (t.validate_every > 0 && steps_done.is_multiple_of(t.validate_every)))
        {
            return Ok(None);
        }
        let v = self.inputs.validation_set.run(&state.model.valid(), self.config, &self.base)?;
        logs.validation(steps_done, &v)?;
        Ok(Some(v))
    }

    /// Writes the state's checkpoint and, by its `validation`, maybe `checkpoints/best`.
    fn checkpoint(
        &self,
        state: &TrainState,
        validation: Option<&Validation>,
        checkpoints: &mut RunCheckpoints,
        logs: &mut RunLogs,
    ) -> Result<(), TrainError> {
        // The events of the steps this checkpoint covers reach the file before it does: a
        // crash right after the checkpoint must not lose them (the resume starts past them
        // and never writes them again).
        logs.flush_events()?;
        let dir = checkpoints.write(state)?;
        // The best is chosen among checkpoints, by their own validation pass.
        if let Some(v) = validation {
            checkpoints.consider_best(&dir, v, self.config.train.best_metric, state.steps_done)?;
        }
        checkpoints.last = Some(dir);
        Ok(())
    }
}
