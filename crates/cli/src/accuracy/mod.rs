//! `physskin accuracy`: what accuracy costs in time. Each scene is simulated by the learned
//! subspace (one row per knob setting: model/handles, cubature points, Newton iterations,
//! fast vs full Newton, time step) and by the full-space FEM reference (`physskin-fem`) at
//! coarse and fine tet resolutions; the finest FEM is the ground truth. Error = relative L2
//! of the surface displacement at matched times, over the object's own surface vertices
//! (FEM positions interpolated in their tets); cost = median ms per step.
//!
//! Writes `report.md` (tables and what each knob buys), `rows.json` and `pareto.png`
//! (error vs ms/step, log axes, one series per method) to the output directory.

use std::path::{Path, PathBuf};
use std::time::Instant;

mod plot;

use anyhow::{Context, Result, bail};
use burn::prelude::Device;
use physskin_fem::{FemBody, FemFloor, FemMaterial, FemSettings, TetMesh};
use physskin_geom::{TriMesh, Vec3};
use physskin_runtime::{Scene, build};
use physskin_sim::{Material, Motion, Simulation, StepStatus};
use serde::{Deserialize, Serialize};

/// `configs/accuracy.toml`.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AccuracyConfig {
    /// Exported models to compare (one per handle count m), from the config's folder.
    pub models: Vec<ModelEntry>,
    /// Scenes to run, of "cantilever", "bent_rod", "blob", "twist", "drop" (all by default).
    pub scenes: Vec<String>,
    /// Simulated seconds per dynamic scene.
    pub duration: f64,
    /// Matched times at which the surfaces are compared, per scene.
    pub samples: usize,
    /// Cubature counts swept (others at `baseline`).
    pub cubature: Vec<usize>,
    /// Newton iteration caps swept.
    pub newton_iterations: Vec<usize>,
    /// Time steps swept, s.
    pub dt: Vec<f64>,
    /// FEM resolutions (cells across the shape's thinnest side) for the coarse-FEM rows.
    pub fem_cells: Vec<usize>,
    /// The ground truth's resolution and time step.
    pub truth_cells: usize,
    /// Ground-truth time step, s.
    pub truth_dt: f64,
    /// The baseline setting each sweep varies one knob of.
    pub baseline: Baseline,
    /// A per-object baseline (Simplicits-style: a decoder trained on this shape alone), if
    /// given.
    pub per_object: Option<PerObject>,
}

/// `[per_object]`: train a decoder on each scene's shape alone and measure it too.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerObject {
    /// The pre-training run whose frozen encoder the decoder uses, from the config's folder.
    pub encoder_run: PathBuf,
    /// Optimiser steps per shape.
    #[serde(default = "default_per_object_steps")]
    pub steps: usize,
    /// Handles m.
    #[serde(default = "default_per_object_handles")]
    pub handles: usize,
}

fn default_per_object_steps() -> usize {
    300
}

fn default_per_object_handles() -> usize {
    8
}

/// One model to measure.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelEntry {
    /// Row label (e.g. "m = 8").
    pub label: String,
    /// Exported model file.
    pub path: PathBuf,
}

/// The setting the sweeps start from.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Baseline {
    /// Cubature points.
    pub cubature: usize,
    /// Newton iterations.
    pub newton_iterations: usize,
    /// Time step, s.
    pub dt: f64,
}

impl Default for Baseline {
    fn default() -> Self {
        Baseline { cubature: 1000, newton_iterations: 8, dt: 1.0 / 60.0 }
    }
}

impl Default for AccuracyConfig {
    fn default() -> Self {
        AccuracyConfig {
            models: vec![ModelEntry { label: "demo".into(), path: "runs/demo/model.psk".into() }],
            scenes: SCENES.iter().map(|s| s.to_string()).collect(),
            duration: 1.0,
            samples: 10,
            cubature: vec![250, 500, 1000, 2000, 4000],
            newton_iterations: vec![1, 2, 4, 10],
            dt: vec![1.0 / 120.0, 1.0 / 60.0, 1.0 / 30.0, 1.0 / 15.0],
            fem_cells: vec![2, 4],
            truth_cells: 6,
            truth_dt: 1.0 / 120.0,
            baseline: Baseline::default(),
            per_object: None,
        }
    }
}

impl AccuracyConfig {
    /// Reads a config file (model paths from its folder) and checks every value.
    pub fn from_file(path: &Path) -> Result<AccuracyConfig> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("{}: cannot read the accuracy config", path.display()))?;
        let mut c: AccuracyConfig =
            toml::from_str(&text).with_context(|| format!("{}", path.display()))?;
        for m in &mut c.models {
            m.path = physskin_geom::io::paths::resolve_input(path, &m.path);
        }
        if let Some(p) = &mut c.per_object {
            p.encoder_run = physskin_geom::io::paths::resolve_input(path, &p.encoder_run);
        }
        c.check().with_context(|| format!("{}", path.display()))?;
        Ok(c)
    }

    /// The `--quick` variant: a few minutes on 2 cores (the test suite runs it).
    pub fn quick(models: Vec<ModelEntry>) -> AccuracyConfig {
        AccuracyConfig {
            models,
            scenes: ["cantilever", "twist", "drop"].map(String::from).to_vec(),
            duration: 0.4,
            samples: 4,
            cubature: vec![100, 400],
            newton_iterations: vec![1, 8],
            dt: vec![1.0 / 60.0],
            fem_cells: vec![1, 2],
            truth_cells: 4,
            truth_dt: 1.0 / 120.0,
            baseline: Baseline { cubature: 400, newton_iterations: 8, dt: 1.0 / 60.0 },
            per_object: None,
        }
    }

    fn check(&self) -> Result<()> {
        if let Some(bad) = self.scenes.iter().find(|s| !SCENES.contains(&s.as_str())) {
            bail!("scenes: {bad:?} is not one of {SCENES:?}");
        }
        if self.models.is_empty() {
            bail!("models is empty: list at least one exported model");
        }
        if let Some(p) = &self.per_object
            && (p.steps == 0 || p.handles == 0)
        {
            bail!("per_object.steps and per_object.handles must be at least 1");
        }
        if !(self.duration > 0.0 && self.duration <= 60.0) || self.samples == 0 {
            bail!("duration must lie in (0, 60] s and samples ≥ 1");
        }
        let all_dt = self.dt.iter().chain([&self.truth_dt, &self.baseline.dt]);
        if let Some(dt) = all_dt.into_iter().find(|d| !(**d > 0.0 && **d <= 1.0)) {
            bail!("dt = {dt} must lie in (0, 1] s");
        }
        if self.cubature.iter().chain([&self.baseline.cubature]).any(|&c| c < 4) {
            bail!("cubature counts must be at least 4");
        }
        if self.newton_iterations.iter().chain([&self.baseline.newton_iterations]).any(|&n| n == 0)
        {
            bail!("newton_iterations must be at least 1");
        }
        if self.fem_cells.iter().chain([&self.truth_cells]).any(|&c| !(1..=32).contains(&c)) {
            bail!("fem_cells and truth_cells must lie in 1..=32");
        }
        Ok(())
    }
}

/// Interior grid cells along the longest side at bake time: fine enough that even the thin
/// beam has more interior samples than the largest cubature count (else the count is
/// capped and the cubature rows would all measure the same bake).
const INTERIOR_RESOLUTION: usize = 64;

/// The study's scenes.
pub const SCENES: [&str; 5] = ["cantilever", "bent_rod", "blob", "twist", "drop"];

/// One measured row (the `rows.json` schema).
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// Scene name.
    pub scene: String,
    /// "subspace", "fem" or "fem (truth)".
    pub method: String,
    /// Which knob this row varies ("baseline" for the reference setting).
    pub knob: String,
    /// The setting, as text.
    pub setting: String,
    /// Relative L2 surface-displacement error against the ground truth.
    pub error: f64,
    /// Median ms per step.
    pub ms_per_step: f64,
    /// Degrees of freedom.
    pub dofs: usize,
    /// Steps the subspace solver rolled back (left at the last good state).
    pub rolled_back: usize,
    /// (E_end − E_0) / |E_0| of kinetic + elastic + gravitational (+ penalty) energy, with
    /// the potential measured from y = 0: negative is dissipation (implicit Euler damps).
    pub energy_drift: f64,
}

/// A scene of the study: a TOML scene (objects, effects) and how the FEM reproduces it.
struct Study {
    name: &'static str,
    toml: String,
    /// Pinned boxes as fractions of the bounds (min, max), in the order of the scene's
    /// `[[effects.pins]]` (their motions come from the built scene).
    pins: Vec<([f64; 3], [f64; 3])>,
    floor: Option<FemFloor>,
}

fn studies(model: &Path) -> Vec<Study> {
    let object = |name: &str, shape: &str, extra: &str| {
        format!(
            "[[objects]]\nname = \"{name}\"\nprocedural = {shape}\nmodel = {:?}\nanchor = \"bottom_center\"\n{extra}\n",
            model.display().to_string()
        )
    };
    let beam =
        "youngs_modulus = 1e7\npoisson_ratio = 0.3\ndensity = 1000.0\nposition = [0.0, 0.5, 0.0]";
    let pin = "[[effects.pins]]\nobject = \"{o}\"\nbox_fraction = { min = [0.0, 0.0, 0.0], max = [0.08, 1.0, 1.0] }\nstiffness = 1e5\n";
    let left = ([0.0, 0.0, 0.0], [0.08, 1.0, 1.0]);
    let right = ([0.92, 0.0, 0.0], [1.0, 1.0, 1.0]);
    vec![
        Study {
            name: "cantilever",
            toml: format!(
                "{}{}[effects.gravity]\n",
                object("beam", "{ kind = \"box\", dims = [0.8, 0.1, 0.1] }", beam),
                pin.replace("{o}", "beam")
            ),
            pins: vec![left],
            floor: None,
        },
        Study {
            name: "bent_rod",
            toml: format!(
                "{}{}[effects.gravity]\n",
                object(
                    "rod",
                    "{ kind = \"bent_rod\", dims = [0.05, 0.8, 0.0], params = [1.2] }",
                    beam
                ),
                pin.replace("{o}", "rod")
            ),
            pins: vec![left],
            floor: None,
        },
        Study {
            name: "blob",
            toml: format!(
                "{}{}[effects.gravity]\n",
                object(
                    "blob",
                    "{ kind = \"blob\", dims = [0.6, 0.4, 0.4], seed = 3 }",
                    "youngs_modulus = 1e6\npoisson_ratio = 0.3\ndensity = 1000.0\nposition = [0.0, 0.5, 0.0]"
                ),
                pin.replace("{o}", "blob").replace("0.08, 1.0", "0.15, 1.0")
            ),
            pins: vec![([0.0, 0.0, 0.0], [0.15, 1.0, 1.0])],
            floor: None,
        },
        Study {
            name: "twist",
            toml: format!(
                "{}{}[[effects.pins]]\nobject = \"bar\"\nbox_fraction = {{ min = [0.92, 0.0, 0.0], max = [1.0, 1.0, 1.0] }}\nstiffness = 1e5\nkeyframes = [{{ time = 0.0, rotation = [0.0, 0.0, 0.0] }}, {{ time = 1.0, rotation = [90.0, 0.0, 0.0] }}]\n",
                object(
                    "bar",
                    "{ kind = \"box\", dims = [0.6, 0.08, 0.08] }",
                    "youngs_modulus = 1e6\npoisson_ratio = 0.3\ndensity = 1000.0\nposition = [0.0, 0.5, 0.0]"
                ),
                pin.replace("{o}", "bar")
            ),
            pins: vec![left, right],
            floor: None,
        },
        Study {
            name: "drop",
            toml: format!(
                "{}[effects.gravity]\n[effects.floor]\nstiffness = 3000.0\nfriction = 0.0\n",
                object(
                    "torus",
                    "{ kind = \"torus\", dims = [0.28, 0.11, 0.0] }",
                    "youngs_modulus = 2e5\npoisson_ratio = 0.4\ndensity = 500.0\nposition = [0.0, 0.15, 0.0]\nrotation = [20.0, 0.0, 10.0]"
                )
            ),
            pins: vec![],
            floor: Some(FemFloor { height: 0.0, stiffness: 3000.0 }),
        },
    ]
}

/// What the FEM needs to reproduce a built scene: the placed surface, the material, the
/// bounds the pin boxes refer to, and each pin's motion and pivot.
struct Reference {
    mesh: TriMesh,
    material: Material,
    bounds: (Vec3, Vec3),
    pins: Vec<(Motion, Vec3)>,
}

/// Surface trajectories at the matched sample times, and the step cost.
struct Run {
    frames: Vec<Vec<Vec3>>,
    rest: Vec<Vec3>,
    ms_per_step: f64,
    dofs: usize,
    rolled_back: usize,
    energy_drift: f64,
}

fn sample_steps(duration: f64, samples: usize, dt: f64) -> Vec<usize> {
    (1..=samples)
        .map(|k| ((duration * k as f64 / samples as f64) / dt).round().max(1.0) as usize)
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn subspace_run(
    scene: &Scene,
    device: &Device,
    duration: f64,
    samples: usize,
) -> Result<(Run, Reference)> {
    let setup = build(scene, device)?;
    let bounds = setup.objects[0].bounds;
    let pins = setup.pins.iter().map(|(_, p)| (p.motion().clone(), p.pivot())).collect();
    let mut sim = Simulation::new(setup.bodies, scene.solver.params());
    let space = &sim.bodies[0].space;
    let rest: Vec<Vec3> = space.surface_rest.iter().map(|p| Vec3::from(*p)).collect();
    let mesh = TriMesh { vertices: rest.clone(), faces: space.surface_faces.clone() };
    let o = &scene.objects[0];
    let material = Material {
        youngs_modulus: o.youngs_modulus,
        poisson_ratio: o.poisson_ratio,
        density: o.density,
    };
    let dofs = sim.bodies[0].space.dim();
    let steps = sample_steps(duration, samples, scene.solver.dt);
    let mut frames = Vec::new();
    let mut times = Vec::new();
    let mut buf = Vec::new();
    let mut rolled_back = 0;
    let (mut e0, mut e_end) = (None, 0.0);
    for s in 1..=*steps.last().unwrap_or(&1) {
        let t0 = Instant::now();
        let report = sim.step();
        if let Some(b) = report.bodies.first() {
            e0.get_or_insert(b.energy_start);
            e_end = b.total_energy();
        }
        sim.bodies[0].space.surface_positions(&sim.bodies[0].z, &mut buf);
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        rolled_back +=
            report.bodies.iter().filter(|b| matches!(b.status, StepStatus::RolledBack(_))).count();
        if steps.contains(&s) {
            frames.push(buf.iter().map(|p| Vec3::from(*p)).collect());
        }
    }
    Ok((
        Run {
            frames,
            rest,
            ms_per_step: median(times),
            dofs,
            rolled_back,
            energy_drift: drift(e0.unwrap_or(0.0), e_end),
        },
        Reference { mesh, material, bounds, pins },
    ))
}

/// The FEM body of `reference` at `cells` across, where its surface vertices sit in it,
/// and which pin (if any) holds each FEM vertex.
type FemSetup = (FemBody, Vec<(usize, [f64; 4])>, Vec<Option<usize>>);

fn fem_setup(reference: &Reference, study: &Study, cells: usize) -> Result<FemSetup> {
    let (mesh, material, bounds) = (&reference.mesh, &reference.material, reference.bounds);
    let tets = TetMesh::from_mesh_through(mesh, cells)?;
    let located = tets.locate(&mesh.vertices);
    let body = FemBody::new(tets, FemMaterial::neohookean(material), material.density)?;
    let (a, b) = bounds;
    let pin_of: Vec<Option<usize>> = body
        .mesh
        .vertices
        .iter()
        .map(|p| {
            study.pins.iter().position(|(lo, hi)| {
                (0..3).all(|k| {
                    let f = (p[k] - a[k]) / (b[k] - a[k]).max(1e-12);
                    f >= lo[k] - 1e-9 && f <= hi[k] + 1e-9
                })
            })
        })
        .collect();
    Ok((body, located, pin_of))
}

/// The static equilibrium under gravity (the pins held), as a one-sample run.
fn fem_static(reference: &Reference, study: &Study, cells: usize) -> Result<Run> {
    let (body, located, pin_of) = fem_setup(reference, study, cells)?;
    let pinned: Vec<bool> = pin_of.iter().map(Option::is_some).collect();
    let t0 = Instant::now();
    let (x, _) = body.static_solve(&pinned, &FemSettings::default())?;
    Ok(Run {
        frames: vec![body.mesh.interpolate(&x, &located)],
        rest: reference.mesh.vertices.clone(),
        ms_per_step: t0.elapsed().as_secs_f64() * 1e3,
        dofs: 3 * pinned.iter().filter(|p| !**p).count(),
        rolled_back: 0,
        energy_drift: 0.0,
    })
}

fn fem_run(
    reference: &Reference,
    study: &Study,
    cells: usize,
    dt: f64,
    duration: f64,
    samples: usize,
) -> Result<Run> {
    let (body, located, pin_of) = fem_setup(reference, study, cells)?;
    let mesh = &reference.mesh;
    let pinned: Vec<bool> = pin_of.iter().map(Option::is_some).collect();
    let moving = reference.pins.iter().any(|(m, _)| !m.is_static());
    let settings = FemSettings { dt, floor: study.floor, ..FemSettings::default() };
    let mut state = body.rest_state();
    let e0 = body.total_energy(&state, &settings.gravity);
    let steps = sample_steps(duration, samples, dt);
    let mut frames = Vec::new();
    let mut times = Vec::new();
    for s in 1..=*steps.last().unwrap_or(&1) {
        let t0 = Instant::now();
        let targets: Option<Vec<Vec3>> = moving.then(|| {
            let t = s as f64 * dt;
            body.mesh
                .vertices
                .iter()
                .zip(&pin_of)
                .map(|(x, k)| match k.and_then(|k| reference.pins.get(k)) {
                    Some((motion, pivot)) => {
                        motion.at(t, pivot) * physskin_sim::nalgebra::Point3::from(*x)
                    }
                    None => physskin_sim::nalgebra::Point3::from(*x),
                })
                .map(|p| p.coords)
                .collect()
        });
        body.step(&mut state, &pinned, targets.as_deref(), &settings)?;
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        if steps.contains(&s) {
            frames.push(body.mesh.interpolate(&state.x, &located));
        }
    }
    let dofs = 3 * pinned.iter().filter(|p| !**p).count();
    Ok(Run {
        frames,
        rest: mesh.vertices.clone(),
        ms_per_step: median(times),
        dofs,
        rolled_back: 0,
        energy_drift: drift(e0, body.total_energy(&state, &settings.gravity)),
    })
}

/// Trains a decoder on `mesh` alone (the demo's training settings, no validation shape)
/// against `po.encoder_run`'s frozen encoder and exports it: the per-object baseline.
fn per_object_model(
    po: &PerObject,
    mesh: &TriMesh,
    dir: &Path,
    device: &Device,
) -> Result<PathBuf> {
    // The config is built in code; relative paths in it would be taken from `dir`.
    let dir = &std::path::absolute(dir)?;
    let encoder_run = std::path::absolute(&po.encoder_run)?;
    let data = dir.join("shape");
    std::fs::create_dir_all(&data).with_context(|| format!("{}", data.display()))?;
    physskin_geom::write_obj(&data.join("shape.obj"), mesh)?;
    let text = format!(
        "[run]\nname = \"run\"\nout_dir = {:?}\nseed = 1\n[data]\ndir = {:?}\nvalidation_shapes = 0\n\
         surface_points = 2048\ninterior_resolution = 20\n[model]\nencoder_run = {:?}\n\
         [model.decoder]\nhandles = {}\n[train]\nsteps = {}\nlr = 1e-4\nlr_final = 1e-5\n\
         warmup_fraction = 0.5\npoints_per_step = 400\ntransforms_per_step = 96\n\
         checkpoint_every = {}\nlog_every = 1000\n",
        dir.display().to_string(),
        data.display().to_string(),
        encoder_run.display().to_string(),
        po.handles,
        po.steps,
        po.steps
    );
    let cfg = physskin_train::TrainConfig::from_toml(&text, &dir.join("per_object.toml"))?;
    let summary = physskin_train::train(&cfg, device, physskin_train::Start::Restart, &mut |_| {})?;
    let model = std::path::absolute(dir.join("model.psk"))?;
    physskin_train::export_run(&summary.run_dir, &model, device)?;
    Ok(model)
}

fn drift(e0: f64, e_end: f64) -> f64 {
    (e_end - e0) / e0.abs().max(1e-12)
}

/// Relative L2 error of the displacements of `run` against `truth` over all samples.
fn error(run: &Run, truth: &Run) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for (a, b) in run.frames.iter().zip(&truth.frames) {
        for ((p, q), x) in a.iter().zip(b).zip(&truth.rest) {
            num += (p - q).norm_squared();
            den += (q - x).norm_squared();
        }
    }
    (num / den.max(1e-300)).sqrt()
}

/// Runs the study; `progress` gets one line per row.
pub fn run(
    config: &AccuracyConfig,
    out: &Path,
    device: &Device,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<Row>> {
    std::fs::create_dir_all(out).with_context(|| format!("{}", out.display()))?;
    // The scenes are built in code; their model paths must not depend on a folder.
    let mut config = config.clone();
    for m in &mut config.models {
        m.path = std::path::absolute(&m.path)?;
    }
    if !config.models[0].path.is_file() {
        bail!(
            "{}: the baseline model is missing; run `physskin demo` (or export a model) first",
            config.models[0].path.display()
        );
    }
    config.models.retain(|m| {
        let ok = m.path.is_file();
        if !ok {
            progress(&format!(
                "skipping {} ({} is missing; see configs/handles/ for how to make it)",
                m.label,
                m.path.display()
            ));
        }
        ok
    });
    let config = &config;
    let mut rows = Vec::new();
    for (si, study) in studies(&config.models[0].path).into_iter().enumerate() {
        if !config.scenes.iter().any(|s| s == study.name) {
            continue;
        }
        let scene_path = PathBuf::from(format!("accuracy/{}.toml", study.name));
        let base = |model: &Path,
                    cubature: usize,
                    newton: usize,
                    dt: f64,
                    mode: &str|
         -> Result<Scene> {
            let text = format!(
                "[output]\nformats = []\n[solver]\ndt = {dt}\nnewton_iterations = {newton}\nmode = \"{mode}\"\n[bake]\ncubature_points = {cubature}\ninterior_resolution = {INTERIOR_RESOLUTION}\n{}",
                studies(model).swap_remove(si).toml
            );
            Ok(Scene::from_toml(&text, &scene_path)?)
        };
        let b = config.baseline;
        // The baseline subspace run gives the shape, material and bounds the FEM uses.
        let first = &config.models[0];
        let (base_run, reference) = subspace_run(
            &base(&first.path, b.cubature, b.newton_iterations, b.dt, "full")?,
            device,
            config.duration,
            config.samples,
        )?;
        let truth = fem_run(
            &reference,
            &study,
            config.truth_cells,
            config.truth_dt,
            config.duration,
            config.samples,
        )?;
        let push_against = |truth: &Run,
                            rows: &mut Vec<Row>,
                            method: &str,
                            knob: &str,
                            setting: String,
                            run: &Run,
                            progress: &mut dyn FnMut(&str)| {
            let row = Row {
                scene: study.name.into(),
                method: method.into(),
                knob: knob.into(),
                setting,
                error: error(run, truth),
                ms_per_step: run.ms_per_step,
                dofs: run.dofs,
                rolled_back: run.rolled_back,
                energy_drift: run.energy_drift,
            };
            progress(&format!(
                "{:<11} {:<12} {:<9} {:<28} error {:>7.2} %  {:>9.2} ms/step  {} rolled back",
                row.scene,
                row.method,
                row.knob,
                row.setting,
                100.0 * row.error,
                row.ms_per_step,
                row.rolled_back
            ));
            rows.push(row);
        };
        let push = |rows: &mut Vec<Row>,
                    method: &str,
                    knob: &str,
                    setting: String,
                    run: &Run,
                    progress: &mut dyn FnMut(&str)| {
            push_against(&truth, rows, method, knob, setting, run, progress)
        };
        push(
            &mut rows,
            "fem (truth)",
            "baseline",
            format!("{} cells, dt 1/{:.0}", config.truth_cells, 1.0 / config.truth_dt),
            &truth,
            progress,
        );
        for &cells in &config.fem_cells {
            let r = fem_run(&reference, &study, cells, b.dt, config.duration, config.samples)?;
            push(
                &mut rows,
                "fem",
                "cells",
                format!("{cells} cells, dt 1/{:.0}", 1.0 / b.dt),
                &r,
                progress,
            );
        }
        push(
            &mut rows,
            "subspace",
            "baseline",
            format!("{}, {} cub, {} it, full", first.label, b.cubature, b.newton_iterations),
            &base_run,
            progress,
        );
        for m in config.models.iter().skip(1) {
            let (r, ..) = subspace_run(
                &base(&m.path, b.cubature, b.newton_iterations, b.dt, "full")?,
                device,
                config.duration,
                config.samples,
            )?;
            push(&mut rows, "subspace", "model", m.label.clone(), &r, progress);
        }
        if let Some(po) = &config.per_object {
            let model = per_object_model(
                po,
                &reference.mesh,
                &out.join("per_object").join(study.name),
                device,
            )?;
            let (r, _) = subspace_run(
                &base(&model, b.cubature, b.newton_iterations, b.dt, "full")?,
                device,
                config.duration,
                config.samples,
            )?;
            let label = format!("trained on this shape, m = {}, {} steps", po.handles, po.steps);
            push(&mut rows, "per-object", "baseline", label, &r, progress);
        }
        for &c in config.cubature.iter().filter(|&&c| c != b.cubature) {
            let (r, ..) = subspace_run(
                &base(&first.path, c, b.newton_iterations, b.dt, "full")?,
                device,
                config.duration,
                config.samples,
            )?;
            push(&mut rows, "subspace", "cubature", format!("{c} cubature points"), &r, progress);
        }
        for &n in config.newton_iterations.iter().filter(|&&n| n != b.newton_iterations) {
            let (r, ..) = subspace_run(
                &base(&first.path, b.cubature, n, b.dt, "full")?,
                device,
                config.duration,
                config.samples,
            )?;
            push(&mut rows, "subspace", "newton", format!("{n} Newton iterations"), &r, progress);
        }
        let (r, ..) = subspace_run(
            &base(&first.path, b.cubature, b.newton_iterations, b.dt, "fast")?,
            device,
            config.duration,
            config.samples,
        )?;
        push(&mut rows, "subspace", "mode", "fast Newton".into(), &r, progress);
        for &dt in config.dt.iter().filter(|&&d| (d - b.dt).abs() > 1e-12) {
            let (r, ..) = subspace_run(
                &base(&first.path, b.cubature, b.newton_iterations, dt, "full")?,
                device,
                config.duration,
                config.samples,
            )?;
            push(&mut rows, "subspace", "dt", format!("dt 1/{:.0} s", 1.0 / dt), &r, progress);
        }
        // The static sag of the clamped scenes: FEM's equilibrium against the subspace's,
        // reached by 4 s of strongly damped motion (α = 20/s; pins keep their usual
        // stiffness, which scales with 1/dt², so a large dt would loosen them).
        let clamped = study.floor.is_none()
            && !study.pins.is_empty()
            && reference.pins.iter().all(|(m, _)| m.is_static());
        if clamped {
            let truth = fem_static(&reference, &study, config.truth_cells)?;
            let setting = |c: usize| format!("static, {c} cells");
            push_against(
                &truth,
                &mut rows,
                "fem (truth)",
                "static",
                setting(config.truth_cells),
                &truth,
                progress,
            );
            for &cells in &config.fem_cells {
                let r = fem_static(&reference, &study, cells)?;
                push_against(&truth, &mut rows, "fem", "static", setting(cells), &r, progress);
            }
            for m in &config.models {
                let mut scene = base(&m.path, b.cubature, b.newton_iterations, b.dt, "full")?;
                scene.damping = Some(physskin_runtime::DampingScene {
                    mass: 20.0,
                    stiffness: 0.0,
                    object: None,
                });
                let (r, _) = subspace_run(&scene, device, 4.0, 1)?;
                let label = format!("static, {}", m.label);
                push_against(&truth, &mut rows, "subspace", "static", label, &r, progress);
            }
        }
    }
    let json = out.join("rows.json");
    std::fs::write(&json, serde_json::to_string_pretty(&rows)?)
        .with_context(|| format!("{}", json.display()))?;
    let report = out.join("report.md");
    std::fs::write(&report, markdown(config, &rows))
        .with_context(|| format!("{}", report.display()))?;
    plot::write(&rows, &out.join("pareto.png"))?;
    Ok(rows)
}

fn markdown(config: &AccuracyConfig, rows: &[Row]) -> String {
    let mut s = format!(
        "# Accuracy against full-space FEM\n\nGround truth: FEM at {} cells across the thinnest side, dt = 1/{:.0} s. Error: relative L2 of the surface displacement at {} matched times over {} s. Cost: median ms per step on this machine (`physskin accuracy`). Static rows (the clamped scenes' equilibrium under gravity, against FEM's static solve at the truth resolution): the subspace settles by 4 s of damped motion, and ms is the FEM's whole solve or the subspace's median step.\n",
        config.truth_cells,
        1.0 / config.truth_dt,
        config.samples,
        config.duration
    );
    let mut scenes: Vec<&str> = rows.iter().map(|r| r.scene.as_str()).collect();
    scenes.dedup();
    for scene in scenes {
        s.push_str(&format!(
            "\n## {scene}\n\nWhat each knob buys (error, ms/step), from the baseline:\n\n"
        ));
        let here: Vec<&Row> = rows.iter().filter(|r| r.scene == scene).collect();
        let base = here.iter().copied().find(|r| r.method == "subspace" && r.knob == "baseline");
        for (knob, what) in [
            ("model", "handles / model"),
            ("cubature", "cubature points"),
            ("newton", "Newton iterations"),
            ("mode", "fast instead of full Newton"),
            ("dt", "time step"),
            ("cells", "full-space FEM resolution"),
            ("static", "static sag (equilibrium, against FEM's)"),
        ] {
            let start = if knob == "cells" || knob == "static" { None } else { base };
            let line: Vec<String> = start
                .into_iter()
                .chain(here.iter().copied().filter(|r| r.knob == knob))
                .map(|r| {
                    format!("{}: {:.1} %, {:.1} ms", r.setting, 100.0 * r.error, r.ms_per_step)
                })
                .collect();
            if line.len() > 1 {
                s.push_str(&format!("- {what}: {}\n", line.join(" → ")));
            }
        }
        s.push_str("\n| method | knob | setting | error | ms/step | energy drift | DOFs | rolled back |\n|---|---|---|---:|---:|---:|---:|---:|\n");
        for r in rows.iter().filter(|r| r.scene == scene) {
            s.push_str(&format!(
                "| {} | {} | {} | {:.2} % | {:.2} | {:+.2} % | {} | {} |\n",
                r.method,
                r.knob,
                r.setting,
                100.0 * r.error,
                r.ms_per_step,
                100.0 * r.energy_drift,
                r.dofs,
                r.rolled_back
            ));
        }
    }
    s
}
