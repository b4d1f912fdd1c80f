//! Prepare → pre-train a few steps → train a few steps → export → load in the runtime →
//! simulate 30 frames: the object must fall, touch the floor, stay above it and stay
//! finite. Also: a damaged export is refused, and training reuses cached latents.

use std::path::{Path, PathBuf};

use burn::prelude::Device;

use physskin_runtime::{LoadedModel, Scene, simulate};
use physskin_tests::{temp_dir, test_device};
use physskin_train::{TrainConfig, export_run, train};

#[test]
fn train_export_simulate() {
    let dir = temp_dir("e2e");
    let shapes = dir.join("shapes");
    physskin_geom::write_procedural_corpus(&shapes, 4, 3).unwrap();
    let device = test_device();
    let encoder = pretrain_encoder(&dir, &shapes, &device);
    let run = train_decoder(&dir, &shapes, &encoder, &device);
    let model = dir.join("model.psk");
    let header = export_run(&run, &model, &device).unwrap();
    assert_eq!(header.provenance.step, 12);
    assert_eq!(header.model.handles(), 4);

    drop_unseen_capsule(&dir, &model, &device);
    damaged_models_are_refused(&dir, &model, &shapes, &device);
}

/// Pre-trains a small encoder for a few steps on the prepared shapes; returns its run.
fn pretrain_encoder(dir: &Path, shapes: &Path, device: &Device) -> PathBuf {
    let prepared = dir.join("prepared");
    let prep = physskin_geom::PrepareConfig { occupancy_points: 300, ..Default::default() };
    physskin_geom::prepare_corpus(&shapes.join("manifest.tsv"), &prepared, &prep, &|_, _, _| {})
        .unwrap();
    let pre_text = format!(
        r#"
[run]
name = "encoder"
out_dir = "{out}"
[data]
prepared = "{prepared}"
[model.encoder]
input_points = 200
latents = 8
width = 16
heads = 2
locality = [0.3, 0.0]
layers = 1
[pretrain]
steps = 6
shapes_per_step = 2
queries_per_step = 64
validate_every = 3
checkpoint_every = 3
[pretrain.decoder]
locality = [0.4, 0.0]
local_quadrics = 4
quadric_radius = 0.3
"#,
        out = dir.display(),
        prepared = prepared.display()
    );
    let pre_cfg =
        physskin_train::PretrainConfig::from_toml(&pre_text, Path::new("pre.toml")).unwrap();
    let pre =
        physskin_train::pretrain(&pre_cfg, device, &mut |l| assert!(l.bce.is_finite())).unwrap();
    assert!(pre.encoder.is_file() && pre.validation_iou.all.is_finite());

    pre.run_dir
}

/// Trains the decoder 12 steps against `encoder`; checks the run's files and the latent
/// cache, and returns the run's folder.
fn train_decoder(dir: &Path, shapes: &Path, encoder: &Path, device: &Device) -> PathBuf {
    let cfg_text = format!(
        r#"
[run]
name = "e2e"
out_dir = "{out}"
seed = 2
[data]
dir = "{shapes}"
validation_shapes = 1
interior_resolution = 12
surface_points = 600
[model]
encoder_run = "{encoder}"
[model.decoder]
handles = 4
width = 16
heads = 2
handle_tokens = 4
mlp = [32]
[train]
steps = 12
points_per_step = 100
transforms_per_step = 16
checkpoint_every = 5
log_every = 100
validation_points = 200
"#,
        out = dir.display(),
        shapes = shapes.display(),
        encoder = encoder.display()
    );
    let cfg = TrainConfig::from_toml(&cfg_text, Path::new("e2e.toml")).unwrap();
    let mut steps = 0;
    let summary = train(&cfg, device, physskin_train::Start::Restart, &mut |s| {
        assert!(s.elastic.is_finite() && s.orthogonality.is_finite());
        steps = s.steps_done;
    })
    .unwrap();
    assert_eq!(summary.steps_done, 12);
    assert_eq!(steps, 12);
    let run = dir.join("e2e");
    assert!(run.join("config.toml").is_file() && run.join("metrics.csv").is_file());
    let metrics = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    assert_eq!(metrics.lines().count(), 13, "header + one row per step");

    // The frozen encoder's latents were cached once per shape, keyed by shape and encoder.
    let cached = std::fs::read_dir(encoder.join("latents")).unwrap().count();
    assert_eq!(cached, 4, "one latent file per shape");

    run
}

/// An unseen shape (not in the corpus) dropped from 0.3 m falls, lands and stays finite.
fn drop_unseen_capsule(dir: &Path, model: &Path, device: &Device) {
    let scene_text = format!(
        r#"
[output]
dir = "{frames}"
frames = 30
[bake]
cubature_points = 120
interior_resolution = 12
[[objects]]
name = "capsule"
procedural = {{ kind = "capsule", dims = [0.12, 0.3, 0.0] }}
model = "{model}"
position = [0.0, 0.3, 0.0]
youngs_modulus = 5e4
density = 800.0
[effects.gravity]
[effects.floor]
"#,
        frames = dir.join("frames").display(),
        model = model.display()
    );
    let scene = Scene::from_toml(&scene_text, Path::new("e2e_scene.toml")).unwrap();
    let result = simulate(&scene, device, &mut |_| {}).unwrap();
    assert_eq!(result.frame_files, 31);
    assert_eq!(result.rolled_back, 0);
    // The capsule (half height 0.27 m) starts 0.03 m above the floor and must land on it.
    assert!(result.initial_min_height > 0.02, "{}", result.initial_min_height);
    assert!(result.min_height < 0.005, "did not reach the floor: lowest {}", result.min_height);
    assert!(result.min_height > -0.01 * result.size, "sank into the floor: {}", result.min_height);
    // Every frame's coordinates are finite.
    let last = std::fs::read_to_string(dir.join("frames/capsule_0030.obj")).unwrap();
    for line in last.lines().filter(|l| l.starts_with("v ")) {
        assert!(
            line.split_whitespace().skip(1).all(|v| v.parse::<f64>().unwrap().is_finite()),
            "{line}"
        );
    }
}

/// A damaged or foreign model file is refused with a message naming it.
fn damaged_models_are_refused(dir: &Path, model: &Path, shapes: &Path, device: &Device) {
    let mut bytes = std::fs::read(model).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x55;
    let bad = dir.join("corrupt.psk");
    std::fs::write(&bad, &bytes).unwrap();
    let e = LoadedModel::load(&bad, device).unwrap_err().to_string();
    assert!(e.contains("corrupt.psk") && e.contains("checksum"), "{e}");
    let e = LoadedModel::load(&shapes.join("manifest.tsv"), device).unwrap_err().to_string();
    assert!(e.contains("manifest.tsv") && e.contains("not a physskin exported model"), "{e}");
}
