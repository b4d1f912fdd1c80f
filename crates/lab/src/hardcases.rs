//! The hard-case corpus: shapes, materials, time steps and scenes that break naive
//! simulators. `physskin data hardcases --out DIR` writes each case's scene (and mesh or
//! splat file) plus `manifest.tsv`; the stability suite (`tests/tests/hard_cases.rs`) runs
//! every case and holds it to its expectation: it simulates with finite state, bounded
//! energy and no deep penetration, or it is refused before simulating with a message
//! naming the problem.

use std::path::{Path, PathBuf};

use physskin_geom::{GaussianSplats, ProceduralKind, ProceduralShape, TriMesh, Vec3, write_obj};

use anyhow::{Context, Result};

/// What a hard case must do.
#[derive(Debug, Clone, PartialEq)]
pub enum Expectation {
    /// Simulate with finite state, energy bounded by the initial energy (plus the stated
    /// tolerance) and nothing below the floor by more than 1 % of the size.
    Stable,
    /// Be refused before simulating with an error containing this text.
    Refused(&'static str),
}

/// One case of the corpus.
#[derive(Debug, Clone)]
pub struct HardCase {
    /// Short name (file stem of its scene).
    pub name: &'static str,
    /// What makes it hard.
    pub description: &'static str,
    /// What it must do.
    pub expectation: Expectation,
    /// Its scene file.
    pub scene: PathBuf,
}

/// The model every written scene points to (made absolute from the working directory at
/// write time, since scene paths are taken from the scene's folder): the demo's. The suite
/// replaces it; on the command line pass `--model`.
pub const MODEL_PLACEHOLDER: &str = "runs/demo/model.psk";

fn scene(objects: &str, effects: &str, solver: &str, frames: usize) -> String {
    format!(
        "# physskin hard case (see manifest.tsv)\n[output]\nframes = {frames}\nformats = [\"obj\"]\n\n\
         [solver]\n{solver}\n\n[bake]\ncubature_points = 300\ninterior_resolution = 20\n\n{objects}\n{effects}\n"
    )
}

fn object(name: &str, source: &str, extra: &str) -> String {
    format!(
        "[[objects]]\nname = \"{name}\"\n{source}\nmodel = \"{MODEL_PLACEHOLDER}\"\nanchor = \"bottom_center\"\n{extra}\n"
    )
}

const DROP: &str = "[effects.gravity]\n\n[effects.floor]\n";

fn boxes(centers: &[[f64; 3]], half: f64) -> TriMesh {
    let mut m = TriMesh { vertices: Vec::new(), faces: Vec::new() };
    for c in centers {
        let b = ProceduralShape::new(ProceduralKind::Box, [2.0 * half; 3]).mesh();
        let off = m.vertices.len() as u32;
        m.vertices.extend(b.vertices.iter().map(|v| v + Vec3::from(*c)));
        m.faces.extend(b.faces.iter().map(|f| f.map(|i| i + off)));
    }
    m
}

/// Writes every case into `dir` (scenes, meshes, splats, `manifest.tsv`).
pub fn write_hard_cases(dir: &Path) -> Result<Vec<HardCase>> {
    std::fs::create_dir_all(dir).with_context(|| format!("writing {}", dir.display()))?;
    let file = |name: &str| dir.join(name);
    // Sources sit next to their scenes, and scene paths are taken from the scene's folder.
    let src = |p: &Path| {
        format!("source = {:?}", p.file_name().map(|n| n.to_string_lossy()).unwrap_or_default())
    };
    let proc_ = |kind: &str, dims: [f64; 3]| {
        format!(
            "procedural = {{ kind = \"{kind}\", dims = [{}, {}, {}] }}",
            dims[0], dims[1], dims[2]
        )
    };
    let lift = "position = [0.0, 0.3, 0.0]";
    let mut cases: Vec<(&'static str, &'static str, Expectation, String)> = Vec::new();
    let dt60 = "dt = 0.016666666666666666";

    // Geometry.
    cases.push((
        "thin_plate",
        "a 1 m × 1 cm × 1 m plate (1:100) dropped flat",
        Expectation::Stable,
        scene(&object("plate", &proc_("box", [1.0, 0.01, 1.0]), lift), DROP, dt60, 90),
    ));
    cases.push((
        "needle",
        "a 1 cm thick, 1 m long capsule (1:100) dropped tilted",
        Expectation::Stable,
        scene(
            &object(
                "needle",
                &proc_("capsule", [0.005, 0.5, 0.0]),
                &format!("{lift}\nrotation = [0.0, 0.0, 80.0]"),
            ),
            DROP,
            dt60,
            90,
        ),
    ));
    let mut open = ProceduralShape::new(ProceduralKind::Box, [0.4, 0.4, 0.4]).mesh();
    open.faces.truncate(open.faces.len() - 2);
    write_obj(&file("open_box.obj"), &open)?;
    cases.push((
        "open_mesh",
        "a box with one face missing (winding-number inside test)",
        Expectation::Stable,
        scene(&object("open_box", &src(&file("open_box.obj")), lift), DROP, dt60, 90),
    ));
    write_obj(&file("two_parts.obj"), &boxes(&[[-0.3, 0.0, 0.0], [0.3, 0.0, 0.0]], 0.1))?;
    cases.push((
        "multi_part",
        "two disjoint boxes in one mesh",
        Expectation::Stable,
        scene(&object("two_parts", &src(&file("two_parts.obj")), lift), DROP, dt60, 90),
    ));
    write_obj(&file("overlapping.obj"), &boxes(&[[0.0, 0.0, 0.0], [0.1, 0.05, 0.0]], 0.15))?;
    cases.push((
        "self_intersecting",
        "two interpenetrating boxes in one mesh",
        Expectation::Stable,
        scene(&object("overlapping", &src(&file("overlapping.obj")), lift), DROP, dt60, 90),
    ));
    // Non-manifold: a fin triangle sharing an edge of a box with two of its faces.
    let mut fin = ProceduralShape::new(ProceduralKind::Box, [0.4, 0.4, 0.4]).mesh();
    let (a, b) = (fin.faces[0][0], fin.faces[0][1]);
    fin.vertices.push(Vec3::new(0.0, 0.6, 0.0));
    let top = (fin.vertices.len() - 1) as u32;
    fin.faces.push([a, b, top]);
    write_obj(&file("fin.obj"), &fin)?;
    cases.push((
        "non_manifold",
        "a box with a fin triangle on one edge (three faces per edge)",
        Expectation::Stable,
        scene(&object("fin", &src(&file("fin.obj")), lift), DROP, dt60, 90),
    ));
    let mut dup = ProceduralShape::new(ProceduralKind::Box, [0.4, 0.4, 0.4]).mesh();
    let n = dup.vertices.len() as u32;
    dup.vertices.extend(dup.vertices.clone());
    let faces = dup.faces.clone();
    dup.faces.extend(faces.iter().map(|f| f.map(|i| i + n)));
    dup.faces.extend(faces.iter().take(4));
    write_obj(&file("duplicated.obj"), &dup)?;
    cases.push((
        "duplicated",
        "every vertex and face twice, four faces three times",
        Expectation::Stable,
        scene(&object("duplicated", &src(&file("duplicated.obj")), lift), DROP, dt60, 90),
    ));
    cases.push((
        "tiny_scale",
        "a 40 µm box (file in units of 1e-4 m)",
        Expectation::Stable,
        scene(
            &object(
                "tiny",
                &proc_("box", [0.4, 0.4, 0.4]),
                "units = 1e-4\nposition = [0.0, 3e-5, 0.0]",
            ),
            DROP,
            dt60,
            90,
        ),
    ));
    cases.push((
        "huge_scale",
        "a 4 km box (file in units of 1e4 m)",
        Expectation::Stable,
        scene(
            &object(
                "huge",
                &proc_("box", [0.4, 0.4, 0.4]),
                "units = 1e4\nposition = [0.0, 300.0, 0.0]",
            ),
            DROP,
            dt60,
            90,
        ),
    ));
    let mut nan = ProceduralShape::new(ProceduralKind::Box, [0.4, 0.4, 0.4]).mesh();
    nan.vertices[3].y = f64::NAN;
    write_obj(&file("nan_vertex.obj"), &nan)?;
    cases.push((
        "nan_vertex",
        "a mesh with a NaN coordinate",
        Expectation::Refused("nan_vertex.obj"),
        scene(&object("nan", &src(&file("nan_vertex.obj")), lift), DROP, dt60, 30),
    ));
    std::fs::write(file("empty.obj"), "# no geometry\n")
        .with_context(|| format!("writing {}", file("empty.obj").display()))?;
    cases.push((
        "empty_mesh",
        "a mesh file with no faces",
        Expectation::Refused("empty.obj"),
        scene(&object("empty", &src(&file("empty.obj")), lift), DROP, dt60, 30),
    ));
    let flat = TriMesh {
        vertices: vec![Vec3::zeros(), Vec3::x(), Vec3::z(), Vec3::new(1.0, 0.0, 1.0)],
        faces: vec![[0, 1, 2], [1, 3, 2]],
    };
    write_obj(&file("flat_sheet.obj"), &flat)?;
    cases.push((
        "flat_sheet",
        "a zero-thickness sheet (no volume to simulate)",
        Expectation::Refused("flat_sheet.obj"),
        scene(&object("sheet", &src(&file("flat_sheet.obj")), lift), DROP, dt60, 30),
    ));

    // Materials and time steps.
    let torus = proc_("torus", [0.25, 0.1, 0.0]);
    cases.push((
        "incompressible",
        "ν = 0.499 (λ/μ ≈ 500)",
        Expectation::Stable,
        scene(&object("torus", &torus, &format!("{lift}\npoisson_ratio = 0.499")), DROP, dt60, 90),
    ));
    cases.push((
        "very_soft",
        "E = 1e3 Pa",
        Expectation::Stable,
        scene(&object("torus", &torus, &format!("{lift}\nyoungs_modulus = 1e3")), DROP, dt60, 90),
    ));
    cases.push((
        "very_stiff",
        "E = 1e9 Pa",
        Expectation::Stable,
        scene(&object("torus", &torus, &format!("{lift}\nyoungs_modulus = 1e9")), DROP, dt60, 90),
    ));
    cases.push((
        "large_dt",
        "dt = 0.1 s",
        Expectation::Stable,
        scene(&object("torus", &torus, lift), DROP, "dt = 0.1", 30),
    ));
    cases.push((
        "fast_impact",
        "thrown into the floor at 10 m/s",
        Expectation::Stable,
        scene(
            &object("torus", &torus, "position = [0.0, 0.5, 0.0]\nvelocity = [0.0, -10.0, 0.0]"),
            DROP,
            dt60,
            60,
        ),
    ));
    cases.push((
        "free_spin",
        "nothing at all: no gravity, no floor, spinning at 20 rad/s",
        Expectation::Stable,
        scene(&object("torus", &torus, "angular_velocity = [3.0, 20.0, 0.0]"), "", dt60, 90),
    ));
    cases.push(("all_pinned", "every point pinned, under gravity", Expectation::Stable,
        scene(&object("torus", &torus, lift), "[effects.gravity]\n\n[[effects.pins]]\nbox_fraction = { min = [0.0, 0.0, 0.0], max = [1.0, 1.0, 1.0] }\n", dt60, 60)));
    cases.push((
        "heavy_on_light",
        "a 10 t/m³ box dropped on a 50 kg/m³ soft box",
        Expectation::Stable,
        scene(
            &format!(
                "{}{}",
                object(
                    "light",
                    &proc_("box", [0.4, 0.3, 0.4]),
                    "position = [0.0, 0.0, 0.0]\ndensity = 50.0\nyoungs_modulus = 2e4"
                ),
                object(
                    "heavy",
                    &proc_("box", [0.2, 0.2, 0.2]),
                    "position = [0.0, 0.45, 0.0]\ndensity = 1e4\nyoungs_modulus = 1e6"
                )
            ),
            &format!("{DROP}\n[effects.contact]\n"),
            dt60,
            90,
        ),
    ));

    // Splats with degenerate covariances: zero scales, a zero quaternion, huge scales.
    let m = ProceduralShape::new(ProceduralKind::Sphere, [0.2, 0.2, 0.2]).mesh();
    let normals: Vec<Vec3> = m.vertices.iter().map(|v| v.normalize()).collect();
    let mut splats = GaussianSplats::from_surface(&m.vertices, &normals, 0.02);
    let props = splats.data.vertex_properties.len();
    let col = |n: &str| splats.data.column(n).unwrap_or(0);
    let (s0, r0) = (col("scale_0"), col("rot_0"));
    for i in 0..splats.len().min(20) {
        let row = &mut splats.data.vertex_values[i * props..(i + 1) * props];
        match i % 3 {
            0 => row[s0..s0 + 3].iter_mut().for_each(|v| *v = -60.0), // exp(-60): zero size
            1 => row[r0..r0 + 4].iter_mut().for_each(|v| *v = 0.0),   // no rotation
            _ => row[s0] = 8.0,                                       // 3 km long
        }
    }
    splats.write(&file("degenerate_splats.ply"))?;
    cases.push((
        "degenerate_splats",
        "Gaussians with zero scales, zero quaternions and a 3 km axis",
        Expectation::Stable,
        scene(&object("splats", &src(&file("degenerate_splats.ply")), lift), DROP, dt60, 60),
    ));

    let mut manifest = String::from("name\tscene\texpectation\tdescription\n");
    let mut out = Vec::new();
    let model = std::path::absolute(MODEL_PLACEHOLDER)
        .with_context(|| format!("resolving {MODEL_PLACEHOLDER}"))?;
    for (name, description, expectation, text) in cases {
        let path = file(&format!("{name}.toml"));
        let text = text.replace(
            &format!("model = \"{MODEL_PLACEHOLDER}\""),
            &format!("model = {:?}", model.display().to_string()),
        );
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
        let exp = match &expectation {
            Expectation::Stable => "stable".to_string(),
            Expectation::Refused(why) => format!("refused ({why})"),
        };
        manifest.push_str(&format!("{name}\t{name}.toml\t{exp}\t{description}\n"));
        out.push(HardCase { name, description, expectation, scene: path });
    }
    let mpath = file("manifest.tsv");
    std::fs::write(&mpath, manifest).with_context(|| format!("writing {}", mpath.display()))?;
    Ok(out)
}
