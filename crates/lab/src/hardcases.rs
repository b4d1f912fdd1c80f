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

/// The corpus as it is written: its folder and the cases so far.
struct Corpus<'a> {
    dir: &'a Path,
    cases: Vec<(&'static str, &'static str, Expectation, String)>,
}

/// Both Y-up drops above the floor start here.
const LIFT: &str = "position = [0.0, 0.3, 0.0]";
/// 1/60 s.
const DT60: &str = "dt = 0.016666666666666666";

impl Corpus<'_> {
    fn file(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// Writes `mesh` beside the scenes; returns its scene `source` line (scene paths are
    /// taken from the scene's folder).
    fn mesh(&self, name: &str, mesh: &TriMesh) -> Result<String> {
        write_obj(&self.file(name), mesh)?;
        Ok(source(name))
    }

    fn push(&mut self, name: &'static str, about: &'static str, expect: Expectation, text: String) {
        self.cases.push((name, about, expect, text));
    }

    /// A case that drops one object named `object` from `source` onto the floor.
    fn drop(
        &mut self,
        name: &'static str,
        about: &'static str,
        expect: Expectation,
        object_source: (&str, &str),
        frames: usize,
    ) {
        let (object_name, source) = object_source;
        self.push(
            name,
            about,
            expect,
            scene(&object(object_name, source, LIFT), DROP, DT60, frames),
        );
    }
}

/// A scene's `source = "file"` line.
fn source(name: &str) -> String {
    format!("source = {name:?}")
}

/// A scene's `procedural = { … }` line.
fn procedural(kind: &str, dims: [f64; 3]) -> String {
    format!("procedural = {{ kind = \"{kind}\", dims = [{}, {}, {}] }}", dims[0], dims[1], dims[2])
}

/// Writes every case into `dir` (scenes, meshes, splats, `manifest.tsv`).
pub fn write_hard_cases(dir: &Path) -> Result<Vec<HardCase>> {
    std::fs::create_dir_all(dir).with_context(|| format!("writing {}", dir.display()))?;
    let mut corpus = Corpus { dir, cases: Vec::new() };
    slender_shapes(&mut corpus);
    broken_meshes(&mut corpus)?;
    extreme_units(&mut corpus);
    refused_files(&mut corpus)?;
    materials_and_time_steps(&mut corpus);
    degenerate_splats(&mut corpus)?;
    write_scenes(corpus)
}

/// Slender shapes (1:100).
fn slender_shapes(c: &mut Corpus) {
    c.drop(
        "thin_plate",
        "a 1 m × 1 cm × 1 m plate (1:100) dropped flat",
        Expectation::Stable,
        ("plate", &procedural("box", [1.0, 0.01, 1.0])),
        90,
    );
    c.push(
        "needle",
        "a 1 cm thick, 1 m long capsule (1:100) dropped tilted",
        Expectation::Stable,
        scene(
            &object(
                "needle",
                &procedural("capsule", [0.005, 0.5, 0.0]),
                &format!("{LIFT}\nrotation = [0.0, 0.0, 80.0]"),
            ),
            DROP,
            DT60,
            90,
        ),
    );
}

/// A box in files of extreme units.
fn extreme_units(c: &mut Corpus) {
    let cube = procedural("box", [0.4, 0.4, 0.4]);
    let scaled = |name: &str, extra: &str| scene(&object(name, &cube, extra), DROP, DT60, 90);
    c.push(
        "tiny_scale",
        "a 40 µm box (file in units of 1e-4 m)",
        Expectation::Stable,
        scaled("tiny", "units = 1e-4\nposition = [0.0, 3e-5, 0.0]"),
    );
    c.push(
        "huge_scale",
        "a 4 km box (file in units of 1e4 m)",
        Expectation::Stable,
        scaled("huge", "units = 1e4\nposition = [0.0, 300.0, 0.0]"),
    );
}

/// Meshes a naive inside test or mass computation gets wrong, all to be simulated.
fn broken_meshes(c: &mut Corpus) -> Result<()> {
    let cube = || ProceduralShape::new(ProceduralKind::Box, [0.4, 0.4, 0.4]).mesh();
    let mut open = cube();
    open.faces.truncate(open.faces.len() - 2);
    let src = c.mesh("open_box.obj", &open)?;
    c.drop(
        "open_mesh",
        "a box with one face missing (winding-number inside test)",
        Expectation::Stable,
        ("open_box", &src),
        90,
    );
    let src = c.mesh("two_parts.obj", &boxes(&[[-0.3, 0.0, 0.0], [0.3, 0.0, 0.0]], 0.1))?;
    c.drop(
        "multi_part",
        "two disjoint boxes in one mesh",
        Expectation::Stable,
        ("two_parts", &src),
        90,
    );
    let src = c.mesh("overlapping.obj", &boxes(&[[0.0, 0.0, 0.0], [0.1, 0.05, 0.0]], 0.15))?;
    c.drop(
        "self_intersecting",
        "two interpenetrating boxes in one mesh",
        Expectation::Stable,
        ("overlapping", &src),
        90,
    );
    // Non-manifold: a fin triangle sharing an edge of a box with two of its faces.
    let mut fin = cube();
    let (a, b) = (fin.faces[0][0], fin.faces[0][1]);
    fin.vertices.push(Vec3::new(0.0, 0.6, 0.0));
    let top = (fin.vertices.len() - 1) as u32;
    fin.faces.push([a, b, top]);
    let src = c.mesh("fin.obj", &fin)?;
    c.drop(
        "non_manifold",
        "a box with a fin triangle on one edge (three faces per edge)",
        Expectation::Stable,
        ("fin", &src),
        90,
    );
    let mut dup = cube();
    let n = dup.vertices.len() as u32;
    dup.vertices.extend(dup.vertices.clone());
    let faces = dup.faces.clone();
    dup.faces.extend(faces.iter().map(|f| f.map(|i| i + n)));
    dup.faces.extend(faces.iter().take(4));
    let src = c.mesh("duplicated.obj", &dup)?;
    c.drop(
        "duplicated",
        "every vertex and face twice, four faces three times",
        Expectation::Stable,
        ("duplicated", &src),
        90,
    );
    Ok(())
}

/// Files with nothing to simulate: each must be refused, naming the file.
fn refused_files(c: &mut Corpus) -> Result<()> {
    let mut nan = ProceduralShape::new(ProceduralKind::Box, [0.4, 0.4, 0.4]).mesh();
    nan.vertices[3].y = f64::NAN;
    let src = c.mesh("nan_vertex.obj", &nan)?;
    c.drop(
        "nan_vertex",
        "a mesh with a NaN coordinate",
        Expectation::Refused("nan_vertex.obj"),
        ("nan", &src),
        30,
    );
    let empty = c.file("empty.obj");
    std::fs::write(&empty, "# no geometry\n")
        .with_context(|| format!("writing {}", empty.display()))?;
    c.drop(
        "empty_mesh",
        "a mesh file with no faces",
        Expectation::Refused("empty.obj"),
        ("empty", &source("empty.obj")),
        30,
    );
    let flat = TriMesh {
        vertices: vec![Vec3::zeros(), Vec3::x(), Vec3::z(), Vec3::new(1.0, 0.0, 1.0)],
        faces: vec![[0, 1, 2], [1, 3, 2]],
    };
    let src = c.mesh("flat_sheet.obj", &flat)?;
    c.drop(
        "flat_sheet",
        "a zero-thickness sheet (no volume to simulate)",
        Expectation::Refused("flat_sheet.obj"),
        ("sheet", &src),
        30,
    );
    Ok(())
}

/// Extreme materials, time steps, speeds and pins, on one torus.
fn materials_and_time_steps(c: &mut Corpus) {
    let torus = procedural("torus", [0.25, 0.1, 0.0]);
    let dropped = |extra: &str, solver: &str, frames: usize| {
        scene(&object("torus", &torus, extra), DROP, solver, frames)
    };
    let material = |key: &str| dropped(&format!("{LIFT}\n{key}"), DT60, 90);
    c.push(
        "incompressible",
        "ν = 0.499 (λ/μ ≈ 500)",
        Expectation::Stable,
        material("poisson_ratio = 0.499"),
    );
    c.push("very_soft", "E = 1e3 Pa", Expectation::Stable, material("youngs_modulus = 1e3"));
    c.push("very_stiff", "E = 1e9 Pa", Expectation::Stable, material("youngs_modulus = 1e9"));
    c.push("large_dt", "dt = 0.1 s", Expectation::Stable, dropped(LIFT, "dt = 0.1", 30));
    c.push(
        "fast_impact",
        "thrown into the floor at 10 m/s",
        Expectation::Stable,
        dropped("position = [0.0, 0.5, 0.0]\nvelocity = [0.0, -10.0, 0.0]", DT60, 60),
    );
    c.push(
        "free_spin",
        "nothing at all: no gravity, no floor, spinning at 20 rad/s",
        Expectation::Stable,
        scene(&object("torus", &torus, "angular_velocity = [3.0, 20.0, 0.0]"), "", DT60, 90),
    );
    let pin_all = "[effects.gravity]\n\n[[effects.pins]]\nbox_fraction = { min = [0.0, 0.0, 0.0], max = [1.0, 1.0, 1.0] }\n";
    c.push(
        "all_pinned",
        "every point pinned, under gravity",
        Expectation::Stable,
        scene(&object("torus", &torus, LIFT), pin_all, DT60, 60),
    );
    let light = object(
        "light",
        &procedural("box", [0.4, 0.3, 0.4]),
        "position = [0.0, 0.0, 0.0]\ndensity = 50.0\nyoungs_modulus = 2e4",
    );
    let heavy = object(
        "heavy",
        &procedural("box", [0.2, 0.2, 0.2]),
        "position = [0.0, 0.45, 0.0]\ndensity = 1e4\nyoungs_modulus = 1e6",
    );
    c.push(
        "heavy_on_light",
        "a 10 t/m³ box dropped on a 50 kg/m³ soft box",
        Expectation::Stable,
        scene(&format!("{light}{heavy}"), &format!("{DROP}\n[effects.contact]\n"), DT60, 90),
    );
}

/// Splats with degenerate covariances: zero scales, a zero quaternion, huge scales.
fn degenerate_splats(c: &mut Corpus) -> Result<()> {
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
    splats.write(&c.file("degenerate_splats.ply"))?;
    c.drop(
        "degenerate_splats",
        "Gaussians with zero scales, zero quaternions and a 3 km axis",
        Expectation::Stable,
        ("splats", &source("degenerate_splats.ply")),
        60,
    );
    Ok(())
}

/// Writes each case's scene (with the placeholder model made absolute) and manifest.tsv.
fn write_scenes(corpus: Corpus) -> Result<Vec<HardCase>> {
    let mut manifest = String::from("name\tscene\texpectation\tdescription\n");
    let mut out = Vec::new();
    let model = std::path::absolute(MODEL_PLACEHOLDER)
        .with_context(|| format!("resolving {MODEL_PLACEHOLDER}"))?;
    for (name, description, expectation, text) in corpus.cases {
        let path = corpus.dir.join(format!("{name}.toml"));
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
    let mpath = corpus.dir.join("manifest.tsv");
    std::fs::write(&mpath, manifest).with_context(|| format!("writing {}", mpath.display()))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every case is listed once in the manifest, and every scene it writes parses as a
    /// scene with the (absolute) placeholder model, its mesh or splat file beside it.
    #[test]
    fn every_case_writes_a_scene_that_parses() {
        let dir = physskin_testkit::temp_dir("lab-hardcases");
        let cases = write_hard_cases(&dir).unwrap();
        let manifest = std::fs::read_to_string(dir.join("manifest.tsv")).unwrap();
        assert_eq!(manifest.lines().count(), cases.len() + 1);
        let mut names: Vec<&str> = cases.iter().map(|c| c.name).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), cases.len(), "case names are unique");
        for c in &cases {
            let scene = physskin_runtime::Scene::from_file(&c.scene)
                .unwrap_or_else(|e| panic!("{}: {e}", c.name));
            assert!(scene.objects.iter().all(|o| o.model.is_absolute()), "{}", c.name);
            if let physskin_runtime::ObjectSource::File(f) = &scene.objects[0].source {
                assert!(f.exists(), "{}: {}", c.name, f.display());
            }
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}
