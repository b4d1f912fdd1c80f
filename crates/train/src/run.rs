//! The training loop (STYLE.md habit 4: backward → GradientsParams → optimiser step, the
//! model moved in and out), with the resolved config written before step 0, metrics
//! flushed every step and checkpoints on the policy's schedule. A checkpoint holds the
//! model, the optimiser and where the data stream stands, so `--resume` after a crash
//! continues bit for bit as if the run had never stopped.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::Module;
use burn::optim::GradientsParams;
use burn::prelude::*;
use burn::store::ModuleRecord;
use burn::tensor::Bytes;
use burn::tensor::TensorData;
use physskin_model::SkinningDecoder;

use crate::latents::{FrozenEncoder, latents_tensor};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::checkpoint::{CheckpointFiles, CheckpointWriter, StreamState, read_checkpoint};
use crate::error::io_err;
use crate::validation::{Validation, ValidationSet};
use crate::{
    BestMetric, BestRecord, CheckpointPolicy, ConflictFreeOptimizer, ConflictReport, EventLog,
    LearningRateSchedule, LossPoints, LossTerm, OrthogonalityMetrics, TrainConfig, TrainError,
    best_checkpoint, elastic_loss, latest_checkpoint, load_shapes, orthogonality_loss,
    smoothness_loss,
};

/// How a run treats a run directory that already has checkpoints.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// Start at step 0; refused if the run directory already holds checkpoints, so a
    /// finished or crashed run is never overwritten by accident.
    New,
    /// Continue from the newest checkpoint (or from step 0 if there is none yet). The config
    /// must match the run's `config.toml`, except `train.time_limit_s`.
    Resume,
    /// Delete the run's checkpoints and start at step 0.
    Restart,
}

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
    /// Elastic loss (NaN when not computed this step by M-ConFIG).
    pub elastic: f64,
    /// Orthogonality loss (NaN when off, or not computed this step by M-ConFIG).
    pub orthogonality: f64,
    /// Smoothness loss (NaN when off, or not computed this step by M-ConFIG).
    pub smoothness: f64,
    /// Gradient norms and conflict.
    pub conflict: ConflictReport,
    /// Wall time of the step, ms.
    pub step_ms: f64,
    /// The validation pass after this step (at checkpoints and every `validate_every`).
    pub validation: Option<Validation>,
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

    let seed = config.run.seed;
    let (shapes, validation) = load_shapes(&config.data, seed)?;
    let encoder_run = config.model.encoder_run.clone().ok_or_else(|| TrainError::Value {
        path: cfg_path.clone(),
        key: "model.encoder_run".into(),
        value: "(missing)".into(),
        reason: "training needs a pre-trained encoder run".into(),
    })?;
    let frozen = FrozenEncoder::load(&encoder_run, &config.model.encoder, device)?;
    let shape_latents = shapes.iter().map(|s| frozen.latents(s)).collect::<Result<Vec<_>, _>>()?;
    let validation_set = ValidationSet::new(config, &validation, &frozen)?;
    let base = device.clone();
    let device = device.clone().autodiff();
    device.seed(seed);
    let mut model =
        SkinningDecoder::init(&config.model.decoder, config.model.encoder.width, &device);
    let terms = config.loss.active();
    let t = &config.train;
    let betas = (t.mconfig_betas[0], t.mconfig_betas[1]);
    let mut optim = ConflictFreeOptimizer::for_mode(t.combine, terms.len(), betas);
    let schedule = LearningRateSchedule {
        peak: t.lr,
        final_lr: t.lr_final,
        warmup_steps: ((t.warmup_fraction * t.steps as f64).round() as usize).max(1),
        total_steps: t.steps,
    };
    let policy = CheckpointPolicy { every: t.checkpoint_every, keep_last: t.keep_checkpoints };
    let writer = CheckpointWriter::new(&run_dir)?;

    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x9e37_79b9_7f4a_7c15);
    let mut order: Vec<usize> = (0..shapes.len()).collect();
    let mut steps_done = 0;
    let mut last_checkpoint = None;
    if let Some(dir) = resume_from {
        let restored = restore(&dir, model, optim, shapes.len())?;
        (model, optim, order, steps_done) = (restored.0, restored.1, restored.2, restored.4);
        rng.set_word_pos(restored.3);
        last_checkpoint = Some(dir);
    }
    let mut best = best_checkpoint(&run_dir).filter(|(b, _)| b.steps_done <= steps_done);
    let metrics_path = run_dir.join("metrics.csv");
    let mut metrics = open_csv(&metrics_path, METRICS_HEADER, |step| step < steps_done)?;
    let validation_path = run_dir.join("validation.csv");
    let mut validation_csv =
        open_csv(&validation_path, VALIDATION_HEADER, |done| done <= steps_done)?;
    let mut events = if t.tensorboard {
        Some(EventLog::create(
            &run_dir.join("tensorboard"),
            (steps_done > 0).then_some(steps_done),
        )?)
    } else {
        None
    };

    let normal = Normal::new(0.0f32, t.transform_std as f32).map_err(|e| TrainError::Value {
        path: cfg_path.clone(),
        key: "train.transform_std".into(),
        value: t.transform_std.to_string(),
        reason: e.to_string(),
    })?;
    let k4 = 4 * (config.model.decoder.handles + 1);
    // A crash between a checkpoint and its `best/` update would lose that decision: replay
    // it. Validation is seeded, so the restored model scores exactly what it scored then.
    // It is also the last validation if no step is left to run.
    let mut last_validation = None;
    if let Some(dir) = &last_checkpoint {
        let v = validation_set.run(&model.valid(), config, &base)?;
        consider_best(&writer, &mut best, dir, &v, t.best_metric, steps_done)?;
        last_validation = Some(v);
    }
    let started = Instant::now();
    let (mut bad_steps, mut stopped_by_time_limit) = (0, false);
    let mut step_times = Vec::with_capacity(t.steps);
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

        // burn has no retain_graph: one forward per loss (M-ConFIG: one loss per step).
        let which: Vec<usize> = if t.combine.needs_all_losses() {
            (0..terms.len()).collect()
        } else {
            vec![step % terms.len()]
        };
        let mut grads = Vec::with_capacity(which.len());
        let mut finite = true;
        // Losses not computed this step (inactive, or M-ConFIG's others) are logged as NaN.
        let mut values = [f64::NAN; 3];
        for &i in &which {
            let term = terms[i];
            let l =
                loss_term(term, &model, latents.clone(), &points, z.clone(), &config.loss, blend);
            let v = l.clone().into_scalar::<f32>() as f64;
            values[term as usize] = v;
            finite &= v.is_finite();
            grads.push(GradientsParams::from_grads(l.backward(), &model));
        }

        if !finite {
            bad_steps += 1;
            let line = format!(
                "step {step}: non-finite loss (elastic {}, orthogonality {}, smoothness {}) on {}; step skipped",
                values[0], values[1], values[2], shape.name
            );
            eprintln!("{line}");
            let log = run_dir.join("skipped_steps.log");
            std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(&log)
                .and_then(|mut f| writeln!(f, "{line}"))
                .map_err(io_err(&log))?;
            if bad_steps >= t.max_bad_steps {
                return Err(TrainError::Diverged {
                    step,
                    message: format!(
                        "{bad_steps} consecutive non-finite losses (train.max_bad_steps = {}); the last checkpoint is intact. Lower train.lr or loss.youngs_modulus, or check the shapes",
                        t.max_bad_steps
                    ),
                });
            }
            continue;
        }
        bad_steps = 0;
        let (next, conflict) = if t.combine.needs_all_losses() {
            optim.step(lr, model, grads)
        } else {
            optim.step_one(lr, model, which[0], grads.pop().expect("one loss"))
        };
        model = next;
        steps_done += 1;
        let step_ms = step_start.elapsed().as_secs_f64() * 1e3;
        step_times.push(step_ms);
        let index = |want: LossTerm| terms.iter().position(|&x| x == want);
        let norm =
            |want| index(want).and_then(|i| conflict.norms.get(i).copied()).unwrap_or(f64::NAN);
        let pair = |a, b| match (index(a), index(b)) {
            (Some(i), Some(j)) => conflict.cosine(i, j),
            _ => f64::NAN,
        };
        use LossTerm::{Elastic as E, Orthogonality as O, Smoothness as S};
        let row = [
            values[0],
            values[1],
            values[2],
            norm(E),
            norm(O),
            norm(S),
            pair(E, O),
            pair(E, S),
            pair(O, S),
            conflict.update_norm,
        ];
        writeln!(
            metrics,
            "{step},{},{lr:.6e},{blend:.4},{},{step_ms:.1}",
            shape.name,
            row.iter().map(|v| format!("{v:e}")).collect::<Vec<_>>().join(",")
        )
        .map_err(io_err(&metrics_path))?;
        if let Some(ev) = events.as_mut() {
            let names = METRICS_HEADER.split(',').skip(4);
            for (name, v) in names.zip(row) {
                if v.is_finite() {
                    ev.scalar(&tensorboard_tag(name), v, steps_done)?;
                }
            }
            ev.scalar("train/lr", lr, steps_done)?;
            ev.scalar("train/blend", blend, steps_done)?;
            ev.scalar("train/step_ms", step_ms, steps_done)?;
        }
        stopped_by_time_limit = t.time_limit_s > 0.0
            && started.elapsed().as_secs_f64() > t.time_limit_s
            && steps_done < t.steps;
        let checkpoint_now = policy.due(steps_done, t.steps) || stopped_by_time_limit;
        // Validation first: its rows are on disk before the checkpoint they describe, so a
        // crash between the two leaves rows that the resume drops and redoes, never a
        // checkpoint without them.
        let validation_now = if checkpoint_now
            || (t.validate_every > 0 && steps_done.is_multiple_of(t.validate_every))
        {
            let v = validation_set.run(&model.valid(), config, &base)?;
            for (name, m, loss) in &v.per_shape {
                writeln!(
                    validation_csv,
                    "{steps_done},{name},{},{:.6},{:.6},{:.6},{loss:e}",
                    m.points, m.omega, m.kappa_log, m.h_spec
                )
                .map_err(io_err(&validation_path))?;
            }
            if let Some(ev) = events.as_mut() {
                for (tag, value) in [
                    ("validation/loss", v.mean_loss),
                    ("validation/omega_orth_e2", 100.0 * v.mean_omega),
                    ("validation/kappa_log", v.mean_kappa_log),
                    ("validation/h_spec", v.mean_h_spec),
                ] {
                    if value.is_finite() {
                        ev.scalar(tag, value, steps_done)?;
                    }
                }
            }
            Some(v)
        } else {
            None
        };
        let checkpoint = if checkpoint_now {
            // The events of the steps this checkpoint covers reach the file before it does:
            // a crash right after the checkpoint must not lose them (the resume starts past
            // them and never writes them again).
            if let Some(ev) = events.as_mut() {
                ev.flush()?;
            }
            let files = CheckpointFiles {
                model: model
                    .clone()
                    .into_record()
                    .into_bytes()
                    .map_err(|e| ckpt_err(&run_dir, e))?
                    .to_vec(),
                optimizer: optim.inner().into_bytes().map_err(|e| ckpt_err(&run_dir, e))?.to_vec(),
                combiner: optim.combiner_state(),
            };
            let stream =
                StreamState { rng_word_pos: rng.get_word_pos().to_string(), order: order.clone() };
            Some(writer.write(steps_done, &files, &stream, &policy)?)
        } else {
            None
        };
        // The best is chosen among checkpoints, by their own validation pass.
        if let (Some(dir), Some(v)) = (&checkpoint, &validation_now) {
            consider_best(&writer, &mut best, dir, v, t.best_metric, steps_done)?;
        }
        if checkpoint.is_some() {
            last_checkpoint = checkpoint;
        }
        if let Some(ev) = events.as_mut() {
            ev.flush()?;
        }
        progress(&StepLog {
            steps_done,
            total_steps: t.steps,
            shape: shape.name.clone(),
            lr,
            blend,
            elastic: values[0],
            orthogonality: values[1],
            smoothness: values[2],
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

    let last_validation = match last_validation {
        Some(v) => v,
        None => validation_set.run(&model.valid(), config, &base)?,
    };
    step_times.sort_by(f64::total_cmp);
    Ok(TrainSummary {
        run_dir,
        steps_done,
        stopped_by_time_limit,
        last_checkpoint: last_checkpoint.ok_or_else(|| TrainError::Checkpoint {
            path: config.run_dir(),
            message: "no step completed, so no checkpoint was written".into(),
        })?,
        best,
        validation: last_validation.per_shape.into_iter().map(|(n, m, _)| (n, m)).collect(),
        median_step_ms: step_times.get(step_times.len() / 2).copied().unwrap_or(f64::NAN),
    })
}

const METRICS_HEADER: &str = "step,shape,lr,blend,elastic,orthogonality,smoothness,grad_norm_elastic,grad_norm_orthogonality,grad_norm_smoothness,cos_elastic_orthogonality,cos_elastic_smoothness,cos_orthogonality_smoothness,update_norm,step_ms";
const VALIDATION_HEADER: &str = "steps_done,shape,points,omega,kappa_log,h_spec,validation_loss";

/// The TensorBoard tag of a metrics.csv column: `loss/…`, `grad_norm/…`, `conflict/…`.
fn tensorboard_tag(column: &str) -> String {
    if let Some(rest) = column.strip_prefix("grad_norm_") {
        format!("grad_norm/{rest}")
    } else if let Some(rest) = column.strip_prefix("cos_") {
        format!("conflict/cos_{rest}")
    } else if column == "update_norm" {
        "train/update_norm".into()
    } else {
        format!("loss/{column}")
    }
}

/// One loss term's value on the autodiff graph.
pub(crate) fn loss_term(
    term: LossTerm,
    model: &SkinningDecoder,
    latents: Tensor<3>,
    points: &LossPoints,
    z: Tensor<2>,
    loss: &crate::LossConfig,
    blend: f64,
) -> Tensor<1> {
    match term {
        LossTerm::Elastic => elastic_loss(model, latents, points, z, loss, blend),
        LossTerm::Orthogonality => orthogonality_loss(model, latents, points, loss),
        LossTerm::Smoothness => smoothness_loss(model, latents, points, loss),
    }
}

/// Loads a checkpoint into a freshly initialised model and optimiser: what `--resume` does,
/// with every mismatch (damaged file, other architecture, other data split) named.
fn restore(
    dir: &Path,
    model: SkinningDecoder,
    optim: ConflictFreeOptimizer,
    shapes: usize,
) -> Result<(SkinningDecoder, ConflictFreeOptimizer, Vec<usize>, u128, usize), TrainError> {
    let ckpt = read_checkpoint(dir)?;
    let bad = |message: String| TrainError::Checkpoint { path: dir.to_path_buf(), message };
    let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(ckpt.model))
        .map_err(|e| bad(format!("model.bpk is not a readable burnpack record: {e}")))?;
    let model = model
        .try_load_record(record)
        .map_err(|e| bad(format!("model.bpk does not match the config's [model.decoder]: {e}")))?;
    let optim = optim
        .with_state(Bytes::from_bytes_vec(ckpt.optimizer), &ckpt.combiner)
        .map_err(|e| bad(format!("optimizer.bin / combiner.bin do not restore: {e}")))?;
    let mut sorted = ckpt.order.clone();
    sorted.sort_unstable();
    if sorted != (0..shapes).collect::<Vec<_>>() {
        return Err(bad(format!(
            "written for a training split of {} shapes, the config's data has {shapes}; resume with the data the run started with",
            ckpt.order.len()
        )));
    }
    Ok((model, optim, ckpt.order, ckpt.rng_word_pos, ckpt.steps_done))
}

/// Whether `--resume` could continue from checkpoint directory `dir` under `config` (with
/// `shapes` training shapes): the checks and loads it does, without the data or encoder.
/// Returns the checkpoint's step count.
pub fn check_resumable(
    config: &TrainConfig,
    dir: &Path,
    shapes: usize,
    device: &Device,
) -> Result<usize, TrainError> {
    let device = device.clone().autodiff();
    let model = SkinningDecoder::init(&config.model.decoder, config.model.encoder.width, &device);
    let t = &config.train;
    let optim = ConflictFreeOptimizer::for_mode(
        t.combine,
        config.loss.active().len(),
        (t.mconfig_betas[0], t.mconfig_betas[1]),
    );
    restore(dir, model, optim, shapes).map(|r| r.4)
}

/// Checks the run directory against `start` and returns the checkpoint to resume from.
fn prepare_run_dir(
    config: &TrainConfig,
    run_dir: &Path,
    start: Start,
) -> Result<Option<PathBuf>, TrainError> {
    let latest = latest_checkpoint(run_dir).ok();
    match (start, latest) {
        (Start::New, Some((step, _))) => Err(TrainError::Checkpoint {
            path: run_dir.to_path_buf(),
            message: format!(
                "this run already has a checkpoint at step {step}; pass --resume to continue it, --restart to discard it, or choose another run.name"
            ),
        }),
        (Start::Restart, _) => {
            for sub in
                ["checkpoints", "metrics.csv", "validation.csv", "skipped_steps.log", "tensorboard"]
            {
                let p = run_dir.join(sub);
                let gone =
                    if p.is_dir() { std::fs::remove_dir_all(&p) } else { std::fs::remove_file(&p) };
                match gone {
                    Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                        return Err(TrainError::Io { path: p, source: e });
                    }
                    _ => {}
                }
            }
            Ok(None)
        }
        (Start::Resume, Some((_, dir))) => {
            let stored_path = run_dir.join("config.toml");
            let stored = std::fs::read_to_string(&stored_path).map_err(io_err(&stored_path))?;
            let differences = config_differences(&stored, &config.to_toml()?);
            if !differences.is_empty() {
                return Err(TrainError::Checkpoint {
                    path: stored_path,
                    message: format!(
                        "the config differs from the one this run was started with ({}); resume with the original config or start a new run",
                        differences.join(", ")
                    ),
                });
            }
            Ok(Some(dir))
        }
        (Start::New | Start::Resume, None) => Ok(None),
    }
}

/// Dotted keys whose values differ between two resolved configs, `train.time_limit_s`
/// aside (extending a time-limited run is what resuming is for).
fn config_differences(stored: &str, current: &str) -> Vec<String> {
    fn walk(prefix: &str, a: Option<&toml::Value>, b: Option<&toml::Value>, out: &mut Vec<String>) {
        match (a, b) {
            (Some(toml::Value::Table(x)), Some(toml::Value::Table(y))) => {
                let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
                for k in keys {
                    let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                    walk(&key, x.get(k), y.get(k), out);
                }
            }
            (x, y) if x == y => {}
            (x, y) => {
                if prefix != "train.time_limit_s" {
                    let show =
                        |v: Option<&toml::Value>| v.map_or("(absent)".into(), |v| v.to_string());
                    out.push(format!("{prefix}: was {}, now {}", show(x), show(y)));
                }
            }
        }
    }
    let parse = |t: &str| t.parse::<toml::Table>().map(toml::Value::Table).ok();
    match (parse(stored), parse(current)) {
        (Some(a), Some(b)) => {
            let mut out = Vec::new();
            walk("", Some(&a), Some(&b), &mut out);
            out
        }
        _ => vec!["the run's config.toml is not readable TOML".into()],
    }
}

/// Makes `checkpoint` the run's best if its validation beats the best so far.
fn consider_best(
    writer: &CheckpointWriter,
    best: &mut Option<(BestRecord, PathBuf)>,
    checkpoint: &Path,
    validation: &Validation,
    metric: BestMetric,
    steps_done: usize,
) -> Result<(), TrainError> {
    let value = validation.metric(metric);
    if value.is_finite() && best.as_ref().is_none_or(|(b, _)| value < b.value) {
        let record = BestRecord { metric: metric.name().into(), value, steps_done };
        let path = writer.write_best(checkpoint, &record)?;
        *best = Some((record, path));
    }
    Ok(())
}

/// Opens a per-step CSV (`metrics.csv`, `validation.csv`) for appending after a resume:
/// rows whose first field fails `keep` (later steps, or a half-written last row from a
/// crash) are dropped, so the file matches the checkpoint.
fn open_csv(
    path: &Path,
    header: &str,
    keep: impl Fn(usize) -> bool,
) -> Result<std::fs::File, TrainError> {
    let mut text = format!("{header}\n");
    let old = std::fs::read_to_string(path).unwrap_or_default();
    if old.lines().next() == Some(header) {
        for line in old.lines().skip(1) {
            let fields = line.split(',').count();
            let step = line.split(',').next().and_then(|s| s.parse::<usize>().ok());
            if fields == header.split(',').count() && step.is_some_and(&keep) {
                text.push_str(line);
                text.push('\n');
            }
        }
    }
    write_replacing(path, text.as_bytes())?;
    std::fs::OpenOptions::new().append(true).open(path).map_err(io_err(path))
}

/// Writes a file under a temporary name and renames it into place.
fn write_replacing(path: &Path, bytes: &[u8]) -> Result<(), TrainError> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).map_err(io_err(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io_err(path))
}

fn ckpt_err(run: &std::path::Path, e: impl std::fmt::Display) -> TrainError {
    TrainError::Checkpoint { path: run.to_path_buf(), message: format!("cannot serialise: {e}") }
}
