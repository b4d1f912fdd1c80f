//! One run of a scene: the subspace (through the runtime's scene setup) or the FEM
//! reference (dynamic or static), sampled at matched times; the per-object baseline's
//! training; and the error and energy measures.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use burn::prelude::Device;
use physskin_fem::{FemBody, FemMaterial, FemSettings, TetMesh};
use physskin_geom::{TriMesh, Vec3};
use physskin_runtime::{Scene, build};
use physskin_sim::{Material, Motion, Simulation, StepStatus};

use super::PerObject;
use super::studies::Study;

/// What the FEM needs to reproduce a built scene: the placed surface, the material, the
/// bounds the pin boxes refer to, and each pin's motion and pivot.
pub(super) struct Reference {
    pub(super) mesh: TriMesh,
    pub(super) material: Material,
    pub(super) bounds: (Vec3, Vec3),
    pub(super) pins: Vec<(Motion, Vec3)>,
}

/// Surface trajectories at the matched sample times, and the step cost.
pub(super) struct Run {
    pub(super) frames: Vec<Vec<Vec3>>,
    pub(super) rest: Vec<Vec3>,
    pub(super) ms_per_step: f64,
    pub(super) dofs: usize,
    pub(super) rolled_back: usize,
    pub(super) energy_drift: Option<f64>,
}

pub(super) fn sample_steps(duration: f64, samples: usize, dt: f64) -> Vec<usize> {
    (1..=samples)
        .map(|k| ((duration * k as f64 / samples as f64) / dt).round().max(1.0) as usize)
        .collect()
}

pub(super) fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

pub(super) fn subspace_run(
    scene: &Scene,
    device: &Device,
    duration: f64,
    samples: usize,
) -> Result<(Run, Reference)> {
    let setup = build(scene, device)?;
    let bounds = setup.objects[0].bounds;
    let pins = setup.pin_motions.iter().map(|(_, m, pivot)| (m.clone(), *pivot)).collect();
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
    let dofs = sim.bodies[0].space.dim() - sim.bodies[0].fixed_dofs().len();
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
pub(super) type FemSetup = (FemBody, Vec<(usize, [f64; 4])>, Vec<Option<usize>>);

pub(super) fn fem_setup(reference: &Reference, study: &Study, cells: usize) -> Result<FemSetup> {
    let (mesh, material, bounds) = (&reference.mesh, &reference.material, reference.bounds);
    let (a, b) = bounds;
    // Grid planes on every pin box face inside the object, so the pinned nodes cover the
    // pin's region exactly (the clamp of the subspace), with no slack.
    let planes: Vec<(usize, f64)> = study
        .pins
        .iter()
        .flat_map(|pin| {
            (0..3).flat_map(move |k| {
                [pin.lo[k], pin.hi[k]]
                    .into_iter()
                    .filter(|f| *f > 0.0 && *f < 1.0)
                    .map(move |f| (k, a[k] + f * (b[k] - a[k])))
            })
        })
        .collect();
    let tets = TetMesh::from_mesh_through_conforming(mesh, cells, &planes)?;
    let located = tets.locate(&mesh.vertices);
    let body = FemBody::new(tets, FemMaterial::neohookean(material), material.density)?;
    let pin_of: Vec<Option<usize>> = body
        .mesh
        .vertices
        .iter()
        .map(|p| {
            study.pins.iter().position(|pin| {
                (0..3).all(|k| {
                    let f = (p[k] - a[k]) / (b[k] - a[k]).max(1e-12);
                    f >= pin.lo[k] - 1e-9 && f <= pin.hi[k] + 1e-9
                })
            })
        })
        .collect();
    Ok((body, located, pin_of))
}

/// The FEM settings of `study` at step `dt`: its floor, and gravity only where the scene
/// has it (the twist has none), as in the subspace.
fn fem_settings(study: &Study, dt: f64) -> FemSettings {
    let d = FemSettings::default();
    let gravity = if study.gravity { d.gravity } else { Vec3::zeros() };
    FemSettings { dt, floor: study.floor, gravity, ..d }
}

/// The static equilibrium under the scene's gravity (the pins held), as a one-sample run.
pub(super) fn fem_static(reference: &Reference, study: &Study, cells: usize) -> Result<Run> {
    let (body, located, pin_of) = fem_setup(reference, study, cells)?;
    let pinned: Vec<bool> = pin_of.iter().map(Option::is_some).collect();
    let t0 = Instant::now();
    let settings = fem_settings(study, FemSettings::default().dt);
    let (x, _) = body.static_solve(&pinned, &settings)?;
    Ok(Run {
        frames: vec![body.mesh.interpolate(&x, &located)],
        rest: reference.mesh.vertices.clone(),
        ms_per_step: t0.elapsed().as_secs_f64() * 1e3,
        dofs: 3 * pinned.iter().filter(|p| !**p).count(),
        rolled_back: 0,
        energy_drift: None,
    })
}

pub(super) fn fem_run(
    reference: &Reference,
    study: &Study,
    cells: usize,
    dt: f64,
    duration: f64,
    samples: usize,
) -> Result<Run> {
    let (mut body, located, pin_of) = fem_setup(reference, study, cells)?;
    let mesh = &reference.mesh;
    // The floor touches the object's own surface, as in the subspace.
    body.contact = Some(located.clone());
    let pinned: Vec<bool> = pin_of.iter().map(Option::is_some).collect();
    let moving = reference.pins.iter().any(|(m, _)| !m.is_static());
    let settings = fem_settings(study, dt);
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
pub(super) fn per_object_model(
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

/// (E_end − E_0)/|E_0|, or `None` where the body starts with no energy to measure against
/// (at rest, no gravity: the twist, whose pins supply all of it).
pub(super) fn drift(e0: f64, e_end: f64) -> Option<f64> {
    (e0.abs() > 1e-9 * e_end.abs().max(f64::MIN_POSITIVE)).then(|| (e_end - e0) / e0.abs())
}

/// Relative L2 error of the displacements of `run` against `truth` over all samples.
pub(super) fn error(run: &Run, truth: &Run) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for (a, b) in run.frames.iter().zip(&truth.frames) {
        for ((p, q), x) in a.iter().zip(b).zip(&truth.rest) {
            num += (p - q).norm_squared();
            den += (q - x).norm_squared();
        }
    }
    (num / den.max(1e-300)).sqrt()
}

/// The coarser resolution the truth is extrapolated with: ⅔ of `cells` (6 → 4), or none.
pub(super) fn truth_partner(cells: usize) -> Option<usize> {
    let coarse = ((cells as f64) * 2.0 / 3.0).round() as usize;
    (coarse >= 1 && coarse < cells).then_some(coarse)
}

/// The ground truth: `fine` extrapolated to h → 0 with `coarse` (the same times, `ratio` =
/// coarse cell / fine cell), vertex by vertex: x₀ = (r² x_h − x_rh) / (r² − 1). Linear
/// tets are stiff in bending and converge as h² (`physskin_fem::extrapolate`); at 6 cells
/// through the clamped beam still sags 9 % short of its limit, within 2 % of beam theory.
pub(super) fn extrapolated(fine: &Run, coarse: &Run, ratio: f64) -> Run {
    let r2 = ratio * ratio;
    let frames = fine
        .frames
        .iter()
        .zip(&coarse.frames)
        .map(|(f, c)| f.iter().zip(c).map(|(a, b)| (a * r2 - b) / (r2 - 1.0)).collect())
        .collect();
    Run {
        frames,
        rest: fine.rest.clone(),
        ms_per_step: fine.ms_per_step,
        dofs: fine.dofs,
        rolled_back: fine.rolled_back,
        energy_drift: fine.energy_drift,
    }
}
