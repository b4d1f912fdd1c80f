//! What a training run leaves behind (issue 5): TensorBoard events that read back to the
//! values in metrics.csv, a best checkpoint matching validation.csv, M-ConFIG's moments
//! surviving a resume bit for bit, and the loss switches of the ablations.

use std::path::Path;

use burn::prelude::Device;
use physskin_tests::{quick_encoder, temp_dir, test_device};
use physskin_train::{BestRecord, Start, TrainConfig, best_checkpoint, read_scalars, train};

fn config(dir: &Path, name: &str, shapes: &Path, encoder: &Path, extra: &str) -> TrainConfig {
    let text = format!(
        "[run]\nname = {name:?}\nout_dir = {:?}\nseed = 4\n[data]\ndir = {:?}\n\
         validation_shapes = 2\ninterior_resolution = 12\nsurface_points = 600\n\
         [model]\nencoder_run = {:?}\n[model.decoder]\nhandles = 4\nwidth = 16\nheads = 2\n\
         handle_tokens = 4\nmlp = [32]\n{extra}",
        dir.display().to_string(),
        shapes.display().to_string(),
        encoder.display().to_string()
    );
    TrainConfig::from_toml(&text, Path::new("runs.toml")).unwrap()
}

const TRAIN: &str = "[train]\nsteps = 12\npoints_per_step = 100\ntransforms_per_step = 16\n\
                     checkpoint_every = 4\nkeep_checkpoints = 5\nlog_every = 100\nvalidation_points = 200\n";

fn csv(path: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| l.split(',').map(String::from).collect())
        .collect()
}

#[test]
fn events_best_checkpoint_m_config_resume_and_loss_switches() {
    let dir = temp_dir("train-runs");
    let device = test_device();
    let shapes = dir.join("procedural");
    physskin_geom::write_procedural_corpus(&shapes, 6, 9).unwrap();
    let encoder = quick_encoder(&dir, &shapes, &device);

    // ConFIG over the three losses: TensorBoard holds what metrics.csv holds.
    let cfg = config(&dir, "full", &shapes, &encoder, &format!("{TRAIN}validate_every = 6\n"));
    let summary = train(&cfg, &device, Start::Restart, &mut |_| {}).unwrap();
    let run = dir.join("full");
    events_hold_the_metrics(&run);
    let best = best_is_the_lowest_validation(&run);
    assert_eq!(summary.best.unwrap().0, best);
    resume_repairs_a_crash_in_the_best_update(&run, &cfg, &best, &device);
    m_config_resumes_bit_for_bit(&dir, &shapes, &encoder, &device);
    loss_switches_leave_the_elastic_loss(&dir, &shapes, &encoder, &device);
}

/// TensorBoard's scalars are metrics.csv's values, step by step.
fn events_hold_the_metrics(run: &Path) {
    let rows = csv(&run.join("metrics.csv"));
    let header = &rows[0];
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let scalars = read_scalars(&run.join("tensorboard")).unwrap();
    for (column, tag) in [
        ("elastic", "loss/elastic"),
        ("orthogonality", "loss/orthogonality"),
        ("smoothness", "loss/smoothness"),
        ("grad_norm_smoothness", "grad_norm/smoothness"),
        ("cos_elastic_orthogonality", "conflict/cos_elastic_orthogonality"),
    ] {
        let events = &scalars[tag];
        assert_eq!(events.len(), 12, "{tag}");
        for (row, (step, value)) in rows[1..].iter().zip(events) {
            let want: f64 = row[col(column)].parse().unwrap();
            assert_eq!(*step as usize, row[0].parse::<usize>().unwrap() + 1);
            assert!(want.is_finite(), "{column} = {want}");
            assert!((*value as f64 - want).abs() <= 1e-6 * want.abs().max(1e-30), "{tag}");
        }
    }
    // A validation pass at every checkpoint (4, 8, 12) and every validate_every (6, 12).
    assert_eq!(scalars["validation/loss"].len(), 4);
}

/// The best checkpoint is the checkpoint with the lowest mean validation loss.
fn best_is_the_lowest_validation(run: &Path) -> BestRecord {
    let v = csv(&run.join("validation.csv"));
    let mut means: Vec<(usize, f64)> = Vec::new();
    for r in &v[1..] {
        let step: usize = r[0].parse().unwrap();
        let loss: f64 = r[6].parse().unwrap();
        match means.last_mut() {
            Some((s, m)) if *s == step => *m += loss / 2.0,
            _ => means.push((step, loss / 2.0)),
        }
    }
    assert_eq!(means.iter().map(|m| m.0).collect::<Vec<_>>(), vec![4, 6, 8, 12]);
    // The best is among the checkpoints only (step 6 was a validation without one).
    let lowest = means
        .iter()
        .cloned()
        .filter(|m| m.0 != 6)
        .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
    let (best, best_dir) = best_checkpoint(run).unwrap();
    assert_eq!((best.steps_done, best.metric.as_str()), (lowest.0, "validation_loss"));
    assert!((best.value - lowest.1).abs() <= 1e-5 * lowest.1.abs(), "{best:?} vs {lowest:?}");
    assert_eq!(physskin_train::verify_checkpoint(&best_dir).unwrap(), lowest.0);

    best
}

/// A crash inside the best update (old best moved aside, new one not yet renamed in) is
/// repaired by the resume, which also replays the last checkpoint's best decision.
fn resume_repairs_a_crash_in_the_best_update(
    run: &Path,
    cfg: &TrainConfig,
    best: &BestRecord,
    device: &Device,
) {
    let checkpoints = run.join("checkpoints");
    std::fs::rename(checkpoints.join("best"), checkpoints.join(".best.old")).unwrap();
    train(cfg, device, Start::Resume, &mut |_| {}).unwrap();
    assert_eq!(best_checkpoint(run).unwrap().0, *best);
    assert!(!checkpoints.join(".best.old").exists());
    let step = physskin_train::verify_checkpoint(&checkpoints.join("best")).unwrap();
    assert_eq!(step, best.steps_done);
}

/// M-ConFIG: one loss per step; its moments are checkpointed, so resuming from step 8
/// after losing the step-12 checkpoint repeats the uninterrupted run exactly.
fn m_config_resumes_bit_for_bit(dir: &Path, shapes: &Path, encoder: &Path, device: &Device) {
    let m_train = format!("{TRAIN}combine = \"m-config\"\n");
    let reference = config(dir, "m_ref", shapes, encoder, &m_train);
    train(&reference, device, Start::Restart, &mut |_| {}).unwrap();
    let cut = config(dir, "m_cut", shapes, encoder, &m_train);
    train(&cut, device, Start::Restart, &mut |_| {}).unwrap();
    let last = dir.join("m_cut/checkpoints/step_00000012");
    assert!(std::fs::metadata(last.join("combiner.bin")).unwrap().len() > 1000);
    std::fs::remove_dir_all(&last).unwrap();
    let mut resumed_at = None;
    train(&cut, device, Start::Resume, &mut |s| {
        resumed_at.get_or_insert(s.steps_done);
    })
    .unwrap();
    assert_eq!(resumed_at, Some(9));
    for file in ["metrics.csv", "validation.csv"] {
        let strip = |p: &Path| -> Vec<Vec<String>> {
            let step_ms = csv(p)[0].iter().position(|h| h == "step_ms");
            csv(p)
                .into_iter()
                .map(|mut r| {
                    if let Some(i) = step_ms {
                        r.remove(i);
                    }
                    r
                })
                .collect()
        };
        assert_eq!(
            strip(&dir.join("m_cut").join(file)),
            strip(&dir.join("m_ref").join(file)),
            "{file}"
        );
    }
}

/// The ablation switches: no orthogonality and no smoothness loss leaves the elastic one.
fn loss_switches_leave_the_elastic_loss(
    dir: &Path,
    shapes: &Path,
    encoder: &Path,
    device: &Device,
) {
    let off = format!("{TRAIN}[loss]\northo_loss = false\n");
    assert!(
        TrainConfig::from_toml(
            &format!("[model]\nencoder_run = {:?}\n{off}", encoder.display().to_string()),
            Path::new("x.toml")
        )
        .unwrap_err()
        .to_string()
        .contains("ortho_loss")
    );
    let off =
        format!("{TRAIN}tensorboard = false\n[loss]\north_loss = false\nsmooth_loss = false\n");
    let cfg = config(dir, "elastic_only", shapes, encoder, &off);
    train(&cfg, device, Start::Restart, &mut |s| {
        assert!(s.elastic.is_finite() && s.orthogonality.is_nan() && s.smoothness.is_nan());
    })
    .unwrap();
    assert!(!dir.join("elastic_only/tensorboard").exists());
    modal_loss_trains_and_picks_the_best(dir, shapes, encoder, device);
}

/// L_modal (`loss.modal_loss`) trains beside the paper's three, its value and gradient norm
/// reach metrics.csv and TensorBoard, and `best_metric = "modal"` keeps the checkpoint with
/// the lowest mean log eigenvalue in validation.csv. A mode count out of range is refused.
fn modal_loss_trains_and_picks_the_best(
    dir: &Path,
    shapes: &Path,
    encoder: &Path,
    device: &Device,
) {
    let bad = format!(
        "[model]\nencoder_run = {:?}\n{TRAIN}[loss]\nmodal_loss = true\nmodal_modes = 0\n",
        encoder.display().to_string()
    );
    let err = TrainConfig::from_toml(&bad, Path::new("x.toml")).unwrap_err().to_string();
    assert!(err.contains("loss.modal_modes"), "{err}");
    let on = format!("{TRAIN}best_metric = \"modal\"\n[loss]\nmodal_loss = true\n");
    let cfg = config(dir, "modal", shapes, encoder, &on);
    train(&cfg, device, Start::Restart, &mut |s| {
        assert!(s.modal.is_finite() && s.elastic.is_finite(), "modal {}", s.modal);
    })
    .unwrap();
    let run = dir.join("modal");
    let rows = csv(&run.join("metrics.csv"));
    let col = |name: &str| rows[0].iter().position(|h| h == name).unwrap();
    let scalars = read_scalars(&run.join("tensorboard")).unwrap();
    for (row, (_, value)) in rows[1..].iter().zip(&scalars["loss/modal"]) {
        let want: f64 = row[col("modal")].parse().unwrap();
        assert!(want.is_finite() && (*value as f64 - want).abs() <= 1e-5 * want.abs());
        assert!(row[col("grad_norm_modal")].parse::<f64>().unwrap() > 0.0);
    }
    let v = csv(&run.join("validation.csv"));
    let at = v[0].iter().position(|h| h == "modal_log").unwrap();
    let mut means: Vec<(usize, f64)> = Vec::new();
    for r in &v[1..] {
        let (step, value): (usize, f64) = (r[0].parse().unwrap(), r[at].parse().unwrap());
        assert!(value.is_finite(), "{r:?}");
        match means.last_mut() {
            Some((s, m)) if *s == step => *m += value / 2.0,
            _ => means.push((step, value / 2.0)),
        }
    }
    let lowest =
        means.iter().cloned().fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
    let (best, _) = best_checkpoint(&run).unwrap();
    assert_eq!((best.steps_done, best.metric.as_str()), (lowest.0, "modal"));
    assert!((best.value - lowest.1).abs() <= 1e-5 * lowest.1.abs(), "{best:?} vs {lowest:?}");
}

/// The per-object Simplicits baseline: one shape, an MLP on X alone; it exports, loads in
/// the runtime and gives the same W whatever the latents.
#[test]
fn per_object_baseline_trains_exports_and_ignores_the_latents() {
    let dir = temp_dir("per-object");
    let device = test_device();
    let shapes = dir.join("procedural");
    physskin_geom::write_procedural_corpus(&shapes, 3, 2).unwrap();
    let encoder = quick_encoder(&dir, &shapes, &device);
    let shape = shapes.join("shape_0001_sphere.obj");
    let text = format!(
        "[run]\nname = \"simplicits\"\nout_dir = {:?}\n[data]\nshape = {:?}\n\
         interior_resolution = 12\nsurface_points = 600\n[model]\nencoder_run = {:?}\n\
         [model.decoder]\nhandles = 4\nwidth = 16\nheads = 2\nhandle_tokens = 4\nmlp = [32]\n\
         oni = false\n[model.decoder.per_object]\nwidth = 16\nlayers = 2\n{TRAIN}combine = \"sum\"\n",
        dir.display().to_string(),
        shape.display().to_string(),
        encoder.display().to_string()
    );
    let cfg = TrainConfig::from_toml(&text, Path::new("simplicits.toml")).unwrap();
    let summary = train(&cfg, &device, Start::Restart, &mut |_| {}).unwrap();
    assert_eq!(summary.validation.len(), 1, "its one shape validates too");
    assert_eq!(summary.validation[0].0, "shape_0001_sphere");
    let model = dir.join("simplicits.psk");
    let header = physskin_train::export_best(&dir.join("simplicits"), &model, &device).unwrap();
    assert_eq!(header.provenance.training_shapes, 1);
    assert!(header.model.decoder.per_object.is_some());
    let loaded = physskin_runtime::LoadedModel::load(&model, &device).unwrap();
    use burn::prelude::*;
    let pts = Tensor::<2>::from_data(
        burn::tensor::TensorData::new(vec![0.1f32, 0.2, -0.3, 0.4, 0.0, 0.1], [2, 3]),
        &device,
    );
    let k = loaded.header.model.encoder.latents;
    let w = loaded.header.model.encoder.width;
    let a = loaded.field.decode(Tensor::zeros([1, k, w], &device), pts.clone());
    let b = loaded.field.decode(Tensor::ones([1, k, w], &device), pts);
    let (a, b) = (
        a.into_data().try_into_vec::<f32>().unwrap(),
        b.into_data().try_into_vec::<f32>().unwrap(),
    );
    assert_eq!(a, b);
    assert!(a.iter().any(|v| *v != 0.0));
}
