//! What a run writes, frame by frame and at the end: the per-frame OBJ / PLY / 3DGS files
//! and `frames.csv` rows ([`FrameWriter`]), and the frames kept in memory for the
//! whole-animation outputs (glb, usda, PNG previews and contact sheet).

use std::path::PathBuf;

use physskin_sim::nalgebra::{Matrix3, Point3, Vector3};
use physskin_sim::{Body, Obstacle, Simulation};

use crate::output::{
    AnimatedSurface, Camera, render_png, write_contact_sheet, write_glb, write_usda,
};
use crate::setup::{OutputKind, PreparedObject};
use crate::{FrameWriter, OutputFormat, OutputScene, RuntimeError, Scene};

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

    /// The glyphs of object `o` with body `b`; `None` for a mesh, which draws itself.
    fn of(o: &PreparedObject, b: &Body) -> Option<Glyphs> {
        match o.output {
            OutputKind::Mesh => None,
            _ => {
                let n = b.space.surface_rest.len();
                let (lo, hi) = o.bounds;
                let size = ((hi - lo).max() / o.units / (n as f64).sqrt().max(1.0) * 0.6) as f32;
                Some(Glyphs::new(n, size))
            }
        }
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

/// An obstacle as recorded: its surface in its own frame and its frames so far.
struct RecordedObstacle {
    obstacle: Obstacle,
    local: Vec<[f64; 3]>,
    surface: AnimatedSurface,
}

/// Writes a run's outputs: each frame's files as it comes, the animation files at the end.
pub(crate) struct Recorder {
    out: OutputScene,
    writer: FrameWriter,
    /// The up axis (lowest point measured along it).
    axis: usize,
    /// Whether frames are kept for glb, usda or png.
    record: bool,
    objects: Vec<PreparedObject>,
    glyphs: Vec<Option<Glyphs>>,
    /// Per object, frames in file units (f32).
    surfaces: Vec<AnimatedSurface>,
    /// Obstacles are recorded too (in the first object's file units), so previews and the
    /// animation files show what the objects touch.
    obstacles: Vec<RecordedObstacle>,
    /// The first object's units, m per file unit.
    units: f64,
    frame_files: usize,
    positions: Vec<[f64; 3]>,
}

impl Recorder {
    /// Opens `scene`'s output folder and `frames.csv` (with one energy column per name in
    /// `effects`) for these objects, bodies and obstacles.
    pub(crate) fn new(
        scene: &Scene,
        axis: usize,
        objects: Vec<PreparedObject>,
        bodies: &[Body],
        obstacles: Vec<Obstacle>,
        effects: &[&str],
    ) -> Result<Recorder, RuntimeError> {
        let out = scene.output.clone();
        let writer = FrameWriter::create(&out.dir, effects)?;
        let record = out.wants(OutputFormat::Glb)
            || out.wants(OutputFormat::Usda)
            || out.wants(OutputFormat::Png);
        let glyphs: Vec<Option<Glyphs>> =
            objects.iter().zip(bodies).map(|(o, b)| Glyphs::of(o, b)).collect();
        let surfaces = objects
            .iter()
            .zip(bodies)
            .zip(&glyphs)
            .map(|((o, b), g)| AnimatedSurface {
                name: o.name.clone(),
                faces: g.as_ref().map_or_else(|| b.space.surface_faces.clone(), Glyphs::faces),
                frames: Vec::new(),
            })
            .collect();
        let units = objects.first().map_or(1.0, |o| o.units);
        let obstacles = obstacles
            .into_iter()
            .map(|o| {
                let (local, faces) = o.local_surface();
                let name = format!("obstacle_{}", o.name);
                let surface = AnimatedSurface { name, faces, frames: Vec::new() };
                RecordedObstacle { obstacle: o, local, surface }
            })
            .collect();
        Ok(Recorder {
            out,
            writer,
            axis,
            record,
            objects,
            glyphs,
            surfaces,
            obstacles,
            units,
            frame_files: 0,
            positions: Vec::new(),
        })
    }

    /// Writes frame `frame` of `sim` (its per-frame files, and its surfaces kept for the
    /// animation files); returns the lowest surface point along the up axis, m.
    pub(crate) fn frame(&mut self, frame: usize, sim: &Simulation) -> Result<f64, RuntimeError> {
        let mut lowest = f64::INFINITY;
        for (i, b) in sim.bodies.iter().enumerate() {
            let units = self.objects[i].units;
            file_positions(b, units, &mut self.positions);
            let axis = self.axis;
            lowest = lowest
                .min(self.positions.iter().map(|p| p[axis] * units).fold(f64::INFINITY, f64::min));
            self.write_frame_files(i, frame, b)?;
            if self.record {
                let frame_vertices = match &self.glyphs[i] {
                    None => self.positions.iter().map(|p| p.map(|c| c as f32)).collect(),
                    Some(g) => g.vertices(&self.positions),
                };
                self.surfaces[i].frames.push(frame_vertices);
            }
        }
        if self.record {
            self.record_obstacles(sim.time);
        }
        Ok(lowest)
    }

    /// The per-frame files of object `i` (body `b`, surface in `self.positions`).
    fn write_frame_files(&mut self, i: usize, frame: usize, b: &Body) -> Result<(), RuntimeError> {
        let (out, o, positions) = (&self.out, &self.objects[i], &self.positions);
        let faces = &b.space.surface_faces;
        let (obj, ply) = (out.wants(OutputFormat::Obj), out.wants(OutputFormat::Ply));
        if obj && matches!(o.output, OutputKind::Mesh) {
            self.writer.write_obj(&o.name, frame, positions, faces)?;
            self.frame_files += 1;
        }
        // A point cloud has no faces for OBJ: any per-frame format asked for gives PLY.
        let points_ply = matches!(o.output, OutputKind::Points) && (obj || ply);
        if points_ply || (ply && matches!(o.output, OutputKind::Mesh)) {
            self.writer.write_ply(&o.name, frame, positions, faces)?;
            self.frame_files += 1;
        }
        if let OutputKind::Splats { world, jacobians } = &o.output
            && (out.wants(OutputFormat::Splats) || ply || obj)
        {
            write_splats(&self.writer, &o.name, frame, b, world, jacobians, o.units)?;
            self.frame_files += 1;
        }
        Ok(())
    }

    /// Keeps every obstacle's surface at `time`.
    fn record_obstacles(&mut self, time: f64) {
        let units = self.units;
        for o in &mut self.obstacles {
            let pose = o.obstacle.pose(time);
            o.surface.frames.push(
                o.local
                    .iter()
                    .map(|p| {
                        let w = pose * Point3::from(*p);
                        [(w.x / units) as f32, (w.y / units) as f32, (w.z / units) as f32]
                    })
                    .collect(),
            );
        }
    }

    /// Appends one row to `frames.csv`.
    pub(crate) fn row(&mut self, row: &str) -> Result<(), RuntimeError> {
        self.writer.write_row(row)
    }

    /// Writes the animation files (`fps` frames per second); returns the per-frame file
    /// count, the animation files written and the objects. Notes for the user go to
    /// `warnings`.
    pub(crate) fn finish(
        mut self,
        scene: &Scene,
        fps: f64,
        warnings: &mut Vec<String>,
    ) -> Result<(usize, Vec<PathBuf>, Vec<PreparedObject>), RuntimeError> {
        let obstacles: Vec<AnimatedSurface> = std::mem::take(&mut self.obstacles)
            .into_iter()
            .map(|o| o.surface)
            .filter(|s| !s.faces.is_empty())
            .collect();
        let meshes: Vec<AnimatedSurface> = self
            .surfaces
            .iter()
            .zip(&self.objects)
            .filter(|(_, o)| matches!(o.output, OutputKind::Mesh))
            .map(|(s, _)| s.clone())
            .chain(obstacles.iter().cloned())
            .collect();
        self.surfaces.extend(obstacles);
        let (glb, usda) = (self.out.wants(OutputFormat::Glb), self.out.wants(OutputFormat::Usda));
        if self.record
            && self.objects.iter().any(|o| !matches!(o.output, OutputKind::Mesh))
            && (glb || usda)
        {
            warnings.push(
                "point-cloud and splat objects are left out of the .glb / .usda (they have no faces); their frames are PLY files (`<name>_NNNN.ply`, `<name>_NNNN.splats.ply`)".into(),
            );
        }
        let mut files = Vec::new();
        if glb && !meshes.is_empty() {
            let p = self.out.dir.join("animation.glb");
            write_glb(&p, &meshes, fps)?;
            files.push(p);
        }
        if usda && !meshes.is_empty() {
            let p = self.out.dir.join("animation.usda");
            write_usda(&p, &meshes, fps, self.units)?;
            files.push(p);
        }
        if self.out.wants(OutputFormat::Png) {
            self.previews(scene, &mut files)?;
        }
        Ok((self.frame_files, files, self.objects))
    }

    /// The contact sheet and the preview frames asked for, added to `files`.
    fn previews(&self, scene: &Scene, files: &mut Vec<PathBuf>) -> Result<(), RuntimeError> {
        let (out, units) = (&self.out, self.units);
        let frames = if out.preview_frames.is_empty() {
            (0..8).map(|i| i * out.frames / 7).collect()
        } else {
            out.preview_frames.clone()
        };
        let camera = Camera::framing_surfaces(&self.surfaces);
        let floor =
            scene.floor.as_ref().filter(|f| f.axis_index() == 1).map(|f| (f.height / units) as f32);
        let p = out.dir.join("contact_sheet.png");
        write_contact_sheet(&p, &self.surfaces, &frames, &camera, out.preview_size, floor)?;
        files.push(p);
        if !out.preview_frames.is_empty() {
            let size = 2 * out.preview_size;
            for &f in &out.preview_frames {
                let p = out.dir.join(format!("preview_{f:04}.png"));
                let items: Vec<(&AnimatedSurface, usize)> =
                    self.surfaces.iter().map(|s| (s, f)).collect();
                render_png(&p, &items, &camera, size, size, floor)?;
                files.push(p);
            }
        }
        Ok(())
    }
}

/// Surface positions of a body in file units.
fn file_positions(b: &Body, units: f64, buf: &mut Vec<[f64; 3]>) {
    b.space.surface_positions(&b.z, buf);
    for p in buf.iter_mut() {
        *p = p.map(|c| c / units);
    }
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
