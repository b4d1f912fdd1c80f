//! Every shipped scene (configs/scenes/*.toml) runs on a freshly exported model and writes
//! the outputs it asks for; the outputs read back (glb structure, USD points, 3DGS PLY);
//! effects a scene does not list cost no contact query; pins hold; nothing sinks through
//! the floor; two identical runs write identical bytes.

use std::path::{Path, PathBuf};

use physskin_runtime::output::{read_glb_summary, read_usda_points};
use physskin_runtime::{ObjectSource, Scene, simulate};
use physskin_tests::{quick_model, temp_dir, test_device};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A shipped scene, shortened and pointed at `model`, writing into `out`.
fn shipped(name: &str, model: &Path, out: &Path, frames: usize) -> Scene {
    let path = repo().join("configs/scenes").join(format!("{name}.toml"));
    let mut scene = Scene::from_file(&path).unwrap();
    scene.output.frames = frames;
    scene.output.dir = out.to_path_buf();
    scene.output.preview_frames.clear();
    scene.output.preview_size = 64;
    scene.bake.cubature_points = 150;
    scene.bake.interior_resolution = 16;
    for o in &mut scene.objects {
        o.model = model.to_path_buf();
        if let ObjectSource::File(p) = &mut o.source
            && p.is_relative()
        {
            *p = repo().join(&*p);
        }
    }
    scene
}

#[test]
fn every_shipped_scene_runs_and_its_outputs_read_back() {
    let dir = temp_dir("scenes");
    let device = test_device();
    let model = quick_model(&dir, &device);
    // A second, independently trained model: objects of one scene may use different ones.
    let other_model = quick_model(&dir.join("other"), &device);
    let mut names: Vec<String> = std::fs::read_dir(repo().join("configs/scenes"))
        .unwrap()
        .filter_map(|e| {
            let p = e.ok()?.path();
            let stem = p.file_stem()?.to_string_lossy().into_owned();
            (p.extension()? == "toml").then_some(stem)
        })
        .collect();
    names.sort();
    assert!(names.len() >= 6, "{names:?}");
    let frames = 20;
    for name in &names {
        let out = dir.join(name);
        let mut scene = shipped(name, &model, &out, frames);
        if scene.objects.len() > 1 {
            scene.objects[1].model = other_model.clone();
        }
        let r = simulate(&scene, &device, &mut |_| {}).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(r.rolled_back, 0, "{name}");
        assert!(r.min_height.is_finite(), "{name}");
        // Simulate only the effects a scene calls for: no contact query without contact.
        // (With contact, whether the broad phase finds a candidate within 20 frames depends
        // on how the 4-step test model moves the object, so only the converse is asserted.)
        let touches = scene.contact.is_some() || !scene.obstacles.is_empty();
        if !touches {
            assert_eq!(r.contact_queries, 0, "{name}: queries without a contact effect");
        }
        if let Some(f) = &scene.floor {
            assert!(r.min_height > f.height - 0.01 * r.size, "{name} sank: {}", r.min_height);
        }
        if !scene.pins.is_empty() {
            assert!(r.max_pin_error < 0.01 * r.size, "{name}: pins drifted {}", r.max_pin_error);
        }
        assert!(out.join("frames.csv").is_file());
        if scene.output.wants("png") {
            assert!(out.join("contact_sheet.png").is_file(), "{name}");
        }
        let meshes = scene.objects.iter().filter(|o| !matches!(&o.source, ObjectSource::File(p) if p.to_string_lossy().contains("splats"))).count();
        if scene.output.wants("glb") {
            let g = read_glb_summary(&out.join("animation.glb")).unwrap();
            assert_eq!(g.meshes, meshes + scene.obstacles.len(), "{name}");
            assert_eq!(g.animation_keyframes, frames + 1, "{name}");
        }
        if scene.output.wants("usda") {
            let u = read_usda_points(&out.join("animation.usda")).unwrap();
            assert_eq!(u.len(), meshes, "{name}");
            assert!(u.iter().all(|(_, f)| f.len() == frames + 1), "{name}");
            // The USD's last frame equals the last OBJ frame.
            let obj = physskin_geom::read_obj(
                &out.join(format!("{}_{frames:04}.obj", scene.objects[0].name)),
            )
            .unwrap();
            let last = &u[0].1[frames];
            let worst = obj
                .vertices
                .iter()
                .zip(last)
                .map(|(a, b)| (0..3).map(|d| (a[d] - b[d] as f64).abs()).fold(0.0, f64::max))
                .fold(0.0, f64::max);
            assert!(worst < 1e-4, "{name}: usda vs obj differ by {worst}");
        }
        if scene.output.wants("splats") {
            let o = &scene.objects[0].name;
            let p = out.join(format!("{o}_{frames:04}.splats.ply"));
            match physskin_geom::read_shape(&p).unwrap() {
                physskin_geom::Shape::Splats(s) => {
                    s.validate(&p).unwrap();
                    assert_eq!(s.len(), 4000);
                    assert!((0..s.len()).all(|i| s.covariance(i).iter().all(|v| v.is_finite())));
                }
                other => panic!("{name}: {} read back as {}", p.display(), other.kind()),
            }
        }
    }
}

#[test]
fn two_identical_runs_write_identical_frames() {
    let dir = temp_dir("determinism");
    let device = test_device();
    let model = quick_model(&dir, &device);
    let run = |tag: &str| {
        let out = dir.join(tag);
        let scene = shipped("collide", &model, &out, 12);
        simulate(&scene, &device, &mut |_| {}).unwrap();
        out
    };
    let (a, b) = (run("a"), run("b"));
    for f in ["torus_0012.obj", "box_0012.obj", "animation.glb"] {
        let (x, y) = (std::fs::read(a.join(f)).unwrap(), std::fs::read(b.join(f)).unwrap());
        assert!(x == y, "{f} differs between two identical runs");
    }
}
