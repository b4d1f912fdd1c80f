//! One run of a scene: the subspace (through the runtime's scene setup) or the FEM
//! reference (dynamic or static), sampled at matched times; the per-object baseline's
//! training; and the error and energy measures.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use burn::prelude::Device;
use physskin_fem::{FemBody, FemMaterial, FemSettings, FemState, TetMesh};
use physskin_geom::{OccupancyGrid, TriMesh, Vec3};
use physskin_runtime::{OutputKind, Scene, build, interior_grid_resolution};
use physskin_sim::{Material, Motion, Simulation, StepStatus};
use serde::{Deserialize, Serialize};

use super::PerObject;
use super::scene::{FemPin, StudyScene};

/// The solid the FEM meshes: the bake's own inside test.
pub(super) enum Solid {
    /// A mesh: generalised winding number ≥ ½ of `Reference::mesh`.
    Mesh,
    /// A point cloud or splats: the occupancy the bake samples, at the bake's resolution.
    Occupancy(OccupancyGrid),
}

/// What the FEM needs to reproduce a built scene: the placed surface (mesh vertices, cloud
/// points or splat centres, with faces for a mesh), the solid, the material, the bounds the
/// pin boxes refer to, each pin's motion and pivot, and the contact points point forces act
/// on.
pub(super) struct Reference {
    pub(super) mesh: TriMesh,
    pub(super) solid: Solid,
    pub(super) material: Material,
    pub(super) bounds: (Vec3, Vec3),
    pub(super) pins: Vec<(Motion, Vec3)>,
    pub(super) contact_rest: Vec<Vec3>,
    /// The solid's volume as the bake sees it (m³): a closed mesh's, or the occupancy's.
    pub(super) volume: Option<f64>,
    /// The object's initial velocity (m/s) and angular velocity (rad/s, about its centre
    /// of mass).
    pub(super) velocity: (Vec3, Vec3),
}

/// A FEM run's mesh and how its Newton solves went (the report states the truth's
/// resolution and any step that missed its tolerance).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FemStats {
    /// Cells across the thinnest side.
    pub cells: usize,
    /// Cell side, m.
    pub cell: f64,
    /// Tetrahedra.
    pub tets: usize,
    /// Steps (or the static solve) whose Newton iterations ended above the tolerance.
    pub unconverged: usize,
    /// Steps solved.
    pub steps: usize,
}

/// Surface trajectories at the matched sample times, and the step cost.
pub(super) struct Run {
    pub(super) frames: Vec<Vec<Vec3>>,
    pub(super) rest: Vec<Vec3>,
    pub(super) ms_per_step: f64,
    pub(super) dofs: usize,
    pub(super) rolled_back: usize,
    pub(super) energy_drift: Option<f64>,
    /// FEM runs only.
    pub(super) fem: Option<FemStats>,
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
    let output = setup.objects[0].output.clone();
    let mut sim = Simulation::new(setup.bodies, scene.solver);
    let space = &sim.bodies[0].space;
    let rest: Vec<Vec3> = space.surface_rest.iter().map(|p| Vec3::from(*p)).collect();
    let contact_rest = space.contact_rest.iter().map(|p| Vec3::from(*p)).collect();
    let mesh = TriMesh { vertices: rest.clone(), faces: space.surface_faces.clone() };
    let o = &scene.objects[0];
    // The bake's solid: a cloud's or splats' occupancy at the bake's own resolution.
    let resolution = interior_grid_resolution(&rest, scene.bake.interior_resolution);
    let source = Path::new(&o.name);
    let solid = match &output {
        OutputKind::Mesh => Solid::Mesh,
        OutputKind::Points => {
            Solid::Occupancy(OccupancyGrid::of_points(&rest, None, resolution, source)?)
        }
        OutputKind::Splats { world, .. } => {
            Solid::Occupancy(OccupancyGrid::of_splats(world, resolution, source)?)
        }
    };
    let volume = match &solid {
        Solid::Mesh => mesh.is_watertight().then(|| mesh.signed_volume().abs()),
        Solid::Occupancy(grid) => Some(grid.interior().total_volume()),
    };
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
            fem: None,
        },
        Reference {
            mesh,
            solid,
            material,
            bounds,
            pins,
            contact_rest,
            volume,
            velocity: (Vec3::from(o.placement.velocity), Vec3::from(o.placement.angular_velocity)),
        },
    ))
}

/// The FEM body of `reference` at `cells` across, where its surface vertices sit in it,
/// and which pin (if any) holds each FEM vertex; with the scene's point forces on it.
pub(super) type FemSetup = (FemBody, Vec<(usize, [f64; 4])>, Vec<Option<usize>>);

pub(super) fn fem_setup(
    reference: &Reference,
    study: &StudyScene,
    cells: usize,
    truth: bool,
) -> Result<FemSetup> {
    let (mesh, material) = (&reference.mesh, &reference.material);
    let tets = fem_tets(reference, study, cells)?;
    let located = tets.locate(&mesh.vertices);
    let mut body = FemBody::new(tets, FemMaterial::neohookean(material), material.density)?;
    let pin_of = pinned_vertices(study, &body, reference.bounds);
    check_fem_body(reference, study, &body, &pin_of, cells, truth)?;
    // Each point force on the contact point the subspace loads: the one nearest `at`.
    for (force, at) in &study.point_forces {
        let nearest = reference
            .contact_rest
            .iter()
            .min_by(|p, q| (*p - at).norm_squared().total_cmp(&(*q - at).norm_squared()))
            .copied()
            .unwrap_or(*at);
        let located = body.mesh.locate(&[nearest]);
        body.loads.push((located[0], *force));
    }
    Ok((body, located, pin_of))
}

/// The tet mesh of `reference`'s solid at `cells` across its thinnest side, with grid
/// planes on every pin box face inside the object, so the pinned nodes cover the pin's
/// region exactly (the clamp of the subspace), with no slack.
fn fem_tets(reference: &Reference, study: &StudyScene, cells: usize) -> Result<TetMesh> {
    let (a, b) = reference.bounds;
    let inner = |k: usize, x: f64| x > a[k] && x < b[k];
    let planes: Vec<(usize, f64)> = study
        .pins
        .iter()
        .flat_map(|pin| {
            (0..3).flat_map(move |k| match pin {
                FemPin::Fraction { lo, hi } => [lo[k], hi[k]]
                    .into_iter()
                    .filter(|f| *f > 0.0 && *f < 1.0)
                    .map(|f| (k, a[k] + f * (b[k] - a[k])))
                    .collect::<Vec<_>>(),
                FemPin::Box { min, max } => {
                    [min[k], max[k]].into_iter().filter(|x| inner(k, *x)).map(|x| (k, x)).collect()
                }
                FemPin::Sphere { .. } => Vec::new(),
            })
        })
        .collect();
    match &reference.solid {
        Solid::Mesh => TetMesh::from_mesh_through_conforming(&reference.mesh, cells, &planes),
        Solid::Occupancy(grid) => {
            let cell = (b - a).min() / cells as f64;
            TetMesh::voxelize_conforming(&|p| grid.contains(p), a, b - Vec3::repeat(1e-9), cell, &planes)
        }
    }
    .with_context(|| {
        format!(
            "{}: no FEM mesh at {cells} cells across the thinnest side (its interior may be \
             empty at this resolution: raise truth_cells (scene_truth_cells) / fem_cells, or check the shape is closed)",
            study.source
        )
    })
}

/// Which pin (if any) holds each FEM vertex.
fn pinned_vertices(study: &StudyScene, body: &FemBody, (a, b): (Vec3, Vec3)) -> Vec<Option<usize>> {
    let size = (b - a).max();
    body.mesh
        .vertices
        .iter()
        .map(|p| {
            study.pins.iter().position(|pin| match pin {
                FemPin::Fraction { lo, hi } => (0..3).all(|k| {
                    let f = (p[k] - a[k]) / (b[k] - a[k]).max(1e-12);
                    f >= lo[k] - 1e-9 && f <= hi[k] + 1e-9
                }),
                FemPin::Box { min, max } => {
                    (0..3).all(|k| p[k] >= min[k] - 1e-9 * size && p[k] <= max[k] + 1e-9 * size)
                }
                FemPin::Sphere { center, radius } => {
                    (p - Vec3::from(*center)).norm() <= radius + 1e-9 * size
                }
            })
        })
        .collect()
}

/// Refuses a FEM body that is not a fair reference for the object: a pin that holds no
/// vertex, a truth mesh with the wrong volume, everything pinned, or a part no pin holds.
fn check_fem_body(
    reference: &Reference,
    study: &StudyScene,
    body: &FemBody,
    pin_of: &[Option<usize>],
    cells: usize,
    truth: bool,
) -> Result<()> {
    if let Some(k) = (0..study.pins.len()).find(|k| !pin_of.contains(&Some(*k))) {
        bail!(
            "effects.pins[{k}] holds no vertex of the FEM mesh at {cells} cells across ({:.4} m \
             cells) of {}: make its region larger than a cell, or raise the FEM resolution",
            body.mesh.cell,
            study.source
        );
    }
    // The truth must be the object: a resolution whose voxels miss most of a thin solid (or
    // swell a sparse one) would be a truth of some other shape. Coarse rows may be crude:
    // showing that is their job.
    if let (true, Some(v)) = (truth, reference.volume) {
        let ratio = body.mesh.volume() / v;
        if !(TRUTH_VOLUME.0..=TRUTH_VOLUME.1).contains(&ratio) {
            bail!(
                "{}: its FEM mesh at {cells} cells across ({:.4} m cells) holds {:.0} % of the \
                 object's volume ({v:.3e} m³): the voxels cannot resolve its thin parts; raise \
                 truth_cells (or its scene_truth_cells)",
                study.source,
                body.mesh.cell,
                100.0 * ratio
            );
        }
    }
    if pin_of.iter().all(Option::is_some) {
        bail!(
            "{}: at {cells} cells across ({:.4} m cells) every FEM vertex lies in a pin, so nothing \
             moves; make the pins smaller than the object, or raise the FEM resolution",
            study.source,
            body.mesh.cell
        );
    }
    // A part of the solid no pin holds would fall away in FEM, where the subspace moves
    // the object as one body (its field spans the gaps): no fair comparison.
    if study.pinned() {
        let held = body.parts_holding(&pin_of.iter().map(Option::is_some).collect::<Vec<_>>());
        let free = held.iter().filter(|h| !**h).count();
        if free > 0 {
            bail!(
                "{}: its FEM mesh at {cells} cells across has {} separate parts, {free} of them \
                 held by no pin: in FEM they would fall away, while the subspace moves the object \
                 as one body, so the comparison would be unfair. Pin every part (or study a \
                 connected mesh)",
                study.source,
                held.len()
            );
        }
    }
    Ok(())
}

/// The FEM settings of `study` at step `dt`: its floor, its gravity (none where the scene
/// has none: the twist) and its constant forces as the acceleration they give `body`, as
/// the subspace spreads them by mass.
fn fem_settings(study: &StudyScene, body: &FemBody, dt: f64) -> FemSettings {
    let gravity = study.gravity + study.constant_force / body.total_mass();
    FemSettings { dt, floor: study.floor, gravity, ..FemSettings::default() }
}

fn stats(body: &FemBody, cells: usize, unconverged: usize, steps: usize) -> FemStats {
    FemStats { cells, cell: body.mesh.cell, tets: body.mesh.tets.len(), unconverged, steps }
}

/// The truth's tet volume may differ from the object's by this factor at most.
const TRUTH_VOLUME: (f64, f64) = (0.5, 2.0);

/// Newton iterations at most for a static FEM solve.
const STATIC_NEWTON_ITERATIONS: usize = 200;

/// The static equilibrium under the scene's loads (the pins held), as a one-sample run.
/// `truth`: this resolution is one of the truth's (its mesh must hold the object).
pub(super) fn fem_static(
    reference: &Reference,
    study: &StudyScene,
    cells: usize,
    truth: bool,
) -> Result<Run> {
    let (body, located, pin_of) = fem_setup(reference, study, cells, truth)?;
    let pinned: Vec<bool> = pin_of.iter().map(Option::is_some).collect();
    let t0 = Instant::now();
    // Large sags (a soft clamped body) take Newton more than the dynamic steps' 30
    // iterations from rest; a solve that still misses its tolerance is counted.
    let settings = FemSettings {
        newton_iterations: STATIC_NEWTON_ITERATIONS,
        ..fem_settings(study, &body, FemSettings::default().dt)
    };
    let (x, report) = body.static_solve(&pinned, &settings)?;
    Ok(Run {
        frames: vec![body.mesh.interpolate(&x, &located)],
        rest: reference.mesh.vertices.clone(),
        ms_per_step: t0.elapsed().as_secs_f64() * 1e3,
        dofs: 3 * pinned.iter().filter(|p| !**p).count(),
        rolled_back: 0,
        energy_drift: None,
        fem: Some(stats(&body, cells, usize::from(!report.converged), 1)),
    })
}

/// `truth`: this resolution is one of the truth's (its mesh must hold the object).
pub(super) fn fem_run(
    reference: &Reference,
    study: &StudyScene,
    cells: usize,
    truth: bool,
    dt: f64,
    duration: f64,
    samples: usize,
) -> Result<Run> {
    let (mut body, located, pin_of) = fem_setup(reference, study, cells, truth)?;
    let mesh = &reference.mesh;
    // The floor touches the object's own surface, as in the subspace.
    body.contact = Some(located.clone());
    if let Some((alpha, beta)) = study.damping {
        body.set_rayleigh_damping(alpha, beta);
    }
    let pinned: Vec<bool> = pin_of.iter().map(Option::is_some).collect();
    let moving = reference.pins.iter().any(|(m, _)| !m.is_static());
    let settings = fem_settings(study, &body, dt);
    let mut state = initial_state(&body, reference.velocity);
    let e0 = body.total_energy(&state, &settings.gravity);
    let steps = sample_steps(duration, samples, dt);
    let mut frames = Vec::new();
    let mut times = Vec::new();
    let mut unconverged = 0;
    let last = *steps.last().unwrap_or(&1);
    for s in 1..=last {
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
        let report = body.step(&mut state, &pinned, targets.as_deref(), &settings)?;
        unconverged += usize::from(!report.converged);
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
        fem: Some(stats(&body, cells, unconverged, last)),
    })
}

/// The rest state moving as the scene's object starts: v + ω × (x − c), c the FEM body's
/// centre of mass (the subspace spins its own about its own).
fn initial_state(body: &FemBody, (v, w): (Vec3, Vec3)) -> FemState {
    let mut state = body.rest_state();
    if v.iter().chain(w.iter()).any(|c| *c != 0.0) {
        let m = body.total_mass();
        let com: Vec3 =
            body.mesh.vertices.iter().zip(&body.mass).map(|(x, mi)| x * *mi).sum::<Vec3>() / m;
        state.v = body.mesh.vertices.iter().map(|x| v + w.cross(&(x - com))).collect();
    }
    state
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
        fem: fine.fem,
    }
}
