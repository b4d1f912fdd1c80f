//! Encoder pre-training by occupancy reconstruction (PAPER.md §2): the perceiver encoder
//! and a light query decoder predict inside/outside at the prepared occupancy queries
//! (labels from the winding-number test), BCE; validation IoU on the held-out shapes. The
//! run writes `encoder.bpk`, which training then uses frozen.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use burn::tensor::TensorData;
use physskin_geom::{PreparedShape, decode_prepared};
use physskin_model::{
    EncoderInput, OccupancyDecoder, ShapeEncoder, binary_cross_entropy_with_logits,
};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::augment::{CubeSymmetry, random_encoder_rows};
use crate::checkpoint::CheckpointWriter;
use crate::error::io_err;
use crate::{
    CheckpointPolicy, LearningRateSchedule, ModelSection, PretrainConfig, PretrainData, TrainError,
};

/// A prepared shape with its split.
struct Entry {
    name: String,
    shape: PreparedShape,
}

/// Reads `index.tsv` of a prepared directory; returns (train, validation) shapes.
fn load_prepared(data: &PretrainData) -> Result<(Vec<Entry>, Vec<Entry>), TrainError> {
    let index = data.prepared.join("index.tsv");
    let text = std::fs::read_to_string(&index).map_err(|e| TrainError::Data {
        path: data.prepared.clone(),
        message: format!("cannot read index.tsv ({e}); make it with `physskin data prepare --manifest <manifest.tsv> --out {}`", data.prepared.display()),
    })?;
    let (mut train, mut val) = (Vec::new(), Vec::new());
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split('\t').collect();
        if f.len() < 4 || f[2].is_empty() {
            continue; // a shape that failed to prepare; index.tsv says why
        }
        // The samples sit beside index.tsv (prepare writes them there); the path as written
        // is relative to wherever prepare ran, so another working directory or a moved
        // folder would miss it.
        let written = PathBuf::from(f[2]);
        let path = written
            .file_name()
            .map(|n| data.prepared.join(n))
            .filter(|p| p.is_file())
            .unwrap_or(written);
        let bytes = std::fs::read(&path).map_err(io_err(&path))?;
        let (shape, _, _) = decode_prepared(&bytes, &path)?;
        let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        if f[1] == "train" {
            train.push(Entry { name, shape });
        } else {
            val.push(Entry { name, shape });
        }
    }
    if data.max_shapes > 0 {
        train.truncate(data.max_shapes);
    }
    if train.is_empty() {
        return Err(TrainError::Data {
            path: index,
            message: "no prepared training shapes (split = train)".into(),
        });
    }
    if val.is_empty() {
        // No val split: hold out the last training shape rather than report nothing.
        val.extend(train.pop());
        if train.is_empty() {
            return Err(TrainError::Data {
                path: index,
                message: "need at least two prepared shapes".into(),
            });
        }
    }
    Ok((train, val))
}

/// Occupancy IoU of the predicted inside set against the labels.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct OccupancyIou {
    /// Over all queries (half near the surface, half uniform): stricter than `volume`, as
    /// half its queries lie within a few σ of the boundary.
    pub all: f64,
    /// Over the uniform queries only: volumetric IoU as Occupancy Networks define it, the
    /// measure the encoder's target (≥ 0.90) is stated in.
    pub volume: f64,
    /// Over the near-surface queries only (σ = 0.02 of the half-size): the boundary.
    pub near_surface: f64,
}

impl OccupancyIou {
    fn mean(items: impl Iterator<Item = OccupancyIou> + Clone) -> OccupancyIou {
        let n = items.clone().count().max(1) as f64;
        let sum = |f: fn(&OccupancyIou) -> f64| items.clone().map(|x| f(&x)).sum::<f64>() / n;
        OccupancyIou {
            all: sum(|x| x.all),
            volume: sum(|x| x.volume),
            near_surface: sum(|x| x.near_surface),
        }
    }
}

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

fn tensor1(v: Vec<f32>, device: &Device) -> Tensor<1> {
    let n = v.len();
    Tensor::from_data(TensorData::new(v, [n]), device)
}

fn points_tensor(p: &[physskin_geom::Vec3], device: &Device) -> Tensor<2> {
    let v: Vec<f32> = p.iter().flat_map(|q| [q.x as f32, q.y as f32, q.z as f32]).collect();
    Tensor::from_data(TensorData::new(v, [p.len(), 3]), device)
}

/// IoU of the predicted inside set against the labels, over all of a shape's queries and
/// over each kind, from the fixed encoder input (no augmentation).
fn shape_iou(
    encoder: &ShapeEncoder,
    decoder: &OccupancyDecoder,
    e: &Entry,
    cfg: &ModelSection,
    device: &Device,
) -> OccupancyIou {
    let input = EncoderInput::from_samples(&e.shape.samples, &cfg.encoder, device);
    let at = encoder.latent_positions(&input);
    let latents = encoder.forward(input);
    let logits = decoder.forward(latents, at, points_tensor(&e.shape.occupancy_points, device));
    let pred = logits.into_data().convert::<f32>().try_into_vec::<f32>().unwrap_or_default();
    // [inter, union] over all, uniform and near-surface queries.
    let mut counts = [[0usize; 2]; 3];
    for (i, (p, &l)) in pred.iter().zip(&e.shape.occupancy_labels).enumerate() {
        let p = *p > 0.0;
        let kind = if PreparedShape::is_uniform_query(i) { 1 } else { 2 };
        for c in [0, kind] {
            counts[c][0] += usize::from(p && l);
            counts[c][1] += usize::from(p || l);
        }
    }
    let iou =
        |[inter, union]: [usize; 2]| if union == 0 { 1.0 } else { inter as f64 / union as f64 };
    OccupancyIou { all: iou(counts[0]), volume: iou(counts[1]), near_surface: iou(counts[2]) }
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
    let p = &config.pretrain;
    let ad = device.clone().autodiff();
    ad.seed(config.run.seed);
    #[derive(Module, Debug)]
    struct Occupancy {
        encoder: ShapeEncoder,
        decoder: OccupancyDecoder,
    }
    let mut model = Occupancy {
        encoder: ShapeEncoder::init(&config.model.encoder, &ad),
        decoder: OccupancyDecoder::init(&config.model.encoder, &p.decoder, &ad),
    };
    let mut optim = AdamConfig::new().init();
    let schedule = LearningRateSchedule {
        peak: p.lr,
        final_lr: p.lr_final,
        warmup_steps: ((p.warmup_fraction * p.steps as f64) as usize).max(1),
        total_steps: p.steps,
    };
    let policy = CheckpointPolicy { every: p.checkpoint_every, keep_last: p.keep_checkpoints };
    let writer = CheckpointWriter::new(&run_dir)?;
    let metrics_path = run_dir.join("metrics.csv");
    let mut metrics = std::fs::File::create(&metrics_path).map_err(io_err(&metrics_path))?;
    writeln!(metrics, "step,shape,lr,bce,accuracy,validation_iou,validation_volume_iou,step_ms")
        .map_err(io_err(&metrics_path))?;
    let mut rng = ChaCha8Rng::seed_from_u64(config.run.seed ^ 0x5eed_0cc0);
    let mut order: Vec<usize> = (0..train.len()).collect();
    let start = Instant::now();
    let (mut steps_done, mut cursor) = (0, 0usize);
    let mut last_iou = (OccupancyIou::default(), Vec::new());
    while steps_done < p.steps {
        let t0 = Instant::now();
        let mut loss_sum: Option<Tensor<1>> = None;
        let (mut hits, mut total) = (0usize, 0usize);
        let mut names = Vec::with_capacity(p.shapes_per_step);
        for _ in 0..p.shapes_per_step {
            if cursor % train.len() == 0 {
                order.shuffle(&mut rng);
            }
            let e = &train[order[cursor % train.len()]];
            cursor += 1;
            names.push(e.name.as_str());
            let symmetry = if p.symmetry_augmentation {
                CubeSymmetry::random(&mut rng)
            } else {
                CubeSymmetry::IDENTITY
            };
            let enc = &config.model.encoder;
            let rows = if p.random_input_subsets {
                random_encoder_rows(&e.shape.samples, enc.input_points, &symmetry, &mut rng)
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
            let input = EncoderInput::from_rows(&rows, enc, &ad);
            let at = model.encoder.latent_positions(&input);
            let latents = model.encoder.forward(input);
            let logits = model.decoder.forward(latents, at, points_tensor(&pts, &ad));
            let pred = logits
                .clone()
                .detach()
                .into_data()
                .convert::<f32>()
                .try_into_vec::<f32>()
                .unwrap_or_default();
            hits += pred.iter().zip(&labels).filter(|(x, y)| (**x > 0.0) == (**y > 0.5)).count();
            total += labels.len();
            let l = binary_cross_entropy_with_logits(logits, tensor1(labels, &ad));
            loss_sum = Some(match loss_sum {
                Some(acc) => acc + l,
                None => l,
            });
        }
        let Some(loss_sum) = loss_sum else {
            return Err(TrainError::Value {
                path: cfg_path.clone(),
                key: "pretrain.shapes_per_step".into(),
                value: p.shapes_per_step.to_string(),
                reason: "must be at least 1".into(),
            });
        };
        let loss = loss_sum.div_scalar(p.shapes_per_step as f64);
        let accuracy = hits as f64 / total.max(1) as f64;
        let bce = loss.clone().into_scalar::<f32>() as f64;
        if !bce.is_finite() {
            return Err(TrainError::Diverged {
                step: steps_done,
                message: format!("BCE = {bce} on {}; lower pretrain.lr", names.join(", ")),
            });
        }
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = optim.step(schedule.at(steps_done), model, grads);
        steps_done += 1;
        let out_of_time = p.time_limit_s > 0.0 && start.elapsed().as_secs_f64() > p.time_limit_s;
        let validate = steps_done % p.validate_every == 0 || steps_done == p.steps || out_of_time;
        let iou = validate.then(|| {
            let enc = model.encoder.valid();
            let dec = model.decoder.valid();
            let per: Vec<(String, OccupancyIou)> = val
                .iter()
                .map(|v| (v.name.clone(), shape_iou(&enc, &dec, v, &config.model, device)))
                .collect();
            let mean = OccupancyIou::mean(per.iter().map(|x| x.1));
            last_iou = (mean, per);
            mean
        });
        let step_ms = t0.elapsed().as_secs_f64() * 1e3;
        writeln!(
            metrics,
            "{},{},{:.6e},{bce:.6},{accuracy:.4},{},{},{step_ms:.1}",
            steps_done - 1,
            names.join(" "),
            schedule.at(steps_done - 1),
            iou.map_or(String::new(), |v| format!("{:.4}", v.all)),
            iou.map_or(String::new(), |v| format!("{:.4}", v.volume))
        )
        .map_err(io_err(&metrics_path))?;
        progress(&PretrainLog {
            steps_done,
            total_steps: p.steps,
            bce,
            accuracy,
            validation_iou: iou,
            step_ms,
        });
        if policy.due(steps_done, p.steps) || out_of_time {
            let bytes = model.clone().into_record().into_bytes().map_err(|e| {
                TrainError::Checkpoint { path: run_dir.clone(), message: e.to_string() }
            })?;
            let ob = optim.into_bytes().map_err(|e| TrainError::Checkpoint {
                path: run_dir.clone(),
                message: e.to_string(),
            })?;
            let stream = crate::checkpoint::StreamState {
                rng_word_pos: rng.get_word_pos().to_string(),
                order: order.clone(),
            };
            let files = crate::checkpoint::CheckpointFiles {
                model: bytes.to_vec(),
                optimizer: ob.to_vec(),
                combiner: Vec::new(),
            };
            writer.write(steps_done, &files, &stream, &policy)?;
        }
        if out_of_time {
            break;
        }
    }
    let (enc, dec) = (model.encoder.valid(), model.decoder.valid());
    let seen: Vec<OccupancyIou> =
        train.iter().take(16).map(|e| shape_iou(&enc, &dec, e, &config.model, device)).collect();
    let train_iou = OccupancyIou::mean(seen.iter().copied());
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
    Ok(PretrainSummary {
        run_dir,
        encoder: encoder_path,
        steps_done,
        validation_iou: last_iou.0,
        per_shape: last_iou.1,
        train_iou,
        seconds: start.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_prepared_folder_is_read_from_anywhere_and_after_a_move() {
        let dir =
            std::env::temp_dir().join(format!("physskin-prepared-move-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let shapes = dir.join("shapes");
        physskin_geom::write_procedural_corpus(&shapes, 3, 1).unwrap();
        let first = dir.join("prepared");
        let prep = physskin_geom::PrepareConfig { occupancy_points: 50, ..Default::default() };
        physskin_geom::prepare_corpus(&shapes.join("manifest.tsv"), &first, &prep, &|_, _, _| {})
            .unwrap();
        let moved = dir.join("elsewhere");
        std::fs::rename(&first, &moved).unwrap();
        let data = PretrainData { prepared: moved, max_shapes: 0 };
        let (train, val) = load_prepared(&data).unwrap();
        assert_eq!(train.len() + val.len(), 3);
        assert!(train.iter().chain(&val).all(|e| e.shape.occupancy_points.len() == 50));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
