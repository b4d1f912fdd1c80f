//! Orthonormalised columns (`loss.orthonormalize_columns`, issue 21) change the basis of the
//! subspace and never its span: a model trained with them bakes columns that are
//! orthonormal over fresh normalisation points, the same network baked both ways has the
//! same Rayleigh–Ritz frequencies, and `physskin refine` fine-tunes such a model on one
//! shape, exporting a basis that rings no higher there than the start model's (refusing a
//! bad budget or an unreadable mesh by name).

use std::path::Path;

use physskin_geom::{ProceduralKind, ProceduralShape};
use physskin_lab::Silent;
use physskin_lab::refine::{RefineOptions, refine};
use physskin_runtime::{BakeSettings, BakeShape, LoadedModel, bake};
use physskin_sim::{Body, Material, Subspace, rayleigh_ritz};
use physskin_tests::{quick_model_trained, temp_dir, test_device};

/// The six lowest non-rigid free-body frequencies of `model`'s bake of `mesh` (learned columns only).
fn frequencies(model: &LoadedModel, mesh: &physskin_geom::TriMesh) -> Vec<f64> {
    let settings = BakeSettings { cubature_points: 96, ..BakeSettings::default() };
    let baked = bake(model, BakeShape::Mesh(mesh), "bar", Path::new("bar"), &settings).unwrap();
    let material = Material { youngs_modulus: 1e6, poisson_ratio: 0.3, density: 1000.0 };
    let body = Body::new(
        "bar",
        Subspace::new(&baked.object, material.density),
        material.stable_neohookean(),
    );
    rayleigh_ritz(&body).unwrap().elastic(6, 6)
}

#[test]
fn orthonormalised_columns_keep_the_span_and_refine_runs() {
    let dir = temp_dir("orthonormal-columns");
    let device = test_device();
    let path = quick_model_trained(&dir, 4, "[loss]\northonormalize_columns = true\n", &device);
    let model = LoadedModel::load(&path, &device).unwrap();
    assert_eq!(model.header.weights.orthonormalization_points, 20_000);

    // The same weights with the normalised-only convention: the same span, so the same
    // frequencies (to round-off), though the columns differ.
    let mut normalised = LoadedModel::load(&path, &device).unwrap();
    normalised.header.weights.orthonormalization_points = 0;
    let mesh = ProceduralShape::new(ProceduralKind::Box, [0.8, 0.1, 0.1]).mesh();
    let (a, b) = (frequencies(&model, &mesh), frequencies(&normalised, &mesh));
    assert!(a.len() >= 6, "{a:?}");
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() <= 1e-6 * y.abs().max(1.0), "{x} Hz against {y} Hz");
    }

    // Refinement: a short budget exports a model of the same convention; bad input is named.
    let shape = dir.join("bar.obj");
    physskin_geom::write_obj(&shape, &mesh).unwrap();
    let opts = RefineOptions {
        model: path.clone(),
        shape: shape.clone(),
        seconds: 2.0,
        out: dir.join("refine"),
        name: None,
        lr: 3e-5,
        modal: false,
        modal_spectral: 0,
    };
    let done = refine(&opts, &device, &Silent).unwrap();
    assert!(done.train.steps_done >= 1);
    let refined = LoadedModel::load(&done.model, &device).unwrap();
    assert_eq!(refined.header.weights, model.header.weights);
    assert_eq!(refined.header.model, model.header.model);
    // Whichever network it kept, the export rings no higher on the shape than the start
    // model, and it is the one whose frequencies `refine` reported as kept.
    let modal = physskin_lab::eval::ModalOptions::default();
    let rigid = physskin_lab::eval::rigid_modes(&mesh, &modal).unwrap();
    let hz = |m: &LoadedModel| {
        physskin_lab::eval::subspace_frequencies(m, &mesh, &shape, &modal, rigid).unwrap()
    };
    let mean_log = |f: &[f64]| f.iter().map(|x| x.ln()).sum::<f64>() / f.len() as f64;
    let (kept, start) = (hz(&refined), hz(&model));
    assert!(mean_log(&kept) <= mean_log(&start) + 1e-12, "{kept:?} Hz against {start:?} Hz");
    let reported = if done.kept_refined { &done.refined_hz } else { &done.start_hz };
    for (x, y) in kept.iter().zip(reported) {
        assert!((x - y).abs() <= 1e-9 * y, "{kept:?} Hz, reported {reported:?} Hz");
    }
    for seconds in [0.0, -1.0, f64::NAN] {
        let e = refine(&RefineOptions { seconds, ..opts.clone() }, &device, &Silent).unwrap_err();
        assert!(format!("{e:#}").contains("--seconds"), "{e:#}");
    }
    let too_many = RefineOptions { modal: true, modal_spectral: 33, ..opts.clone() };
    let e = refine(&too_many, &device, &Silent).unwrap_err();
    assert!(format!("{e:#}").contains("--modal-spectral 33"), "{e:#}");
    let broken = dir.join("broken.obj");
    std::fs::write(&broken, "v 0 0 0\nf 1 2 3\n").unwrap();
    let e = refine(&RefineOptions { shape: broken.clone(), ..opts.clone() }, &device, &Silent)
        .unwrap_err();
    assert!(format!("{e:#}").contains("broken.obj"), "{e:#}");
}
