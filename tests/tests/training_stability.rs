//! The training side of the stability suite (issue 8): a run on hard-case shapes keeps
//! finite losses; non-finite losses are skipped, logged, and stop the run after
//! `train.max_bad_steps` in a row; same config and seed give a bit-identical loss curve.

use std::path::{Path, PathBuf};

use physskin_geom::{ProceduralKind, ProceduralShape, write_obj};
use physskin_tests::{quick_encoder, temp_dir, test_device};
use physskin_train::{Start, TrainConfig, TrainError, train};

/// The hard-case corpus's training-worthy meshes (open, multi-part, self-intersecting,
/// non-manifold fin, duplicated faces) plus a 1:100 plate, a 1:100 needle and shapes at
/// 1e-4 and 1e4 units.
fn hard_shapes(dir: &Path) -> PathBuf {
    let cases = dir.join("cases");
    physskin_lab::write_hard_cases(&cases).unwrap();
    let shapes = dir.join("hard_shapes");
    std::fs::create_dir_all(&shapes).unwrap();
    for name in ["open_box", "two_parts", "overlapping", "fin", "duplicated"] {
        std::fs::copy(cases.join(format!("{name}.obj")), shapes.join(format!("{name}.obj")))
            .unwrap();
    }
    for (name, kind, dims) in [
        ("plate", ProceduralKind::Box, [1.0, 0.01, 1.0]),
        ("needle", ProceduralKind::Capsule, [0.005, 0.5, 0.0]),
        ("tiny", ProceduralKind::Torus, [2e-4, 8e-5, 0.0]),
        ("huge", ProceduralKind::Sphere, [1e4, 5e3, 7e3]),
    ] {
        write_obj(&shapes.join(format!("{name}.obj")), &ProceduralShape::new(kind, dims).mesh())
            .unwrap();
    }
    shapes
}

fn config(dir: &Path, name: &str, shapes: &Path, encoder: &Path, extra: &str) -> TrainConfig {
    let text = format!(
        "[run]\nname = {name:?}\nout_dir = {:?}\nseed = 2\n[data]\ndir = {:?}\n\
         validation_shapes = 1\ninterior_resolution = 12\nsurface_points = 600\n\
         [model]\nencoder_run = {:?}\n[model.decoder]\nhandles = 4\nwidth = 16\nheads = 2\n\
         handle_tokens = 4\nmlp = [32]\n[train]\nsteps = 18\npoints_per_step = 100\n\
         transforms_per_step = 16\ncheckpoint_every = 6\nlog_every = 100\n\
         validation_points = 200\n{extra}",
        dir.display().to_string(),
        shapes.display().to_string(),
        encoder.display().to_string()
    );
    TrainConfig::from_toml(&text, Path::new("stability.toml")).unwrap()
}

fn losses(run: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    text.lines().skip(1).map(|l| l.split(',').take(6).collect::<Vec<_>>().join(",")).collect()
}

#[test]
fn training_on_hard_shapes_is_finite_deterministic_and_stops_on_nan() {
    let dir = temp_dir("train-stability");
    let device = test_device();
    let procedural = dir.join("procedural");
    physskin_geom::write_procedural_corpus(&procedural, 3, 5).unwrap();
    let encoder = quick_encoder(&dir, &procedural, &device);
    let shapes = hard_shapes(&dir);

    // Every hard shape trains with finite losses, twice, with identical curves.
    for name in ["hard_a", "hard_b"] {
        let cfg = config(&dir, name, &shapes, &encoder, "");
        let mut seen = Vec::new();
        let summary = train(&cfg, &device, Start::Restart, &mut |s| {
            assert!(s.elastic.is_finite() && s.orthogonality.is_finite(), "{s:?}");
            seen.push(s.shape.clone());
        })
        .unwrap();
        assert_eq!(summary.steps_done, 18);
        assert!(!dir.join(name).join("skipped_steps.log").exists());
        // 9 training shapes, two epochs: every one was trained on.
        seen.sort();
        seen.dedup();
        assert_eq!(seen.len(), 8, "{seen:?}");
    }
    assert_eq!(losses(&dir.join("hard_a")), losses(&dir.join("hard_b")));

    // A stiffness that overflows f32: every loss is infinite, each step is skipped and
    // logged, and the run stops after train.max_bad_steps with the step named.
    let cfg = config(
        &dir,
        "overflow",
        &shapes,
        &encoder,
        "max_bad_steps = 3\n[loss]\nyoungs_modulus = 1e38\n",
    );
    let err =
        train(&cfg, &device, Start::Restart, &mut |_| panic!("no step may be taken")).unwrap_err();
    assert!(matches!(err, TrainError::Diverged { step: 0, .. }), "{err}");
    let msg = err.to_string();
    assert!(msg.contains("3 consecutive non-finite") && msg.contains("train.max_bad_steps"));
    let log = std::fs::read_to_string(dir.join("overflow/skipped_steps.log")).unwrap();
    assert_eq!(log.lines().count(), 3, "{log}");
    assert!(log.contains("non-finite loss") && log.contains("step skipped"));
}
