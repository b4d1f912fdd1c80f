//! The step loop: each step draws its micro-batches (a shape, loss points and transforms
//! each), computes the forwards of the losses the combiner asks for on this rank's share,
//! averages each loss's gradient over the step, skips a non-finite step, steps the
//! optimiser, logs, and validates and checkpoints when due (rank 0 only writes).

use std::path::Path;
use std::time::Instant;

use burn::module::Module;
use burn::optim::GradientsParams;
use burn::prelude::*;
use burn::tensor::TensorData;
use physskin_model::SkinningDecoder;
use rand::Rng;
use rand::seq::SliceRandom;
use rand_distr::{Distribution, Normal};

use super::AllReduceStats;
use super::checkpoints::RunCheckpoints;
use super::logs::{RunLogs, StepLog, StepRecord, metrics_row};
use super::resume::TrainState;
use crate::distributed::{Collective, check_parameters, owns};
use crate::latents::{FrozenEncoder, latents_tensor};
use crate::loss::{LossInput, loss_term};
use crate::validation::{Validation, ValidationSet};
use crate::{
    CheckpointPolicy, LearningRateSchedule, LossPoints, LossTerm, TrainConfig, TrainError,
    TrainingShape, flatten_gradients, load_shapes,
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

        let frozen = FrozenEncoder::of_run(config, cfg_path, device)?;
        let latents = shapes.iter().map(|s| frozen.latents(s)).collect::<Result<Vec<_>, _>>()?;
        let validation_set = ValidationSet::new(config, &validation, &frozen)?;
        Ok(RunInputs { shapes, latents, validation_set })
    }
}

/// One micro-batch of a step: a shape, its loss points and its transforms, drawn by
/// every rank; only the rank that owns it builds its tensors.
struct MicroBatch<'a> {
    shape: &'a TrainingShape,
    /// The shape's index into the training shapes (and their latents).
    index: usize,
    points: Vec<[f32; 3]>,
    /// 3B × 4(m + 1) transform entries, row-major.
    z: Vec<f32>,
    /// L_modal's volume points (drawn after the rest, and only when it is on, so that a
    /// run without it draws what it always drew).
    volume_points: Option<Vec<[f32; 3]>>,
}

/// One step's draw: its micro-batches, the learning rate, the LE → NH blend and a
/// nested step's prefix (`train.nested_handles`; `None`: all m columns).
struct Batch<'a> {
    micro: Vec<MicroBatch<'a>>,
    lr: f64,
    blend: f64,
    prefix: Option<usize>,
}

impl Batch<'_> {
    /// The step's shapes as `metrics.csv` names them (`a+b` for two micro-batches).
    fn shape_names(&self) -> String {
        self.micro.iter().map(|m| m.shape.name.as_str()).collect::<Vec<_>>().join("+")
    }
}

/// The losses of one step, averaged over its micro-batches and the ranks.
struct StepLosses {
    /// Flattened gradients, one per loss computed, in the order asked for.
    grads: Vec<Vec<f32>>,
    /// Where the gradients live (`None`: no parameter received one).
    device: Option<Device>,
    /// Values by [`LossTerm`]; NaN for a loss not computed (inactive, or not this step's).
    values: [f64; LossTerm::COUNT],
    /// Whether every computed value is finite.
    finite: bool,
    /// Wall time of the gradient all-reduce, ms.
    reduce_ms: f64,
}

/// Where micro-batch slot `slot` of a step comes from in the epoch's shape order, for
/// `per_step` micro-batches over `shapes` shapes: `(reshuffle first, position)`. An epoch
/// is ⌊shapes / per_step⌋ steps of distinct shapes; the few left over sit the epoch out.
fn epoch_slot(step: usize, slot: usize, per_step: usize, shapes: usize) -> (bool, usize) {
    let steps_per_epoch = (shapes / per_step).max(1);
    let within = step % steps_per_epoch;
    (within == 0 && slot == 0, within * per_step + slot)
}

/// How the loop ended.
pub(super) struct LoopOutcome {
    /// Whether `train.time_limit_s` ended it early.
    pub stopped_by_time_limit: bool,
    /// The last validation pass it ran, if any.
    pub last_validation: Option<Validation>,
    /// Median step time, ms (NaN without steps).
    pub median_step_ms: f64,
    /// The gradient all-reduce, with more than one rank.
    pub all_reduce: Option<AllReduceStats>,
}

/// What only rank 0 has: the files a run writes.
pub(super) struct RunWriters<'a> {
    /// The checkpoints.
    pub checkpoints: &'a mut RunCheckpoints,
    /// metrics.csv, validation.csv, TensorBoard.
    pub logs: &'a mut RunLogs,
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
    /// The factor on every transform entry of each column block (weighted nested
    /// training's √c_i; all 1 otherwise, and then the draws are used as drawn).
    column_scales: Option<Vec<f32>>,
    /// Micro-batches per step ([`crate::TrainSettings::micro_batches`]).
    micro_batches: usize,
    /// The inference device validation runs on.
    base: Device,
    /// The autodiff device the model trains on.
    device: Device,
    /// The ranks this run trains with.
    ranks: &'a dyn Collective,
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
        ranks: &'a dyn Collective,
    ) -> Result<Self, TrainError> {
        let t = &config.train;
        let micro_batches = t.micro_batches(ranks.size());
        let bad_count = |reason: String| TrainError::Value {
            path: cfg_path.to_path_buf(),
            key: "train.shapes_per_step".into(),
            value: micro_batches.to_string(),
            reason,
        };
        if !micro_batches.is_multiple_of(ranks.size()) {
            return Err(bad_count(format!(
                "must be a multiple of the {} ranks, so that each takes an equal share (leave it out for one per rank)",
                ranks.size()
            )));
        }
        if micro_batches > inputs.shapes.len() {
            return Err(bad_count(format!(
                "a step takes distinct shapes, and the data has {} training shapes",
                inputs.shapes.len()
            )));
        }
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
            column_scales: t
                .nested_training
                .column_scales(&t.nested_handles, config.model.decoder.handles)
                .map(|c| c.into_iter().map(|x| x as f32).collect()),
            micro_batches,
            base: base.clone(),
            device,
            ranks,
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
    /// checkpointing on the policy's schedule through `writers` (rank 0's; `None` on the
    /// other ranks); `progress` sees every step on rank 0.
    pub(super) fn run(
        &self,
        mut state: TrainState,
        mut writers: Option<RunWriters>,
        progress: &mut dyn FnMut(&StepLog),
    ) -> Result<(TrainState, LoopOutcome), TrainError> {
        let t = &self.config.train;
        let started = Instant::now();
        let (mut bad_steps, mut stopped_by_time_limit) = (0, false);
        let mut step_times = Vec::with_capacity(t.steps);
        let mut reduce_times = Vec::with_capacity(t.steps);
        let mut reduced_floats = 0;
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
                self.skip_step(writers.as_ref(), step, &losses.values, &batch, bad_steps)?;
                continue;
            }
            bad_steps = 0;
            reduce_times.push(losses.reduce_ms);
            reduced_floats = losses.grads.iter().map(Vec::len).sum::<usize>();
            let (next, conflict) = state.optim.step_flat_losses(
                batch.lr,
                state.model,
                &which,
                losses.grads,
                losses.device,
            );
            state.model = next;
            state.steps_done += 1;
            let steps_done = state.steps_done;
            let step_ms = step_start.elapsed().as_secs_f64() * 1e3;
            step_times.push(step_ms);
            // Rank 0's clock decides, so that every rank stops after the same step.
            let mut stop = [(self.ranks.is_root()
                && t.time_limit_s > 0.0
                && started.elapsed().as_secs_f64() > t.time_limit_s
                && steps_done < t.steps) as u8 as f64];
            self.ranks.sum_f64(&mut stop);
            stopped_by_time_limit = stop[0] > 0.0;
            let policy =
                CheckpointPolicy { every: t.checkpoint_every, keep_last: t.keep_checkpoints };
            let checkpoint_now = policy.due(steps_done, t.steps) || stopped_by_time_limit;
            let check_every = t.parameter_check_every;
            if checkpoint_now || (check_every > 0 && steps_done.is_multiple_of(check_every)) {
                check_parameters(self.ranks, &state.model, steps_done)?;
            }
            let Some(w) = writers.as_mut() else {
                if stopped_by_time_limit {
                    break;
                }
                continue;
            };
            let shape = batch.shape_names();
            let (lr, blend) = (batch.lr, batch.blend);
            let row = metrics_row(&losses.values, &self.terms, &conflict);
            w.logs.step(&StepRecord { step, shape: &shape, lr, blend, row, step_ms })?;
            // Validation first: its rows are on disk before the checkpoint they describe, so
            // a crash between the two leaves rows that the resume drops and redoes, never a
            // checkpoint without them.
            let validation_now = self.validate_if_due(&state, checkpoint_now, w.logs)?;
            if checkpoint_now {
                self.checkpoint(&state, validation_now.as_ref(), w)?;
            }
            w.logs.flush_events()?;
            progress(&StepLog {
                steps_done,
                total_steps: t.steps,
                shape,
                lr,
                blend,
                elastic: losses.values[0],
                orthogonality: losses.values[1],
                smoothness: losses.values[2],
                modal: losses.values[3],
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
        let all_reduce = (self.ranks.size() > 1).then(|| AllReduceStats {
            ranks: self.ranks.size(),
            bytes_per_step: 4 * reduced_floats,
            median_ms: median(&mut reduce_times),
        });
        let median_step_ms = median(&mut step_times);
        Ok((
            state,
            LoopOutcome { stopped_by_time_limit, last_validation, median_step_ms, all_reduce },
        ))
    }

    /// Draws step `step`'s micro-batches from the state's sampler: for each, its shape
    /// (reshuffling the order at each epoch's start), loss points and transforms, in that
    /// order. Every rank draws them all, so the samplers stay in step.
    fn draw(&self, state: &mut TrainState, step: usize) -> Batch<'a> {
        let t = &self.config.train;
        let shapes = &self.inputs.shapes;
        let micro = (0..self.micro_batches)
            .map(|slot| {
                let (reshuffle, at) = epoch_slot(step, slot, self.micro_batches, shapes.len());
                if reshuffle {
                    state.order.shuffle(&mut state.rng);
                }
                let index = state.order[at];
                let shape = &shapes[index];
                let points = shape.draw_points(t.points_per_step, &mut state.rng);
                let rows = 3 * t.transforms_per_step;
                let mut z: Vec<f32> =
                    (0..rows * self.k4).map(|_| self.normal.sample(&mut state.rng)).collect();
                if let Some(scales) = &self.column_scales {
                    scale_column_blocks(&mut z, scales);
                }
                let volume_points = self
                    .config
                    .loss
                    .modal_loss
                    .then(|| shape.draw_volume_points(t.points_per_step, &mut state.rng));
                MicroBatch { shape, index, points, z, volume_points }
            })
            .collect();
        // Nested dropout over the fixed prefixes and all m, drawn last so that a run
        // without prefixes draws exactly what it always drew. Weighted nesting trains all
        // m every step.
        let prefix = (!t.nested_handles.is_empty() && self.column_scales.is_none())
            .then(|| {
                let choice = state.rng.random_range(0..=t.nested_handles.len());
                t.nested_handles.get(choice).copied()
            })
            .flatten();
        Batch { micro, lr: self.schedule.at(step), blend: step as f64 / t.steps as f64, prefix }
    }

    /// The forwards and backwards of the losses `which` (indices into the active losses)
    /// on this rank's micro-batches; each loss's flattened gradient and value summed over
    /// them and over the ranks, then divided by the step's micro-batch count. burn has no
    /// retain_graph: one forward per loss.
    fn forward_losses(
        &self,
        model: &SkinningDecoder,
        batch: &Batch,
        which: &[usize],
    ) -> StepLosses {
        let (rank, size) = (self.ranks.rank(), self.ranks.size());
        let mut grads: Vec<Vec<f32>> = vec![Vec::new(); which.len()];
        let mut device = None;
        let mut values = [0.0f64; LossTerm::COUNT];
        for (_, micro) in batch.micro.iter().enumerate().filter(|(j, _)| owns(*j, rank, size)) {
            let input = self.loss_input(micro, batch.blend, batch.prefix);
            for (sum, &i) in grads.iter_mut().zip(which) {
                let term = self.terms[i];
                let l = loss_term(term, model, &input, &self.config.loss);
                values[term as usize] += l.clone().into_scalar::<f32>() as f64;
                let (flat, on) =
                    flatten_gradients(model, &GradientsParams::from_grads(l.backward(), model));
                device = device.or(on);
                if sum.is_empty() {
                    *sum = flat;
                } else {
                    sum.iter_mut().zip(flat).for_each(|(a, b)| *a += b);
                }
            }
        }
        let reduce_start = Instant::now();
        let count = batch.micro.len();
        for sum in &mut grads {
            self.ranks.sum_f32(sum);
            sum.iter_mut().for_each(|x| *x /= count as f32);
        }
        self.ranks.sum_f64(&mut values);
        let reduce_ms = reduce_start.elapsed().as_secs_f64() * 1e3;
        let computed: Vec<usize> = which.iter().map(|&i| self.terms[i] as usize).collect();
        let mut finite = true;
        for (term, v) in values.iter_mut().enumerate() {
            if computed.contains(&term) {
                *v /= count as f64;
                finite &= v.is_finite();
            } else {
                *v = f64::NAN;
            }
        }
        StepLosses { grads, device, values, finite, reduce_ms }
    }

    /// What the losses of `micro` read, as tensors on the training device.
    fn loss_input(&self, micro: &MicroBatch, blend: f64, prefix: Option<usize>) -> LossInput {
        let rows = 3 * self.config.train.transforms_per_step;
        LossInput {
            latents: latents_tensor(&self.inputs.latents[micro.index], &self.device),
            points: LossPoints::new(&micro.points, self.config.loss.fd_step, &self.device),
            volume_points: micro.volume_points.as_ref().map(|p| {
                let fields = match self.config.loss.modal_spectral {
                    0 => None,
                    count => Some(micro.shape.spectral_fields(count)),
                };
                LossPoints::with_fields(
                    p,
                    self.config.loss.fd_step,
                    fields.as_deref(),
                    &self.device,
                )
            }),
            z: Tensor::<2>::from_data(
                TensorData::new(micro.z.clone(), [rows, self.k4]),
                &self.device,
            ),
            blend,
            prefix,
        }
    }

    /// Logs a step skipped for a non-finite loss (rank 0); an error on every rank once
    /// `bad_steps` in a row reach `train.max_bad_steps`.
    fn skip_step(
        &self,
        writers: Option<&RunWriters>,
        step: usize,
        values: &[f64; LossTerm::COUNT],
        batch: &Batch,
        bad_steps: usize,
    ) -> Result<(), TrainError> {
        if let Some(w) = writers {
            w.logs.skipped(&format!(
                "step {step}: non-finite loss (elastic {}, orthogonality {}, smoothness {}, modal {}) on {}; step skipped",
                values[0],
                values[1],
                values[2],
                values[3],
                batch.shape_names()
            ))?;
        }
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
        w: &mut RunWriters,
    ) -> Result<(), TrainError> {
        // The events of the steps this checkpoint covers reach the file before it does: a
        // crash right after the checkpoint must not lose them (the resume starts past them
        // and never writes them again).
        w.logs.flush_events()?;
        let dir = w.checkpoints.write(state)?;
        // The best is chosen among checkpoints, by their own validation pass.
        if let Some(v) = validation {
            w.checkpoints.consider_best(
                &dir,
                v,
                self.config.train.best_metric,
                state.steps_done,
            )?;
        }
        w.checkpoints.last = Some(dir);
        Ok(())
    }
}

/// The median of `times` (NaN for none); sorts them.
fn median(times: &mut [f64]) -> f64 {
    times.sort_by(f64::total_cmp);
    times.get(times.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Multiplies every transform row's column block i (its 4 entries `4i..4i + 4`; rows of
/// `4 · scales.len()` entries) by `scales[i]`.
fn scale_column_blocks(z: &mut [f32], scales: &[f32]) {
    for row in z.chunks_exact_mut(4 * scales.len()) {
        row.iter_mut().enumerate().for_each(|(j, x)| *x *= scales[j / 4]);
    }
}

#[cfg(test)]
mod tests {
    use super::{epoch_slot, scale_column_blocks};

    #[test]
    fn column_blocks_are_scaled_in_every_row() {
        // Two rows of three blocks (two columns and the rigid one).
        let mut z: Vec<f32> = (0..24).map(|i| i as f32).collect();
        scale_column_blocks(&mut z, &[1.0, 0.5, 2.0]);
        for (j, x) in z.iter().enumerate() {
            let want = (j as f32) * [1.0, 0.5, 2.0][(j % 12) / 4];
            assert_eq!(*x, want, "entry {j}");
        }
    }

    #[test]
    fn a_step_takes_distinct_shapes_and_one_shape_a_step_is_the_old_order() {
        for (per_step, shapes) in [(1, 5), (2, 5), (2, 6), (3, 7), (4, 4)] {
            for step in 0..40 {
                let slots: Vec<(bool, usize)> =
                    (0..per_step).map(|j| epoch_slot(step, j, per_step, shapes)).collect();
                let mut at: Vec<usize> = slots.iter().map(|s| s.1).collect();
                at.sort_unstable();
                at.dedup();
                assert_eq!(at.len(), per_step, "distinct positions");
                assert!(at.iter().all(|&p| p < shapes));
                // A reshuffle only before a step's first micro-batch, at an epoch's start.
                assert!(slots.iter().skip(1).all(|s| !s.0));
                assert_eq!(slots[0].0, step % (shapes / per_step) == 0);
            }
        }
        // One shape a step: reshuffle when step is a multiple of the shape count, and the
        // position is step mod shapes (what every earlier run did).
        for step in 0..30 {
            assert_eq!(epoch_slot(step, 0, 1, 7), (step % 7 == 0, step % 7));
        }
    }
}
