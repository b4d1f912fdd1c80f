//! `physskin accuracy --scene FILE` (issue 25): a user's own scene, here a clamped real mesh
//! (pybullet's object 648), gets the built-in study's rows, report and plot; a built-in
//! scene run through `--scene` gives its built-in numbers bit for bit; scenes the FEM
//! reference cannot reproduce are refused by name, and an unconverged truth is reported.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

#[derive(serde::Deserialize, Debug)]
struct Row {
    scene: String,
    method: String,
    knob: String,
    setting: String,
    error: f64,
    ms_per_step: f64,
    #[serde(default)]
    failed: Option<String>,
    #[serde(default)]
    convergence: Option<Convergence>,
}

#[derive(serde::Deserialize, Debug)]
struct Convergence {
    change: f64,
    tolerance: f64,
    converged: bool,
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn temp(tag: &str) -> PathBuf {
    physskin_testkit::temp_dir(&format!("accuracy-{tag}"))
}

fn accuracy(args: &[&str], extra: &[&Path]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_physskin"))
        .arg("accuracy")
        .args(args)
        .args(extra)
        .output()
        .unwrap()
}

fn rows(out: &Path) -> Vec<Row> {
    serde_json::from_str(&std::fs::read_to_string(out.join("rows.json")).unwrap()).unwrap()
}

#[test]
fn a_clamped_real_mesh_gets_every_row_the_report_and_the_plot() {
    let dir = temp("real");
    let scene = repo().join("configs/scenes/clamped_real_mesh.toml");
    // A tolerance no two resolutions meet: the unconverged truth is reported, every row
    // kept; and a truth resolution of the scene's own.
    let config = dir.join("strict.toml");
    std::fs::write(
        &config,
        "truth_tolerance = 0.001\nscene_truth_cells = { clamped_real_mesh = 3 }\n",
    )
    .unwrap();
    // No --out: a scene's quick run goes to its own folder, clear of the committed reports.
    let out = dir.join("runs/accuracy/clamped_real_mesh/quick");
    let run = Command::new(env!("CARGO_BIN_EXE_physskin"))
        .current_dir(&dir)
        .args(["accuracy", "--quick", "--scene"])
        .arg(&scene)
        .arg("--config")
        .arg(&config)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "{}\n{stdout}", String::from_utf8_lossy(&run.stderr));
    assert!(stdout.contains("FEM truth DID NOT CONVERGE"), "{stdout}");
    assert!(stdout.contains("min for the rest of the study"), "no estimate: {stdout}");
    let rows = rows(&out);
    assert!(rows.iter().all(|r| r.scene == "clamped_real_mesh"));
    let of = |method: &str, knob: &str| -> Vec<&Row> {
        rows.iter().filter(|r| r.method == method && r.knob == knob).collect()
    };
    let truth = of("fem (truth)", "baseline");
    assert_eq!(truth.len(), 1, "{rows:?}");
    assert!(truth[0].setting.starts_with("3 and 2 cells extrapolated"), "{:?}", truth[0]);
    let c = truth[0].convergence.as_ref().expect("the truth's convergence check");
    assert!(!c.converged && c.tolerance == 0.001 && c.change > 0.0 && c.change < 1.0, "{c:?}");
    // FEM rows at every resolution (the 1-cell one at least builds), subspace rows for
    // every knob, finite, and cheaper than the truth per step.
    let fem = of("fem", "cells");
    assert!(
        fem.len() == 3
            && fem.iter().any(|r| r.setting.starts_with("1 cells") && r.failed.is_none())
    );
    for knob in ["baseline", "basis", "cubature", "moments", "newton", "tolerance", "mode", "ramp"]
    {
        let sub = of("subspace", knob);
        assert!(!sub.is_empty(), "no subspace {knob} row");
        for r in sub {
            assert!(r.error.is_finite() && r.error > 0.0 && r.error < 2.0, "{r:?}");
            assert!(r.ms_per_step > 0.0 && r.ms_per_step < truth[0].ms_per_step, "{r:?}");
        }
    }
    assert!(!of("polynomial", "basis").is_empty());
    // Clamped with no floor: the static sag too, FEM and subspace.
    assert!(of("fem (truth)", "static").len() == 1 && of("subspace", "static").len() == 4);
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("## clamped_real_mesh"), "{report}");
    assert!(report.contains("**did not converge**"), "{report}");
    assert!(report.contains("mm cells"), "the truth's resolution is stated: {report}");
    if Path::new("/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf").is_file() {
        let png = std::fs::read(out.join("pareto.png")).unwrap();
        assert!(png.starts_with(b"\x89PNG") && png.len() > 10_000, "{} bytes", png.len());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_built_in_scene_through_its_file_gives_its_built_in_numbers_bit_for_bit() {
    let dir = temp("same");
    let model = repo().join("runs/pretrained/model.psk");
    let config = dir.join("twist.toml");
    std::fs::write(
        &config,
        format!(
            "models = [{{ label = \"shipped\", path = {:?} }}]\nscenes = [\"twist\"]\nduration = 0.3\n\
             samples = 3\ncubature = [100]\ncubature_moments = []\nnewton_iterations = [2]\n\
             tolerance = []\ndt = []\npolynomial_degree = [2]\npolynomial_only = [1]\n\
             pins = [\"clamp\", \"spring\"]\nclamp_ramp = []\nclamp_ramp_shape = []\nfem_cells = [1]\n\
             truth_cells = 3\n[baseline]\ncubature = 200\n",
            model.display().to_string()
        ),
    )
    .unwrap();
    let (built_in, file) = (dir.join("built_in"), dir.join("file"));
    let a = accuracy(&["--config"], &[&config, Path::new("--out"), &built_in]);
    assert!(a.status.success(), "{}", String::from_utf8_lossy(&a.stderr));
    let scene = repo().join("configs/scenes/accuracy/twist.toml");
    let b = accuracy(
        &["--config"],
        &[&config, Path::new("--scene"), &scene, Path::new("--out"), &file],
    );
    assert!(b.status.success(), "{}", String::from_utf8_lossy(&b.stderr));
    let (a, b) = (rows(&built_in), rows(&file));
    assert!(a.len() >= 8 && a.len() == b.len(), "{} vs {} rows", a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!((&x.method, &x.knob, &x.setting), (&y.method, &y.knob, &y.setting));
        assert_eq!(x.error.to_bits(), y.error.to_bits(), "{x:?} vs {y:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A scene of the shipped model with `object` (TOML) and `rest` appended.
fn scene_file(dir: &Path, name: &str, objects: &str, rest: &str) -> PathBuf {
    let model = repo().join("runs/pretrained/model.psk");
    let object = |n: &str| {
        format!(
            "[[objects]]\nname = \"{n}\"\nprocedural = {{ kind = \"box\", dims = [0.4, 0.1, 0.1] }}\n\
             model = {:?}\n",
            model.display().to_string()
        )
    };
    let text: String = objects.split(',').map(object).collect::<String>() + rest;
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn scenes_the_fem_reference_cannot_reproduce_are_refused_by_name() {
    let dir = temp("refuse");
    let pin = "[[effects.pins]]\nbox_fraction = { min = [0.0, 0.0, 0.0], max = [0.1, 1.0, 1.0] }\n";
    for (name, objects, rest, says) in [
        ("two", "left,right", "[effects.gravity]\n", "2 (left, right)"),
        (
            "obstacle",
            "bar",
            "[[effects.obstacles]]\nname = \"wall\"\n",
            "effects.obstacles[0] (wall)",
        ),
        ("contact", "bar", "[effects.contact]\n", "effects.contact"),
        (
            "wind",
            "bar",
            "[[effects.forces]]\nkind = \"wind\"\nvelocity = [3.0, 0.0, 0.0]\n",
            "effects.forces[0] (wind)",
        ),
        ("friction", "bar", "[effects.floor]\nfriction = 0.5\n", "effects.floor.friction = 0.5"),
        ("vertices", "bar", "[[effects.pins]]\nvertices = [0, 1, 2]\n", "effects.pins[0].vertices"),
        ("regions", "bar", "", "regions"),
    ] {
        let rest = if name == "regions" {
            "[[objects.regions]]\nbox_fraction = { min = [0.0, 0.0, 0.0], max = [0.5, 1.0, 1.0] }\n\
             youngs_modulus = 1e7\n"
                .to_string()
        } else {
            format!("{rest}{}", if name == "vertices" { "" } else { pin })
        };
        let scene = scene_file(&dir, name, objects, &rest);
        let run =
            accuracy(&["--quick", "--scene"], &[&scene, Path::new("--out"), &dir.join("out")]);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success(), "{name}: accepted");
        assert!(stderr.contains(says), "{name}: {stderr}");
        assert!(
            stderr.contains(&format!("{name}.toml")),
            "{name}: the file is not named: {stderr}"
        );
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_object_with_no_interior_at_the_truth_resolution_is_refused_naming_its_file() {
    // A hollow box, 0.4 m with 3 cm walls: the bake's fine grid finds the walls, the
    // truth's 4 cells across (10 cm) have no centre inside them.
    let dir = temp("hollow");
    let mut obj = String::new();
    let cube = |obj: &mut String, lo: f64, hi: f64, base: usize, inward: bool| {
        for i in 0..8 {
            let c = |b: usize| if i & b != 0 { hi } else { lo };
            obj.push_str(&format!("v {} {} {}\n", c(1), c(2), c(4)));
        }
        let quads =
            [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
        for q in quads {
            let q = if inward { [q[0], q[3], q[2], q[1]] } else { q };
            let f = |k: usize| base + q[k] + 1;
            obj.push_str(&format!("f {} {} {}\nf {} {} {}\n", f(0), f(1), f(2), f(0), f(2), f(3)));
        }
    };
    cube(&mut obj, 0.0, 0.4, 0, false);
    cube(&mut obj, 0.03, 0.37, 8, true);
    let mesh = dir.join("hollow_box.obj");
    std::fs::write(&mesh, obj).unwrap();
    let scene = scene_file(&dir, "hollow", "box", "[effects.gravity]\n");
    let run = accuracy(
        &["--quick", "--scene"],
        &[&scene, Path::new("--object"), &mesh, Path::new("--out"), &dir.join("out")],
    );
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success(), "accepted");
    assert!(stderr.contains("hollow_box.obj") && stderr.contains("interior"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}
