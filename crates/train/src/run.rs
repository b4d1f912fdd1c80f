//! The training loop (STYLE.md habit 4: backward → GradientsParams → optimiser step, the
//! model moved in and out), with the resolved config written before step 0, metrics
//! flushed every step and checkpoints on the policy's schedule.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use burn::tensor::TensorData;
use nalgebra::DMatrix;
use physskin_model::SkinningDecoder;

use crate::latents::{FrozenEncoder, latents_tensor};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::checkpoint::CheckpointWriter;
use crate::error::io_err;
use crate::{
    CheckpointPolicy, ConflictFreeOptimizer, ConflictReport, LearningRateSchedule, LossPoints,
    OrthogonalityMetrics, TrainConfig, TrainError, elastic_loss, load_shapes, orthogonality_loss,
    orthogonality_metrics,
};

/// Consecutive non-finite steps tolerated (skipped) before the run stops.
const MAX_BAD_STEPS: usize = 10;

/// One optimiser step, as reported to the caller's progress callback.
#[derive(Debug, Clone)]
pub struct StepLog {
    /// Steps done after this one.
    pub steps_done: usize,
    /// Planned steps.
    pub total_steps: usize,
    /// Shape trained on.
    pub shape: String,
    /// Learning rate used.
    pub lr: f64,
    /// LE → NH blend t.
    pub blend: f64,
    /// Elastic loss.
    pub elastic: f64,
    /// Orthogonality loss.
    pub orthogonality: f64,
    /// Gradient norms and conflict.
    pub conflict: ConflictReport,
    /// Wall time of the step, ms.
    pub step_ms: f64,
}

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
    /// Validation metrics per held-out shape.
    pub validation: Vec<(String, OrthogonalityMetrics)>,
    /// Median step time, ms.
    pub median_step_ms: f64,
}

/// Runs a training job on `device` (autodiff is enabled here). `progress` sees every step.
pub fn train(
    config: &TrainConfig,
    device: &Device,
    progress: &mut dyn FnMut(&StepLog),
) -> Result<TrainSummary, TrainError> {
    let run_dir = config.run_dir();
    std::fs::create_dir_all(&run_dir).map_err(io_err(&run_dir))?;
    let cfg_path = run_dir.join("config.toml");
    std::fs::write(&cfg_path, config.to_toml()).map_err(io_err(&cfg_path))?;

    let seed = config.run.seed;
    let (shapes, validation) = load_shapes(&config.data, seed)?;
    let encoder_run =
        config.model.encoder_run.clone().expect("validated: training has an encoder run");
    let frozen = FrozenEncoder::load(&encoder_run, &config.model.encoder, device)?;
    let shape_latents = shapes.iter().map(|s| frozen.latents(s)).collect::<Result<Vec<_>, _>>()?;
    let validation_latents =
        validation.iter().map(|s| frozen.latents(s)).collect::<Result<Vec<_>, _>>()?;
    let base = device.clone();
    let device = device.clone().autodiff();
    device.seed(seed);
    let mut model =
        SkinningDecoder::init(&config.model.decoder, config.model.encoder.width, &device);
    let mut optim = ConflictFreeOptimizer::new(AdamConfig::new().init(), config.train.combine);
    let t = &config.train;
    let schedule = LearningRateSchedule {
        peak: t.lr,
        final_lr: t.lr_final,
        warmup_steps: ((t.warmup_fraction * t.steps as f64).round() as usize).max(1),
        total_steps: t.steps,
    };
    let policy = CheckpointPolicy { every: t.checkpoint_every, keep_last: t.keep_checkpoints };
    let writer = CheckpointWriter::new(&run_dir)?;
    let metrics_path = run_dir.join("metrics.csv");
    let mut metrics = std::fs::File::create(&metrics_path).map_err(io_err(&metrics_path))?;
    writeln!(metrics, "step,shape,lr,blend,elastic,orthogonality,grad_norm_elastic,grad_norm_orthogonality,grad_cosine,update_norm,step_ms")
        .map_err(io_err(&metrics_path))?;

    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x9e37_79b9_7f4a_7c15);
    let normal = Normal::new(0.0f32, t.transform_std as f32).expect("std validated positive");
    let k4 = 4 * (config.model.decoder.handles + 1);
    let mut order: Vec<usize> = (0..shapes.len()).collect();
    let started = Instant::now();
    let (mut steps_done, mut bad_steps, mut stopped_by_time_limit) = (0, 0, false);
    let mut step_times = Vec::with_capacity(t.steps);
    let mut last_checkpoint = None;
    while steps_done < t.steps {
        let step = steps_done;
        let step_start = Instant::now();
        if step % shapes.len() == 0 {
            order.shuffle(&mut rng);
        }
        let index = order[step % shapes.len()];
        let shape = &shapes[index];
        let latents = latents_tensor(&shape_latents[index], &device);
        let points = LossPoints::new(
            &shape.draw_points(t.points_per_step, &mut rng),
            config.loss.fd_step,
            &device,
        );
        let z: Vec<f32> =
            (0..3 * t.transforms_per_step * k4).map(|_| normal.sample(&mut rng)).collect();
        let z =
            Tensor::<2>::from_data(TensorData::new(z, [3 * t.transforms_per_step, k4]), &device);
        let blend = step as f64 / t.steps as f64;
        let lr = schedule.at(step);

        // burn has no retain_graph: one forward per loss.
        let le = elastic_loss(&model, latents.clone(), &points, z, &config.loss, blend);
        let elastic = le.clone().into_scalar::<f32>() as f64;
        let g_elastic = GradientsParams::from_grads(le.backward(), &model);
        let lo = orthogonality_loss(&model, latents, &points, &config.loss);
        let orthogonality = lo.clone().into_scalar::<f32>() as f64;
        let g_orth = GradientsParams::from_grads(lo.backward(), &model);

        if !(elastic.is_finite() && orthogonality.is_finite()) {
            bad_steps += 1;
            eprintln!(
                "step {step}: non-finite loss (elastic {elastic}, orthogonality {orthogonality}) on {}; step skipped",
                shape.name
            );
            if bad_steps >= MAX_BAD_STEPS {
                return Err(TrainError::Diverged {
                    step,
                    message: format!(
                        "{MAX_BAD_STEPS} consecutive non-finite losses; lower train.lr or check the shapes"
                    ),
                });
            }
            continue;
        }
        bad_steps = 0;
        let (next, conflict) = optim.step(lr, model, vec![g_elastic, g_orth]);
        model = next;
        steps_done += 1;
        let step_ms = step_start.elapsed().as_secs_f64() * 1e3;
        step_times.push(step_ms);
        writeln!(
            metrics,
            "{step},{},{lr:.6e},{blend:.4},{elastic:.6e},{orthogonality:.6e},{:.6e},{:.6e},{:.4},{:.6e},{step_ms:.1}",
            shape.name, conflict.norms[0], conflict.norms[1], conflict.cosine, conflict.update_norm
        )
        .map_err(io_err(&metrics_path))?;
        progress(&StepLog {
            steps_done,
            total_steps: t.steps,
            shape: shape.name.clone(),
            lr,
            blend,
            elastic,
            orthogonality,
            conflict,
            step_ms,
        });
        stopped_by_time_limit = t.time_limit_s > 0.0
            && started.elapsed().as_secs_f64() > t.time_limit_s
            && steps_done < t.steps;
        if policy.due(steps_done, t.steps) || stopped_by_time_limit {
            let model_bytes =
                model.clone().into_record().into_bytes().map_err(|e| ckpt_err(&run_dir, e))?;
            let optim_bytes = optim.inner().into_bytes().map_err(|e| ckpt_err(&run_dir, e))?;
            last_checkpoint =
                Some(writer.write(steps_done, &model_bytes, &optim_bytes, &policy)?);
        }
        if stopped_by_time_limit {
            break;
        }
    }

    let validation_path = run_dir.join("validation.csv");
    let mut csv = String::from("steps_done,shape,points,omega,kappa_log,h_spec\n");
    let mut results = Vec::new();
    for (i, shape) in validation.iter().enumerate() {
        let mut vrng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(1000 + i as u64));
        let pts = shape.draw_points(t.validation_points, &mut vrng);
        let m =
            orthogonality_metrics(&weights_at(&model.valid(), &validation_latents[i], &pts, &base));
        csv.push_str(&format!(
            "{steps_done},{},{},{:.6},{:.6},{:.6}\n",
            shape.name, m.points, m.omega, m.kappa_log, m.h_spec
        ));
        results.push((shape.name.clone(), m));
    }
    std::fs::write(&validation_path, csv).map_err(io_err(&validation_path))?;
    step_times.sort_by(f64::total_cmp);
    Ok(TrainSummary {
        run_dir,
        steps_done,
        stopped_by_time_limit,
        last_checkpoint: last_checkpoint.ok_or_else(|| TrainError::Checkpoint {
            path: config.run_dir(),
            message: "no step completed, so no checkpoint was written".into(),
        })?,
        validation: results,
        median_step_ms: step_times.get(step_times.len() / 2).copied().unwrap_or(f64::NAN),
    })
}

fn ckpt_err(run: &std::path::Path, e: impl std::fmt::Display) -> TrainError {
    TrainError::Checkpoint { path: run.to_path_buf(), message: format!("cannot serialise: {e}") }
}

/// The learned raw weights at `points`, N × m, in f64 (the rigid column is excluded from
/// the metrics, PAPER.md §5).
fn weights_at(
    model: &SkinningDecoder,
    latents: &(Vec<f32>, [usize; 3]),
    points: &[[f32; 3]],
    device: &Device,
) -> DMatrix<f64> {
    let n = points.len();
    let pts = Tensor::<2>::from_data(
        TensorData::new(points.iter().flatten().copied().collect::<Vec<f32>>(), [n, 3]),
        device,
    );
    let raw = model.forward(latents_tensor(latents, device), pts);
    let m = raw.dims()[1];
    let v = raw.into_data().convert::<f32>().try_into_vec::<f32>().unwrap_or_default();
    DMatrix::from_row_iterator(n, m, v.into_iter().map(f64::from))
}
