//! Nested handles (issue 24): a model trained with `train.nested_handles` records its
//! prefixes in the export; a bake that keeps k of its m columns has the first k columns of
//! the full bake (and the rigid one) at the same points; a scene object's `handles` runs
//! a simulation; 0, more than m, and fewer than m of a model that is not nested are refused;
//! `refine` keeps a nested model nested.

use std::path::Path;

use physskin_geom::{ProceduralKind, ProceduralShape};
use physskin_runtime::{
    BakeSettings, BakeShape, LoadedModel, Scene, SceneOverrides, bake, check_handles, simulate,
};
use physskin_tests::{quick_model_trained, temp_dir, test_device};

#[test]
fn a_nested_model_bakes_and_simulates_any_prefix_and_a_flat_one_refuses() {
    let dir = temp_dir("nested-handles");
    let device = test_device();
    let path = quick_model_trained(&dir, 4, "nested_handles = [2]\n", &device);
    let model = LoadedModel::load(&path, &device).unwrap();
    assert_eq!(model.header.nested_handles, vec![2]);
    assert!(model.header.is_nested());

    // The prefix bake: the first 2 of the 4 columns and the rigid one, the same points.
    let mesh = ProceduralShape::new(ProceduralKind::Box, [0.4, 0.2, 0.3]).mesh();
    let settings = BakeSettings { cubature_points: 64, ..BakeSettings::default() };
    let full = bake(&model, BakeShape::Mesh(&mesh), "box", Path::new("box"), &settings).unwrap();
    let two = BakeSettings { handles: Some(2), ..settings };
    let part = bake(&model, BakeShape::Mesh(&mesh), "box", Path::new("box"), &two).unwrap();
    assert_eq!((full.object.columns, part.object.columns), (5, 3));
    for (f, p) in full.object.cubature.iter().zip(&part.object.cubature) {
        assert_eq!(f.rest, p.rest);
        assert_eq!(&f.weights[..2], &p.weights[..2]);
        assert_eq!(f.weights[4], p.weights[2], "the rigid column");
        assert_eq!(&f.weight_gradients[..2], &p.weight_gradients[..2]);
    }

    // Which prefixes a model allows.
    check_handles(&model, 1).unwrap();
    check_handles(&model, 4).unwrap();
    assert!(check_handles(&model, 0).unwrap_err().contains("at least 1"));
    assert!(check_handles(&model, 5).unwrap_err().contains("has 4 handles"));
    let mut flat = model;
    flat.header.nested_handles.clear();
    check_handles(&flat, 4).unwrap();
    assert!(check_handles(&flat, 2).unwrap_err().contains("not nested"));

    // A scene whose object keeps 2 handles simulates.
    let scene_text = format!(
        "[output]\ndir = {:?}\nframes = 3\nformats = [\"obj\"]\n[bake]\ncubature_points = 64\n\
         [[objects]]\nname = \"box\"\nprocedural = {{ kind = \"box\", dims = [0.4, 0.2, 0.3] }}\n\
         model = {:?}\nhandles = 2\nposition = [0.0, 0.3, 0.0]\n\
         [effects.gravity]\nacceleration = [0.0, -9.81, 0.0]\n[effects.floor]\nheight = 0.0\n",
        dir.join("out").display().to_string(),
        path.display().to_string()
    );
    let scene =
        Scene::from_toml_with(&scene_text, &dir.join("scene.toml"), &SceneOverrides::default())
            .unwrap();
    assert_eq!(scene.objects[0].handles, Some(2));
    let summary = simulate(&scene, &device, &mut |_| {}).unwrap();
    assert_eq!(summary.frames, 3);

    // Refining a nested model keeps it nested: its prefixes train on as subspaces.
    let shape = dir.join("box.obj");
    physskin_geom::write_obj(&shape, &mesh).unwrap();
    let opts = physskin_lab::refine::RefineOptions {
        model: path.clone(),
        shape,
        seconds: 1.0,
        out: dir.join("refine"),
        name: None,
        lr: 3e-5,
        modal: true,
        modal_spectral: physskin_runtime::DEFAULT_SPECTRAL_COLUMNS,
    };
    let done = physskin_lab::refine::refine(&opts, &device, &physskin_lab::Silent).unwrap();
    let refined = LoadedModel::load(&done.model, &device).unwrap();
    assert_eq!(refined.header.nested_handles, vec![2]);
}
