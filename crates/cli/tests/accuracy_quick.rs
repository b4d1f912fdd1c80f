//! `physskin accuracy --quick` (issue 7) on two models trained for a few steps (m = 4 and
//! m = 12): every scene, basis and knob gets a row, the FEM reference converges as its mesh
//! is refined, clamps in the basis with polynomial columns bend where penalty pins locked,
//! and the subspace is cheaper per step than the reference it is measured against.

use std::process::Command;

#[derive(serde::Deserialize, Debug)]
struct Row {
    scene: String,
    method: String,
    knob: String,
    setting: String,
    basis: String,
    degree: usize,
    pins: String,
    error: f64,
    ms_per_step: f64,
}

#[test]
fn quick_accuracy_report_has_every_row_and_the_reference_converges() {
    let dir = physskin_testkit::temp_dir("cli-accuracy");
    let device = physskin_testkit::test_device();
    let m4 = physskin_tests::quick_model_with(&dir.join("m4"), 4, &device);
    let m12 = physskin_tests::quick_model_with(&dir.join("m12"), 12, &device);
    let config = dir.join("accuracy.toml");
    std::fs::write(
        &config,
        format!(
            "models = [{{ label = \"m = 4\", path = {:?} }}, {{ label = \"m = 12\", path = {:?} }}]\n\
             [per_object]\nencoder_run = {:?}\nsteps = 3\nhandles = 4\n",
            m4.display().to_string(),
            m12.display().to_string(),
            dir.join("m4").join("encoder").display().to_string()
        ),
    )
    .unwrap();
    let out = dir.join("report");
    let run = Command::new(env!("CARGO_BIN_EXE_physskin"))
        .args(["accuracy", "--quick", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let rows: Vec<Row> =
        serde_json::from_str(&std::fs::read_to_string(out.join("rows.json")).unwrap()).unwrap();
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    // The Pareto plot is drawn where a font exists (CI installs fonts-dejavu-core).
    if std::path::Path::new("/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf").is_file() {
        let png = std::fs::read(out.join("pareto.png")).unwrap();
        assert!(png.starts_with(b"\x89PNG") && png.len() > 10_000, "{} bytes", png.len());
    }
    for scene in ["cantilever", "twist", "drop"] {
        assert!(report.contains(&format!("## {scene}")));
        check_scene(&rows, scene);
    }
}

/// Rows of one method and knob in one scene.
fn of<'r>(rows: &'r [Row], scene: &str, method: &str, knob: &str) -> Vec<&'r Row> {
    rows.iter().filter(|r| r.scene == scene && r.method == method && r.knob == knob).collect()
}

/// The truth, FEM's convergence, the per-object baseline, every knob's rows and the basis
/// grid of one scene.
fn check_scene(rows: &[Row], scene: &str) {
    let of = |method: &str, knob: &str| of(rows, scene, method, knob);
    let truth = of("fem (truth)", "baseline");
    assert_eq!(truth.len(), 1);
    assert_eq!(truth[0].error, 0.0);
    assert!(truth[0].setting.contains("extrapolated"), "{:?}", truth[0]);
    // Refining the reference mesh (1 → 2 → 4 cells across) brings it closer to the
    // truth (4 and 3 cells extrapolated).
    let fem = of("fem", "cells");
    assert_eq!(fem.len(), 3, "{fem:?}");
    let at = |c: &str| fem.iter().find(|r| r.setting.starts_with(c)).unwrap().error;
    assert!(at("1 cells") > at("2 cells") && at("2 cells") > at("4 cells"), "{scene}: {fem:?}");
    assert!(at("4 cells") > 0.0);
    let po = of("per-object", "baseline");
    assert!(po.len() == 1 && po[0].error.is_finite(), "{scene}: {po:?}");
    for knob in ["baseline", "cubature", "newton", "mode"] {
        let sub = of("subspace", knob);
        assert!(!sub.is_empty(), "{scene}: no {knob} row");
        for r in sub {
            assert!(r.error.is_finite() && r.error < 2.0, "{r:?}");
            assert!(r.ms_per_step > 0.0 && r.ms_per_step.is_finite(), "{r:?}");
        }
    }
    let base = of("subspace", "baseline")[0];
    assert!(base.ms_per_step < truth[0].ms_per_step, "{scene}: {base:?} vs {:?}", truth[0]);
    assert!(base.setting.starts_with("m = 4"), "{base:?}");
    // The basis grid: 2 models × degrees {0, 2} × pins, the polynomial-only basis at
    // degree 2, the per-object one at both degrees; pins only where the scene has them.
    let kinds = if scene == "drop" { 1 } else { 2 };
    assert_eq!(of("subspace", "basis").len(), 2 * 2 * kinds, "{scene}");
    assert_eq!(of("polynomial", "basis").len(), kinds, "{scene}");
    assert_eq!(of("per-object", "basis").len(), 2 * kinds, "{scene}");
    if scene == "cantilever" {
        check_static_sag(rows);
    }
}

/// The cantilever's static sag: FEM converges there too, every basis has a row, and the
/// clamp in the basis buys the physics.
fn check_static_sag(rows: &[Row]) {
    let of = |method: &str, knob: &str| of(rows, "cantilever", method, knob);
    let fem = of("fem", "static");
    assert_eq!(fem.len(), 3, "{fem:?}");
    let at =
        |c: &str| fem.iter().find(|r| r.setting == format!("static, {c} cells")).unwrap().error;
    assert!(at("1") > at("2") && at("2") > at("4"), "{fem:?}");
    let sub = of("subspace", "static");
    assert_eq!(sub.len(), 8);
    // The physics the basis and the clamp buy: with clamps in the basis and the
    // degree-2 polynomials every model sags within 25 % of FEM's limit, and far
    // closer than with penalty springs and the learned columns alone.
    for model in ["m = 4", "m = 12"] {
        let find = |degree: usize, pins: &str| {
            sub.iter()
                .find(|r| r.basis == model && r.degree == degree && r.pins == pins)
                .unwrap()
                .error
        };
        let (fixed, old) = (find(2, "clamp"), find(0, "spring"));
        assert!(fixed < 0.25 && fixed < 0.5 * old, "{model}: {fixed} vs {old}");
    }
    let poly = of("polynomial", "static");
    let clamp = poly.iter().find(|r| r.pins == "clamp").unwrap();
    assert!(clamp.error < 0.2, "{clamp:?}");
}
