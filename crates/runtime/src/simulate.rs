//! Runs a scene: build the bodies with only the listed effects, step, write every asked-for
//! output in the input's units, and summarise.

use std::path::PathBuf;
use std::time::Instant;

use burn::prelude::*;
use physskin_sim::nalgebra::{Matrix3, Vector3};
use physskin_sim::{Body, Simulation, StepStatus};

use crate::output::{
    AnimatedSurface, Camera, render_png, write_contact_sheet, write_glb, write_usda,
};
use crate::setup::{OutputKind, build, up_axis};
use crate::{FrameWriter, RuntimeError, Scene};

/// One object at one frame, for progress output.
#[derive(Debug, Clone)]
pub struct FrameLog {
    /// Frame index (1-based; frame 0 is the initial state).
    pub frame: usize,
    /// Frames in the scene.
    pub frames: usize,
    /// Object name.
    pub object: String,
    /// Newton iterations.
    pub iterations: usize,
    /// Step status.
    pub status: StepStatus,
    /// Lowest surface point along the up axis, m.
    pub min_height: f64,
    /// Step wall time, ms.
    pub step_ms: f64,
}

/// What a finished simulation produced.
#[derive(Debug, Clone)]
pub struct SimulationSummary {
    /// Output directory.
    pub out_dir: PathBuf,
    /// Frames simulated.
    pub frames: usize,
    /// Per-frame files written (OBJ, PLY, splat PLY).
    pub frame_files: usize,
    /// Whole-animation files written (glb, usda, PNG contact sheet and previews).
    pub animation_files: Vec<PathBuf>,
    /// Bake time per object, ms.
    pub bake_ms: Vec<(String, f64)>,
    /// Median step time, ms.
    pub median_step_ms: f64,
    /// Steps that were rolled back.
    pub rolled_back: usize,
    /// Contact proximity queries over the run (0 without obstacles and contact).
    pub contact_queries: usize,
    /// Lowest surface point over all frames and objects along the up axis, m.
    pub min_height: f64,
    /// Lowest surface point at frame 0, m.
    pub initial_min_height: f64,
    /// Largest object size, m.
    pub size: f64,
    /// Largest distance of a pinned point from its target over the run, m.
    pub max_pin_error: f64,
    /// Total energy (kinetic + elastic + potentials, all objects) at the start, J.
    pub initial_energy: f64,
    /// Largest total energy over the run, J.
    pub max_energy: f64,
    /// Whether an effect of the scene can supply energy (moving pins or obstacles, wind,
    /// object contact); without one the total may not grow.
    pub energy_supplied: bool,
    /// Steps that needed substeps.
    pub substepped: usize,
    /// Repairs and notes made on the inputs, for the user to see.
    pub warnings: Vec<String>,
}

/// Frames kept in memory for the whole-animation outputs, per object (file units, f32).
struct Recording {
    surfaces: Vec<AnimatedSurface>,
}

/// Surface positions of a body in file units.
fn file_positions(b: &Body, units: f64, buf: &mut Vec<[f64; 3]>) {
    b.space.surface_positions(&b.z, buf);
    for p in buf.iter_mut() {
        *p = p.map(|c| c / units);
    }
}

/// A preview stand-in for a surface without faces: two small crossed triangles per point
/// (at most 20,000 points), so clouds and splats show up in the PNGs.
struct Glyphs {
    picked: Vec<usize>,
    size: f32,
}

impl Glyphs {
    fn new(n: usize, size: f32) -> Glyphs {
        let stride = n.div_ceil(20_000).max(1);
        Glyphs { picked: (0..n).step_by(stride).collect(), size }
    }

    fn faces(&self) -> Vec<[u32; 3]> {
        (0..self.picked.len() as u32)
            .flat_map(|i| [[6 * i, 6 * i + 1, 6 * i + 2], [6 * i + 3, 6 * i + 4, 6 * i + 5]])
            .collect()
    }

    fn vertices(&self, points: &[[f64; 3]]) -> Vec<[f32; 3]> {
        let h = self.size;
        let mut out = Vec::with_capacity(self.picked.len() * 6);
        for &i in &self.picked {
            let p = points[i].map(|c| c as f32);
            out.extend_from_slice(&[
                [p[0] - h, p[1] - h, p[2]],
                [p[0] + h, p[1] - h, p[2]],
                [p[0], p[1] + h, p[2]],
                [p[0], p[1] - h, p[2] - h],
                [p[0], p[1] - h, p[2] + h],
                [p[0], p[1] + h, p[2]],
            ]);
        }
        out
    }
}

/// Runs `scene` with inference on `device`. `progress` sees every object-frame.
pub fn simulate(
    scene: &Scene,
    device: &Device,
    progress: &mut dyn FnMut(&FrameLog),
) -> Result<SimulationSummary, RuntimeError> {
    let axis = up_axis(scene);
    let setup = build(scene, device)?;
    let mut warnings = setup.warnings;
    let objects = setup.objects;
    let pins = setup.pins;
    let obstacles = setup.obstacles;
    // Effect columns: the union of the bodies' effect names, in first-seen order.
    let mut names: Vec<&'static str> = Vec::new();
    for b in &setup.bodies {
        for n in b.effects.iter().map(|e| e.name()).chain(b.contact.as_ref().map(|_| "contact")) {
            if !names.contains(&n) {
                names.push(n);
            }
        }
    }
    let out = &scene.output;
    let mut writer = FrameWriter::create(&out.dir, &names)?;
    let mut sim = Simulation::new(setup.bodies, scene.solver.params());
    let record = out.wants("glb") || out.wants("usda") || out.wants("png");
    let glyphs: Vec<Option<Glyphs>> = objects
        .iter()
        .zip(&sim.bodies)
        .map(|(o, b)| match o.output {
            OutputKind::Mesh => None,
            _ => {
                let n = b.space.surface_rest.len();
                let (lo, hi) = o.bounds;
                let size = ((hi - lo).max() / o.units / (n as f64).sqrt().max(1.0) * 0.6) as f32;
                Some(Glyphs::new(n, size))
            }
        })
        .collect();
    let mut recording = Recording {
        surfaces: objects
            .iter()
            .zip(&sim.bodies)
            .zip(&glyphs)
            .map(|((o, b), g)| AnimatedSurface {
                name: o.name.clone(),
                faces: g.as_ref().map_or_else(|| b.space.surface_faces.clone(), Glyphs::faces),
                frames: Vec::new(),
            })
            .collect(),
    };
    let units = objects.first().map_or(1.0, |o| o.units);
    // Obstacles are recorded too (in the first object's file units), so previews and the
    // animation files show what the objects touch.
    let obstacle_surfaces: Vec<(Vec<[f64; 3]>, AnimatedSurface)> = obstacles
        .iter()
        .map(|o| {
            let (v, f) = o.local_surface();
            let name = format!("obstacle_{}", o.name);
            (v, AnimatedSurface { name, faces: f, frames: Vec::new() })
        })
        .collect();
    let mut obstacle_surfaces = obstacle_surfaces;
    let record_obstacles = |time: f64, surfaces: &mut Vec<(Vec<[f64; 3]>, AnimatedSurface)>| {
        for ((local, s), o) in surfaces.iter_mut().zip(&obstacles) {
            let pose = o.pose(time);
            s.frames.push(
                local
                    .iter()
                    .map(|p| {
                        let w = pose * physskin_sim::nalgebra::Point3::from(*p);
                        [(w.x / units) as f32, (w.y / units) as f32, (w.z / units) as f32]
                    })
                    .collect(),
            );
        }
    };
    let mut frame_files = 0;
    let mut positions = Vec::new();
    let (mut min_height, mut initial_min_height) = (f64::INFINITY, f64::INFINITY);
    let mut max_pin_error: f64 = 0.0;
    let mut write_frame = |frame: usize,
                           sim: &Simulation,
                           recording: &mut Recording,
                           writer: &FrameWriter,
                           frame_files: &mut usize|
     -> Result<f64, RuntimeError> {
        let mut lowest = f64::INFINITY;
        for (i, (b, o)) in sim.bodies.iter().zip(&objects).enumerate() {
            file_positions(b, o.units, &mut positions);
            lowest = lowest
                .min(positions.iter().map(|p| p[axis] * o.units).fold(f64::INFINITY, f64::min));
            let faces = &b.space.surface_faces;
            if out.wants("obj") && matches!(o.output, OutputKind::Mesh) {
                writer.write_obj(&o.name, frame, &positions, faces)?;
                *frame_files += 1;
            }
            // A point cloud has no faces for OBJ: any per-frame format asked for gives PLY.
            let points_ply =
                matches!(o.output, OutputKind::Points) && (out.wants("obj") || out.wants("ply"));
            if points_ply || (out.wants("ply") && matches!(o.output, OutputKind::Mesh)) {
                writer.write_ply(&o.name, frame, &positions, faces)?;
                *frame_files += 1;
            }
            if let OutputKind::Splats { world, jacobians } = &o.output
                && (out.wants("splats") || out.wants("ply") || out.wants("obj"))
            {
                write_splats(writer, &o.name, frame, b, world, jacobians, o.units)?;
                *frame_files += 1;
            }
            if record {
                let frame_vertices = match &glyphs[i] {
                    None => positions.iter().map(|p| p.map(|c| c as f32)).collect(),
                    Some(g) => g.vertices(&positions),
                };
                recording.surfaces[i].frames.push(frame_vertices);
            }
        }
        Ok(lowest)
    };
    initial_min_height =
        initial_min_height.min(write_frame(0, &sim, &mut recording, &writer, &mut frame_files)?);
    min_height = min_height.min(initial_min_height);
    if record {
        record_obstacles(0.0, &mut obstacle_surfaces);
    }
    let mut step_ms = Vec::with_capacity(out.frames);
    let (mut rolled_back, mut contact_queries, mut substepped) = (0, 0, 0);
    let (mut initial_energy, mut max_energy) = (f64::NAN, f64::NEG_INFINITY);
    for frame in 1..=out.frames {
        let t0 = Instant::now();
        let report = sim.step();
        step_ms.push(t0.elapsed().as_secs_f64() * 1e3);
        if frame == 1 {
            initial_energy = report.bodies.iter().map(|r| r.energy_start).sum();
        }
        max_energy = max_energy.max(report.bodies.iter().map(|r| r.total_energy()).sum());
        substepped += report.bodies.iter().filter(|r| r.substeps > 1).count();
        for (i, pin) in &pins {
            max_pin_error = max_pin_error.max(pin.max_error(
                &sim.bodies[*i].space,
                &sim.bodies[*i].z,
                sim.time,
            ));
        }
        for b in &sim.bodies {
            for c in b.clamps() {
                max_pin_error = max_pin_error.max(c.max_error(&b.space, &b.z, sim.time));
            }
        }
        let low = write_frame(frame, &sim, &mut recording, &writer, &mut frame_files)?;
        if record {
            record_obstacles(sim.time, &mut obstacle_surfaces);
        }
        min_height = min_height.min(low);
        for (b, r) in sim.bodies.iter().zip(&report.bodies) {
            let low = b.surface_min(axis);
            if matches!(r.status, StepStatus::RolledBack(_)) {
                rolled_back += 1;
            }
            contact_queries += r.contact_queries;
            let status = match &r.status {
                StepStatus::Converged => "converged".to_string(),
                StepStatus::MaxIterations => "max_iterations".to_string(),
                StepStatus::RolledBack(why) => format!("rolled_back: {}", why.replace(',', ";")),
            };
            let effects: String = names
                .iter()
                .map(|n| {
                    let e: f64 = r.effects.iter().filter(|e| e.name == *n).map(|e| e.energy).sum();
                    format!(",{e:.6e}")
                })
                .collect();
            writer.write_row(&format!(
                "{frame},{:.6},{},{status},{},{:.3e},{:.6e},{:.6e}{effects},{:.6e},{},{},{low:.6},{:.3},{:.3},{:.3},{:.3}",
                sim.time,
                b.name,
                r.iterations,
                r.residual,
                r.kinetic,
                r.elastic,
                r.total_energy(),
                r.contact_queries,
                r.substeps,
                report.total_ms,
                r.assemble_ms,
                r.solve_ms,
                r.line_search_ms
            ))?;
            progress(&FrameLog {
                frame,
                frames: out.frames,
                object: b.name.clone(),
                iterations: r.iterations,
                status: r.status.clone(),
                min_height: low,
                step_ms: report.total_ms,
            });
        }
    }
    let mut animation_files = Vec::new();
    let fps = 1.0 / scene.solver.dt;
    let obstacle_surfaces: Vec<AnimatedSurface> =
        obstacle_surfaces.into_iter().map(|(_, s)| s).filter(|s| !s.faces.is_empty()).collect();
    let meshes: Vec<AnimatedSurface> = recording
        .surfaces
        .iter()
        .zip(&objects)
        .filter(|(_, o)| matches!(o.output, OutputKind::Mesh))
        .map(|(s, _)| s.clone())
        .chain(obstacle_surfaces.iter().cloned())
        .collect();
    recording.surfaces.extend(obstacle_surfaces);
    if record
        && objects.iter().any(|o| !matches!(o.output, OutputKind::Mesh))
        && (out.wants("glb") || out.wants("usda"))
    {
        warnings.push(
            "point-cloud and splat objects are left out of the .glb / .usda (they have no faces); their frames are PLY files (`<name>_NNNN.ply`, `<name>_NNNN.splats.ply`)".into(),
        );
    }
    if out.wants("glb") && !meshes.is_empty() {
        let p = out.dir.join("animation.glb");
        write_glb(&p, &meshes, fps)?;
        animation_files.push(p);
    }
    if out.wants("usda") && !meshes.is_empty() {
        let p = out.dir.join("animation.usda");
        write_usda(&p, &meshes, fps, units)?;
        animation_files.push(p);
    }
    if out.wants("png") {
        let frames = if out.preview_frames.is_empty() {
            (0..8).map(|i| i * out.frames / 7).collect()
        } else {
            out.preview_frames.clone()
        };
        let camera = Camera::framing_surfaces(&recording.surfaces);
        let floor =
            scene.floor.as_ref().filter(|f| f.axis_index() == 1).map(|f| (f.height / units) as f32);
        let p = out.dir.join("contact_sheet.png");
        write_contact_sheet(&p, &recording.surfaces, &frames, &camera, out.preview_size, floor)?;
        animation_files.push(p);
        if !out.preview_frames.is_empty() {
            let size = 2 * out.preview_size;
            for &f in &out.preview_frames {
                let p = out.dir.join(format!("preview_{f:04}.png"));
                let items: Vec<(&AnimatedSurface, usize)> =
                    recording.surfaces.iter().map(|s| (s, f)).collect();
                render_png(&p, &items, &camera, size, size, floor)?;
                animation_files.push(p);
            }
        }
    }
    step_ms.sort_by(f64::total_cmp);
    Ok(SimulationSummary {
        out_dir: out.dir.clone(),
        frames: out.frames,
        frame_files,
        animation_files,
        bake_ms: objects.iter().map(|o| (o.name.clone(), o.bake_ms)).collect(),
        median_step_ms: step_ms.get(step_ms.len() / 2).copied().unwrap_or(f64::NAN),
        rolled_back,
        contact_queries,
        min_height,
        initial_min_height,
        size: sim.bodies.iter().map(|b| b.space.size).fold(0.0, f64::max),
        max_pin_error,
        initial_energy,
        max_energy,
        energy_supplied: sim.bodies.iter().any(|b| {
            b.effects.iter().any(|e| e.supplies_energy()) || b.contact.is_some() || b.clamps_move()
        }),
        substepped,
        warnings,
    })
}

/// Writes the splats of body `b` at `frame`: centres through φ, covariances F Σ Fᵀ with
/// F = I + Zmat A_s, in file units; every other property as read.
fn write_splats(
    writer: &FrameWriter,
    name: &str,
    frame: usize,
    b: &Body,
    world: &physskin_geom::GaussianSplats,
    jacobians: &[f64],
    units: f64,
) -> Result<(), RuntimeError> {
    let s = &b.space;
    let n4 = s.block();
    let mut centres = Vec::new();
    s.surface_positions(&b.z, &mut centres);
    let mut outs = world.clone();
    let zs = b.z.as_slice();
    for (i, c) in centres.iter().enumerate() {
        let a = &jacobians[i * n4 * 3..(i + 1) * n4 * 3];
        let mut f = Matrix3::<f64>::identity();
        for r in 0..3 {
            for (k, za) in zs[r * n4..(r + 1) * n4].iter().enumerate() {
                for col in 0..3 {
                    f[(r, col)] += za * a[k * 3 + col];
                }
            }
        }
        let cov = f * world.covariance(i) * f.transpose() / (units * units);
        outs.set_center_covariance(i, &(Vector3::from(*c) / units), &cov);
    }
    let path = writer.frame_path(name, frame, "splats.ply");
    outs.write(&path)?;
    Ok(())
}
