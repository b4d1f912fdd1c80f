//! Runs a scene: load models, bake objects, build only the listed effects, step, write.

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::Instant;

use burn::prelude::*;
use physskin_geom::{TriMesh, Vec3, read_mesh_with_report};
use physskin_sim::{
    Body, Effect, Floor, Gravity, Material, Simulation, SolverParams, StepStatus, Subspace,
};

use crate::{Anchor, FrameWriter, LoadedModel, ObjectSource, RuntimeError, Scene, bake};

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
    /// Lowest surface point along the floor axis, m.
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
    /// OBJ files written.
    pub obj_files: usize,
    /// Bake time per object, ms.
    pub bake_ms: Vec<(String, f64)>,
    /// Median step time, ms.
    pub median_step_ms: f64,
    /// Steps that were rolled back.
    pub rolled_back: usize,
    /// Lowest surface point over all frames and objects along the floor axis, m.
    pub min_height: f64,
    /// Lowest surface point at frame 0, m.
    pub initial_min_height: f64,
    /// Largest object size, m.
    pub size: f64,
    /// Repairs made to the inputs (e.g. degenerate faces dropped), for the user to see.
    pub warnings: Vec<String>,
}

/// Runs `scene` with inference on `device`. `progress` sees every object-frame.
pub fn simulate(
    scene: &Scene,
    device: &Device,
    progress: &mut dyn FnMut(&FrameLog),
) -> Result<SimulationSummary, RuntimeError> {
    let axis = scene.floor.as_ref().map_or(1, |f| f.axis_index());
    let mut models: HashMap<PathBuf, LoadedModel> = HashMap::new();
    let mut bodies = Vec::new();
    let mut surfaces = Vec::new();
    let mut bake_ms = Vec::new();
    let mut warnings = Vec::new();
    for o in &scene.objects {
        if !models.contains_key(&o.model) {
            models.insert(o.model.clone(), LoadedModel::load(&o.model, device)?);
        }
        let model = &models[&o.model];
        let (mesh, source) = match &o.source {
            ObjectSource::Mesh(p) => {
                let (mesh, report) = read_mesh_with_report(p)?;
                if report.degenerate_faces_dropped > 0 {
                    warnings.push(format!(
                        "{}: dropped {} degenerate (zero-area) faces",
                        p.display(),
                        report.degenerate_faces_dropped
                    ));
                }
                (mesh, p.clone())
            }
            ObjectSource::Procedural(s) => {
                (s.mesh(), PathBuf::from(format!("procedural {}", s.kind.name())))
            }
        };
        let scaled = mesh.map_vertices(|v| v * o.units);
        let mut offset = Vec3::from(o.position);
        if o.anchor == Anchor::BottomCenter {
            let (lo, hi) = scaled.bounds();
            let mut bottom = 0.5 * (lo + hi);
            bottom[axis] = lo[axis];
            offset -= bottom;
        }
        let world: TriMesh = scaled.map_vertices(|v| v + offset);
        let baked = bake(model, &world, &o.name, &source, &scene.bake)?;
        bake_ms.push((o.name.clone(), baked.total_ms));
        let material = Material {
            youngs_modulus: o.youngs_modulus,
            poisson_ratio: o.poisson_ratio,
            density: o.density,
        };
        let space = Subspace::new(&baked.object, material.density);
        let mut body = Body::new(o.name.clone(), space, material.stable_neohookean());
        body.set_linear_velocity(o.velocity);
        surfaces.push((baked.object.surface.faces.clone(), o.units));
        bodies.push(body);
    }
    let mut effects: Vec<Box<dyn Effect>> = Vec::new();
    if let Some(g) = &scene.gravity {
        effects.push(Box::new(Gravity { acceleration: g.acceleration }));
    }
    if let Some(f) = &scene.floor {
        effects.push(Box::new(Floor {
            height: f.height,
            axis: f.axis_index(),
            stiffness: f.stiffness,
        }));
    }
    let names: Vec<&str> = effects.iter().map(|e| e.name()).collect();
    let mut writer = FrameWriter::create(&scene.output.dir, &names)?;
    let s = &scene.solver;
    let params = SolverParams {
        dt: s.dt,
        max_newton_iterations: s.newton_iterations,
        tolerance: s.tolerance,
        regularization: s.regularization,
        max_speed: s.max_speed,
        ..SolverParams::default()
    };
    let mut sim = Simulation { bodies, effects, params };
    let mut positions = Vec::new();
    let mut obj_files = 0;
    let (mut min_height, mut initial_min_height) = (f64::INFINITY, f64::INFINITY);
    for (b, (faces, units)) in sim.bodies.iter().zip(&surfaces) {
        b.space.surface_positions(&b.z, &mut positions);
        writer.write_surface(&b.name, 0, &positions, faces, *units)?;
        obj_files += 1;
        initial_min_height =
            initial_min_height.min(positions.iter().map(|p| p[axis]).fold(f64::INFINITY, f64::min));
    }
    min_height = min_height.min(initial_min_height);
    let mut step_ms = Vec::with_capacity(scene.output.frames);
    let mut rolled_back = 0;
    for frame in 1..=scene.output.frames {
        let t0 = Instant::now();
        let report = sim.step();
        for ((b, r), (faces, units)) in sim.bodies.iter().zip(&report.bodies).zip(&surfaces) {
            b.space.surface_positions(&b.z, &mut positions);
            let low = positions.iter().map(|p| p[axis]).fold(f64::INFINITY, f64::min);
            min_height = min_height.min(low);
            writer.write_surface(&b.name, frame, &positions, faces, *units)?;
            obj_files += 1;
            if matches!(r.status, StepStatus::RolledBack(_)) {
                rolled_back += 1;
            }
            let status = match &r.status {
                StepStatus::Converged => "converged".to_string(),
                StepStatus::MaxIterations => "max_iterations".to_string(),
                StepStatus::RolledBack(why) => format!("rolled_back: {}", why.replace(',', ";")),
            };
            let effects: String = r.effects.iter().map(|(_, e)| format!(",{e:.6e}")).collect();
            writer.write_row(&format!(
                "{frame},{:.6},{},{status},{},{:.3e},{:.6e},{:.6e}{effects},{:.6e},{low:.6},{:.3},{:.3},{:.3},{:.3}",
                frame as f64 * s.dt,
                b.name,
                r.iterations,
                r.residual,
                r.kinetic,
                r.elastic,
                r.total_energy(),
                report.total_ms,
                r.assemble_ms,
                r.solve_ms,
                r.line_search_ms
            ))?;
            progress(&FrameLog {
                frame,
                frames: scene.output.frames,
                object: b.name.clone(),
                iterations: r.iterations,
                status: r.status.clone(),
                min_height: low,
                step_ms: report.total_ms,
            });
        }
        step_ms.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    step_ms.sort_by(f64::total_cmp);
    Ok(SimulationSummary {
        out_dir: scene.output.dir.clone(),
        frames: scene.output.frames,
        obj_files,
        bake_ms,
        median_step_ms: step_ms.get(step_ms.len() / 2).copied().unwrap_or(f64::NAN),
        rolled_back,
        min_height,
        initial_min_height,
        size: sim.bodies.iter().map(|b| b.space.size).fold(0.0, f64::max),
        warnings,
    })
}
