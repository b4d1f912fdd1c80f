//! Runs a scene: [`Simulator::new`] builds the bodies with only the listed effects and opens
//! the outputs; [`Simulator::run`] steps, writes every asked-for output in the input's units
//! (through the recorder) and summarises. [`simulate`] does both.

use std::path::PathBuf;
use std::time::Instant;

use burn::prelude::*;
use physskin_sim::{Body, Pin, Simulation, StepReport, StepStatus};

use crate::recorder::Recorder;
use crate::setup::{build, up_axis};
use crate::{RuntimeError, Scene};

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

/// Runs `scene` with inference on `device`. `progress` sees every object-frame.
pub fn simulate(
    scene: &Scene,
    device: &Device,
    progress: &mut dyn FnMut(&FrameLog),
) -> Result<SimulationSummary, RuntimeError> {
    Simulator::new(scene, device)?.run(progress)
}

/// A scene set up to run: its bodies baked, with their effects, and its outputs open.
pub struct Simulator<'s> {
    scene: &'s Scene,
    /// The up axis.
    axis: usize,
    sim: Simulation,
    recorder: Recorder,
    /// Spring pins per body, for the pin error.
    pins: Vec<(usize, Pin)>,
    /// The `frames.csv` energy columns: the union of the bodies' effect names.
    effects: Vec<&'static str>,
    warnings: Vec<String>,
}

/// What the frame loop measures besides the outputs.
struct RunStats {
    step_ms: Vec<f64>,
    rolled_back: usize,
    contact_queries: usize,
    substepped: usize,
    initial_energy: f64,
    max_energy: f64,
    min_height: f64,
    initial_min_height: f64,
    max_pin_error: f64,
}

impl<'s> Simulator<'s> {
    /// Bakes every object of `scene` with inference on `device`, attaches the listed
    /// effects and opens the output folder (`frames.csv` is created here).
    pub fn new(scene: &'s Scene, device: &Device) -> Result<Simulator<'s>, RuntimeError> {
        let axis = up_axis(scene);
        let setup = build(scene, device)?;
        // Effect columns: the union of the bodies' effect names, in first-seen order.
        let mut effects: Vec<&'static str> = Vec::new();
        for b in &setup.bodies {
            let contact = b.contact.as_ref().map(|_| "contact");
            for n in b.effects.iter().map(|e| e.name()).chain(contact) {
                if !effects.contains(&n) {
                    effects.push(n);
                }
            }
        }
        let recorder =
            Recorder::new(scene, axis, setup.objects, &setup.bodies, setup.obstacles, &effects)?;
        let sim = Simulation::new(setup.bodies, scene.solver);
        let (pins, warnings) = (setup.pins, setup.warnings);
        Ok(Simulator { scene, axis, sim, recorder, pins, effects, warnings })
    }

    /// Steps every frame, writing each as it comes and the animation files at the end.
    /// `progress` sees every object-frame.
    pub fn run(
        mut self,
        progress: &mut dyn FnMut(&FrameLog),
    ) -> Result<SimulationSummary, RuntimeError> {
        let frames = self.scene.output.frames;
        let mut stats = RunStats {
            step_ms: Vec::with_capacity(frames),
            rolled_back: 0,
            contact_queries: 0,
            substepped: 0,
            initial_energy: f64::NAN,
            max_energy: f64::NEG_INFINITY,
            min_height: f64::INFINITY,
            initial_min_height: f64::INFINITY,
            max_pin_error: 0.0,
        };
        stats.initial_min_height = stats.initial_min_height.min(self.recorder.frame(0, &self.sim)?);
        stats.min_height = stats.min_height.min(stats.initial_min_height);
        for frame in 1..=frames {
            let t0 = Instant::now();
            let report = self.sim.step();
            stats.step_ms.push(t0.elapsed().as_secs_f64() * 1e3);
            self.measure(frame, &report, &mut stats);
            let low = self.recorder.frame(frame, &self.sim)?;
            stats.min_height = stats.min_height.min(low);
            self.log(frame, &report, &mut stats, progress)?;
        }
        self.summary(stats)
    }

    /// Energies, substeps and the pin error after step `frame`.
    fn measure(&self, frame: usize, report: &StepReport, stats: &mut RunStats) {
        let sim = &self.sim;
        if frame == 1 {
            stats.initial_energy = report.bodies.iter().map(|r| r.energy_start).sum();
        }
        stats.max_energy =
            stats.max_energy.max(report.bodies.iter().map(|r| r.total_energy()).sum());
        stats.substepped += report.bodies.iter().filter(|r| r.substeps > 1).count();
        for (i, pin) in &self.pins {
            let b = &sim.bodies[*i];
            stats.max_pin_error = stats.max_pin_error.max(pin.max_error(&b.space, &b.z, sim.time));
        }
        for b in &sim.bodies {
            for c in b.clamps() {
                stats.max_pin_error =
                    stats.max_pin_error.max(c.max_error(&b.space, &b.z, sim.time));
            }
        }
    }

    /// One `frames.csv` row and one progress call per body after step `frame`.
    fn log(
        &mut self,
        frame: usize,
        report: &StepReport,
        stats: &mut RunStats,
        progress: &mut dyn FnMut(&FrameLog),
    ) -> Result<(), RuntimeError> {
        for (b, r) in self.sim.bodies.iter().zip(&report.bodies) {
            let low = b.surface_min(self.axis);
            if matches!(r.status, StepStatus::RolledBack(_)) {
                stats.rolled_back += 1;
            }
            stats.contact_queries += r.contact_queries;
            let row = csv_row(frame, self.sim.time, b, r, report, &self.effects, low);
            self.recorder.row(&row)?;
            progress(&FrameLog {
                frame,
                frames: self.scene.output.frames,
                object: b.name.clone(),
                iterations: r.iterations,
                status: r.status.clone(),
                min_height: low,
                step_ms: report.total_ms,
            });
        }
        Ok(())
    }

    /// Writes the animation files and sums the run up.
    fn summary(mut self, mut stats: RunStats) -> Result<SimulationSummary, RuntimeError> {
        let fps = 1.0 / self.scene.solver.dt;
        let (frame_files, animation_files, objects) =
            self.recorder.finish(self.scene, fps, &mut self.warnings)?;
        let step_ms = &mut stats.step_ms;
        step_ms.sort_by(f64::total_cmp);
        let bodies = &self.sim.bodies;
        Ok(SimulationSummary {
            out_dir: self.scene.output.dir.clone(),
            frames: self.scene.output.frames,
            frame_files,
            animation_files,
            bake_ms: objects.iter().map(|o| (o.name.clone(), o.bake_ms)).collect(),
            median_step_ms: step_ms.get(step_ms.len() / 2).copied().unwrap_or(f64::NAN),
            rolled_back: stats.rolled_back,
            contact_queries: stats.contact_queries,
            min_height: stats.min_height,
            initial_min_height: stats.initial_min_height,
            size: bodies.iter().map(|b| b.space.size).fold(0.0, f64::max),
            max_pin_error: stats.max_pin_error,
            initial_energy: stats.initial_energy,
            max_energy: stats.max_energy,
            energy_supplied: bodies.iter().any(|b| {
                b.effects.iter().any(|e| e.supplies_energy())
                    || b.contact.is_some()
                    || b.clamps_move()
            }),
            substepped: stats.substepped,
            warnings: self.warnings,
        })
    }
}

/// The `frames.csv` row of body `b` (report `r`) at `frame`, with its energy per effect
/// column in `effects`.
fn csv_row(
    frame: usize,
    time: f64,
    b: &Body,
    r: &physskin_sim::BodyReport,
    report: &StepReport,
    effects: &[&str],
    low: f64,
) -> String {
    let status = match &r.status {
        StepStatus::Converged => "converged".to_string(),
        StepStatus::MaxIterations => "max_iterations".to_string(),
        StepStatus::RolledBack(why) => format!("rolled_back: {}", why.replace(',', ";")),
    };
    let effects: String = effects
        .iter()
        .map(|n| {
            let e: f64 = r.effects.iter().filter(|e| e.name == *n).map(|e| e.energy).sum();
            format!(",{e:.6e}")
        })
        .collect();
    format!(
        "{frame},{time:.6},{},{status},{},{:.3e},{:.6e},{:.6e}{effects},{:.6e},{},{},{low:.6},{:.3},{:.3},{:.3},{:.3}",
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
    )
}
