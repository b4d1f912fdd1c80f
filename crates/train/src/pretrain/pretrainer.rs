//! The pre-training loop: each step draws `shapes_per_step` shapes (each mapped by a cube
//! symmetry, its encoder input a random subset), averages their BCEs, steps Adam, logs,
//! and validates and checkpoints when due.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::Module;
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use physskin_model::{
    EncoderInput, OccupancyDecoder, ShapeEncoder, binary_cross_entropy_with_logits,
};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::PretrainLog;
use super::corpus::Entry;
use super::iou::{OccupancyIou, points_tensor, shape_iou, tensor1};
use crate::augment::{CubeSymmetry, random_encoder_rows};
use crate::checkpoint::{CheckpointFiles, CheckpointWriter, StreamState};
use crate::error::io_err;
use crate::{CheckpointPolicy, LearningRateSchedule, PretrainConfig, TrainError};

/// The encoder with the occupancy decoder it is pre-trained through.
#[derive(Module, Debug)]
pub(super) struct Occupancy {
    /// The perceiver encoder (what pre-training keeps).
    pub encoder: ShapeEncoder,
    /// The occupancy query decoder (pre-training only).
    pub decoder: OccupancyDecoder,
}

impl Occupancy {
    /// Both modules freshly initialised on `device` (seed it first).
    pub(super) fn init(config: &PretrainConfig, device: &Device) -> Self {
        Occupancy {
            encoder: ShapeEncoder::init(&config.model.encoder, device),
            decoder: OccupancyDecoder::init(
                &config.model.encoder,
                &config.pretrain.decoder,
                device,
            ),
        }
    }
}

/// The training data stream: the sampler and where it stands in the shuffled order.
pub(super) struct Sampler {
    rng: ChaCha8Rng,
    order: Vec<usize>,
    cursor: usize,
}

impl Sampler {
    /// The stream over `shapes` training shapes, seeded from `run.seed`.
    pub(super) fn new(seed: u64, shapes: usize) -> Self {
        Sampler {
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_0cc0),
            order: (0..shapes).collect(),
            cursor: 0,
        }
    }

    /// The next shape's index (reshuffling the order at each pass's start).
    fn next_shape(&mut self) -> usize {
        let n = self.order.len();
        if self.cursor.is_multiple_of(n) {
            self.order.shuffle(&mut self.rng);
        }
        let i = self.order[self.cursor % n];
        self.cursor += 1;
        i
    }
}

/// One step's mean BCE on the graph, with what the log reports of it.
struct StepLoss<'e> {
    loss: Tensor<1>,
    accuracy: f64,
    names: Vec<&'e str>,
}

/// The last validation: the mean IoU and the IoU per validation shape.
pub(super) type ValidationIou = (OccupancyIou, Vec<(String, OccupancyIou)>);

/// The fixed parts of a pre-training run's loop.
pub(super) struct Pretrainer<'a> {
    config: &'a PretrainConfig,
    cfg_path: &'a Path,
    run_dir: PathBuf,
    schedule: LearningRateSchedule,
    policy: CheckpointPolicy,
    writer: CheckpointWriter,
    /// The autodiff device the model trains on.
    device: Device,
    /// The inference device validation runs on.
    base: Device,
}

impl<'a> Pretrainer<'a> {
    /// The loop of `config`, writing to `run_dir`, training on `device` (autodiff) and
    /// validating on `base`; `cfg_path` names the config in errors.
    pub(super) fn new(
        config: &'a PretrainConfig,
        cfg_path: &'a Path,
        run_dir: &Path,
        device: Device,
        base: &Device,
    ) -> Result<Self, TrainError> {
        let p = &config.pretrain;
        Ok(Pretrainer {
            config,
            cfg_path,
            run_dir: run_dir.to_path_buf(),
            schedule: LearningRateSchedule {
                peak: p.lr,
                final_lr: p.lr_final,
                warmup_steps: ((p.warmup_fraction * p.steps as f64) as usize).max(1),
                total_steps: p.steps,
            },
            policy: CheckpointPolicy { every: p.checkpoint_every, keep_last: p.keep_checkpoints },
            writer: CheckpointWriter::new(run_dir)?,
            device,
            base: base.clone(),
        })
    }

    /// Trains `model` until `pretrain.steps` (or the time limit), writing `metrics.csv`
    /// and checkpoints; `progress` sees every step. Returns the model, the steps taken and
    /// the last validation.
    pub(super) fn run(
        &self,
        mut model: Occupancy,
        train: &[Entry],
        val: &[Entry],
        start: Instant,
        progress: &mut dyn FnMut(&PretrainLog),
    ) -> Result<(Occupancy, usize, ValidationIou), TrainError> {
        let p = &self.config.pretrain;
        let mut optim = p.adam.config().init();
        let metrics_path = self.run_dir.join("metrics.csv");
        let mut metrics = File::create(&metrics_path).map_err(io_err(&metrics_path))?;
        writeln!(
            metrics,
            "step,shape,lr,bce,accuracy,validation_iou,validation_volume_iou,step_ms"
        )
        .map_err(io_err(&metrics_path))?;
        let mut sampler = Sampler::new(self.config.run.seed, train.len());
        let mut steps_done = 0;
        let mut last_iou = (OccupancyIou::default(), Vec::new());
        while steps_done < p.steps {
            let t0 = Instant::now();
            let step = self.step_loss(&model, train, &mut sampler)?;
            let bce = step.loss.clone().into_scalar::<f32>() as f64;
            if !bce.is_finite() {
                return Err(TrainError::Diverged {
                    step: steps_done,
                    message: format!("BCE = {bce} on {}; lower pretrain.lr", step.names.join(", ")),
                });
            }
            let grads = GradientsParams::from_grads(step.loss.backward(), &model);
            model = optim.step(self.schedule.at(steps_done), model, grads);
            steps_done += 1;
            let out_of_time =
                p.time_limit_s > 0.0 && start.elapsed().as_secs_f64() > p.time_limit_s;
            let validate =
                steps_done % p.validate_every == 0 || steps_done == p.steps || out_of_time;
            let iou = validate.then(|| {
                last_iou = self.validation_iou(&model, val);
                last_iou.0
            });
            let step_ms = t0.elapsed().as_secs_f64() * 1e3;
            writeln!(
                metrics,
                "{},{},{:.6e},{bce:.6},{:.4},{},{},{step_ms:.1}",
                steps_done - 1,
                step.names.join(" "),
                self.schedule.at(steps_done - 1),
                step.accuracy,
                iou.map_or(String::new(), |v| format!("{:.4}", v.all)),
                iou.map_or(String::new(), |v| format!("{:.4}", v.volume))
            )
            .map_err(io_err(&metrics_path))?;
            progress(&PretrainLog {
                steps_done,
                total_steps: p.steps,
                bce,
                accuracy: step.accuracy,
                validation_iou: iou,
                step_ms,
            });
            if self.policy.due(steps_done, p.steps) || out_of_time {
                self.checkpoint(&model, &optim, &sampler, steps_done)?;
            }
            if out_of_time {
                break;
            }
        }
        Ok((model, steps_done, last_iou))
    }

    /// The mean BCE of one step over `pretrain.shapes_per_step` shapes drawn from
    /// `sampler`, with the step's accuracy and shape names.
    fn step_loss<'e>(
        &self,
        model: &Occupancy,
        train: &'e [Entry],
        sampler: &mut Sampler,
    ) -> Result<StepLoss<'e>, TrainError> {
        let p = &self.config.pretrain;
        let mut loss_sum: Option<Tensor<1>> = None;
        let (mut hits, mut total) = (0usize, 0usize);
        let mut names = Vec::with_capacity(p.shapes_per_step);
        for _ in 0..p.shapes_per_step {
            let e = &train[sampler.next_shape()];
            names.push(e.name.as_str());
            let (logits, labels) = self.shape_logits(model, e, &mut sampler.rng);
            let pred = logits
                .clone()
                .detach()
                .into_data()
                .convert::<f32>()
                .try_into_vec::<f32>()
                .unwrap_or_default();
            hits += pred.iter().zip(&labels).filter(|(x, y)| (**x > 0.0) == (**y > 0.5)).count();
            total += labels.len();
            let l = binary_cross_entropy_with_logits(logits, tensor1(labels, &self.device));
            loss_sum = Some(match loss_sum {
                Some(acc) => acc + l,
                None => l,
            });
        }
        let Some(loss_sum) = loss_sum else {
            return Err(TrainError::Value {
                path: self.cfg_path.to_path_buf(),
                key: "pretrain.shapes_per_step".into(),
                value: p.shapes_per_step.to_string(),
                reason: "must be at least 1".into(),
            });
        };
        let loss = loss_sum.div_scalar(p.shapes_per_step as f64);
        Ok(StepLoss { loss, accuracy: hits as f64 / total.max(1) as f64, names })
    }

    /// One shape's logits at `pretrain.queries_per_step` random queries, and their labels:
    /// the shape, its normals and its queries mapped by a random cube symmetry (with
    /// `symmetry_augmentation`), the encoder reading a random subset of the samples (with
    /// `random_input_subsets`). Draws from `rng` in that order.
    fn shape_logits(
        &self,
        model: &Occupancy,
        e: &Entry,
        rng: &mut ChaCha8Rng,
    ) -> (Tensor<1>, Vec<f32>) {
        let p = &self.config.pretrain;
        let symmetry = if p.symmetry_augmentation {
            CubeSymmetry::random(rng)
        } else {
            CubeSymmetry::IDENTITY
        };
        let enc = &self.config.model.encoder;
        let rows = if p.random_input_subsets {
            random_encoder_rows(&e.shape.samples, enc.input_points, &symmetry, rng)
        } else {
            let rows = e.shape.samples.encoder_input(enc.input_points);
            rows.iter().map(|r| symmetry.apply_row(r)).collect()
        };
        let n = e.shape.occupancy_points.len();
        let pick: Vec<usize> =
            (0..p.queries_per_step.min(n)).map(|_| rng.random_range(0..n)).collect();
        let pts: Vec<physskin_geom::Vec3> =
            pick.iter().map(|&i| symmetry.apply(&e.shape.occupancy_points[i])).collect();
        let labels: Vec<f32> =
            pick.iter().map(|&i| f32::from(u8::from(e.shape.occupancy_labels[i]))).collect();
        let input = EncoderInput::from_rows(&rows, enc, &self.device);
        let at = model.encoder.latent_positions(&input);
        let latents = model.encoder.forward(input);
        (model.decoder.forward(latents, at, points_tensor(&pts, &self.device)), labels)
    }

    /// IoU of `model` (made an inference model) on every validation shape, and their mean.
    fn validation_iou(&self, model: &Occupancy, val: &[Entry]) -> ValidationIou {
        let enc = model.encoder.valid();
        let dec = model.decoder.valid();
        let per: Vec<(String, OccupancyIou)> = val
            .iter()
            .map(|v| (v.name.clone(), shape_iou(&enc, &dec, v, &self.config.model, &self.base)))
            .collect();
        (OccupancyIou::mean(per.iter().map(|x| x.1)), per)
    }

    /// Writes the checkpoint of step `steps_done`: the model, Adam's state and the stream.
    fn checkpoint(
        &self,
        model: &Occupancy,
        optim: &ModuleOptimizer,
        sampler: &Sampler,
        steps_done: usize,
    ) -> Result<(), TrainError> {
        let bad = |e: &dyn std::fmt::Display| TrainError::Checkpoint {
            path: self.run_dir.clone(),
            message: e.to_string(),
        };
        let files = CheckpointFiles {
            model: model.clone().into_record().into_bytes().map_err(|e| bad(&e))?.to_vec(),
            optimizer: optim.into_bytes().map_err(|e| bad(&e))?.to_vec(),
            combiner: Vec::new(),
        };
        let stream = StreamState {
            rng_word_pos: sampler.rng.get_word_pos().to_string(),
            order: sampler.order.clone(),
        };
        self.writer.write(steps_done, &files, &stream, &self.policy).map(|_| ())
    }
}
