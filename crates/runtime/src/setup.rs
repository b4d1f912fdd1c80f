//! From a resolved scene to simulator bodies: read and place each object, bake it, build
//! its final basis ([`basis`]: the polynomial columns beside the learned ones, then the
//! scene's clamps built in, so a clamped region follows its pin's motion exactly and the
//! rest of the body bends freely), give it its materials and initial velocity, and attach
//! exactly the effects the scene lists (spring pins among them).

use std::collections::HashMap;
use std::path::PathBuf;

use physskin_geom::{
    BakedObject, GaussianSplats, Shape, TriMesh, Vec3, read_mesh_with_report, read_shape,
};
use physskin_sim::nalgebra::{Matrix3, Rotation3, Vector3};
use physskin_sim::{
    Body, Clamp, ClampSpec, Material, Motion, Obstacle, Pin, Subspace, clamp_basis,
    rigid_column_only, with_polynomial_columns, with_spectral_columns,
};

use crate::effects::{attach_effects, build_obstacles};
use crate::{
    Anchor, BakeSettings, BakeShape, Baked, LoadedModel, ObjectScene, ObjectSource, RuntimeError,
    Scene, bake,
};

/// What an object's output looks like, besides its surface vertices.
#[derive(Debug, Clone)]
pub enum OutputKind {
    /// A triangle mesh (faces in the bake's surface binding).
    Mesh,
    /// A point cloud (no faces).
    Points,
    /// Gaussian splats: the source scene in world units (centres, covariances) and the
    /// per-splat A_s from the bake.
    Splats {
        /// The splats placed in the world (m); other properties as read.
        world: Box<GaussianSplats>,
        /// A_s per splat (4K × 3) in the final basis.
        jacobians: Vec<f64>,
    },
}

/// One object ready to simulate.
#[derive(Debug)]
pub struct PreparedObject {
    /// Scene name.
    pub name: String,
    /// Metres per file unit.
    pub units: f64,
    /// Output kind.
    pub output: OutputKind,
    /// Bake time, ms.
    pub bake_ms: f64,
    /// World bounds at t = 0 (min, max), m.
    pub bounds: (Vec3, Vec3),
}

/// Bodies and what the output needs about each.
#[derive(Debug)]
pub struct Setup {
    /// Bodies with their effects, in scene order.
    pub bodies: Vec<Body>,
    /// Per-object output data, same order.
    pub objects: Vec<PreparedObject>,
    /// Repairs and notes for the user.
    pub warnings: Vec<String>,
    /// The spring pins, per body index, for checks after the run (clamps live in their
    /// bodies: [`Body::clamps`]).
    pub pins: Vec<(usize, Pin)>,
    /// Every `[[effects.pins]]` entry in scene order: its body, motion and pivot (m), for
    /// references that replay the scene (the accuracy study's FEM).
    pub pin_motions: Vec<(usize, Motion, Vector3<f64>)>,
    /// The scene's obstacles (for outputs: they are drawn and animated too).
    pub obstacles: Vec<Obstacle>,
}

fn scene_err(scene: &Scene, message: String) -> RuntimeError {
    RuntimeError::Scene { path: scene.path.clone(), message }
}

/// The up axis: the floor's, else y.
pub fn up_axis(scene: &Scene) -> usize {
    scene.floor.as_ref().map_or(1, |f| f.axis_index())
}

enum Source {
    Mesh(TriMesh),
    Points(Vec<Vec3>, Option<Vec<Vec3>>),
    Splats(GaussianSplats),
}

impl Source {
    fn points(&self) -> Vec<Vec3> {
        match self {
            Source::Mesh(m) => m.vertices.clone(),
            Source::Points(p, _) => p.clone(),
            Source::Splats(s) => (0..s.len()).map(|i| s.center(i)).collect(),
        }
    }
}

fn read_source(
    o: &ObjectScene,
    warnings: &mut Vec<String>,
) -> Result<(Source, PathBuf), RuntimeError> {
    Ok(match &o.source {
        ObjectSource::Procedural(s) => {
            (Source::Mesh(s.mesh()), PathBuf::from(format!("procedural {}", s.kind.name())))
        }
        ObjectSource::File(p) => {
            let shape = read_shape(p)?;
            let src = match shape {
                Shape::Mesh(_) => {
                    let (mesh, report) = read_mesh_with_report(p)?;
                    if report.degenerate_faces_dropped > 0 {
                        warnings.push(format!(
                            "{}: dropped {} degenerate (zero-area) faces",
                            p.display(),
                            report.degenerate_faces_dropped
                        ));
                    }
                    Source::Mesh(mesh)
                }
                Shape::Points(c) => {
                    c.validate(p)?;
                    Source::Points(c.points, c.normals)
                }
                Shape::Splats(s) => {
                    s.validate(p)?;
                    Source::Splats(s)
                }
            };
            (src, p.clone())
        }
    })
}

/// The similarity placing an object: x_world = R (units · x − pivot) + pivot + offset.
struct Similarity {
    units: f64,
    rotation: Rotation3<f64>,
    pivot: Vec3,
    offset: Vec3,
}

impl Similarity {
    fn of(o: &ObjectScene, points: &[Vec3], axis: usize) -> Similarity {
        let p = &o.placement;
        let rotation = Rotation3::new(Vector3::from(p.rotation_vector()));
        let scaled: Vec<Vec3> = points.iter().map(|x| x * p.units).collect();
        let (lo, hi) = bounds(&scaled);
        let pivot = match o.anchor {
            Anchor::Origin => Vec3::zeros(),
            Anchor::BottomCenter => 0.5 * (lo + hi),
        };
        let mut s = Similarity { units: p.units, rotation, pivot, offset: Vec3::from(p.position) };
        if o.anchor == Anchor::BottomCenter {
            let placed: Vec<Vec3> = points.iter().map(|x| s.apply(x)).collect();
            let (lo, hi) = bounds(&placed);
            let mut bottom = 0.5 * (lo + hi);
            bottom[axis] = lo[axis];
            s.offset += Vec3::from(p.position) - bottom;
        }
        s
    }

    fn apply(&self, x: &Vec3) -> Vec3 {
        self.rotation * (x * self.units - self.pivot) + self.pivot + self.offset
    }
}

fn bounds(points: &[Vec3]) -> (Vec3, Vec3) {
    points
        .iter()
        .fold((Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY)), |(l, h), p| {
            (l.inf(p), h.sup(p))
        })
}

/// Builds every body of `scene`, loading each model once.
pub fn build(scene: &Scene, device: &burn::prelude::Device) -> Result<Setup, RuntimeError> {
    let axis = up_axis(scene);
    let mut models: HashMap<PathBuf, LoadedModel> = HashMap::new();
    let mut bodies = Vec::new();
    let mut objects = Vec::new();
    let mut warnings = Vec::new();
    for (i, o) in scene.objects.iter().enumerate() {
        if !models.contains_key(&o.model) {
            models.insert(o.model.clone(), LoadedModel::load(&o.model, device)?);
        }
        let model = &models[&o.model];
        if let Some(k) = o.handles {
            crate::bake::check_handles(model, k).map_err(|why| {
                let given = if o.handles_given { " (given by --handles)" } else { "" };
                RuntimeError::Scene {
                    path: scene.path.clone(),
                    message: format!(
                        "objects[{i}] ({}).handles = {k}{given} with model {}: {why}",
                        o.name,
                        o.model.display()
                    ),
                }
            })?;
        }
        let (source, path) = read_source(o, &mut warnings)?;
        let placement = Similarity::of(o, &source.points(), axis);
        let settings = BakeSettings { handles: o.handles, ..scene.bake };
        let (baked, output) = bake_source(model, &source, &placement, o, &path, &settings)?;
        let (body, prepared) = prepare_body(scene, o, objects.len(), baked, output)?;
        objects.push(prepared);
        bodies.push(body);
    }
    let obstacles = build_obstacles(scene)?;
    let pins = attach_effects(scene, &mut bodies, &objects, &obstacles)?;
    let pin_motions = pin_motions(scene, &bodies, &pins);
    Ok(Setup { bodies, objects, warnings, pins, pin_motions, obstacles })
}

/// Places `source` in the world with `placement` and bakes it.
fn bake_source(
    model: &LoadedModel,
    source: &Source,
    placement: &Similarity,
    o: &ObjectScene,
    path: &std::path::Path,
    settings: &BakeSettings,
) -> Result<(Baked, OutputKind), RuntimeError> {
    Ok(match source {
        Source::Mesh(mesh) => {
            let world = mesh.map_vertices(|v| placement.apply(v));
            (bake(model, BakeShape::Mesh(&world), &o.name, path, settings)?, OutputKind::Mesh)
        }
        Source::Points(points, normals) => {
            let world: Vec<Vec3> = points.iter().map(|p| placement.apply(p)).collect();
            let wn: Option<Vec<Vec3>> =
                normals.as_ref().map(|n| n.iter().map(|v| placement.rotation * v).collect());
            let b = bake(model, BakeShape::Cloud(&world, wn.as_deref()), &o.name, path, settings)?;
            (b, OutputKind::Points)
        }
        Source::Splats(splats) => {
            let mut world = splats.clone();
            let r: Matrix3<f64> = placement.rotation.into_inner();
            let u2 = placement.units * placement.units;
            for i in 0..splats.len() {
                let cov = r * splats.covariance(i) * r.transpose() * u2;
                world.set_center_covariance(i, &placement.apply(&splats.center(i)), &cov);
            }
            let b = bake(model, BakeShape::Splats(&world), &o.name, path, settings)?;
            (b, OutputKind::Splats { world: Box::new(world), jacobians: Vec::new() })
        }
    })
}

/// Object `index`'s body from its bake: the final basis with its clamps, its materials
/// (by region) and its initial velocity; and what the output needs about it.
fn prepare_body(
    scene: &Scene,
    o: &ObjectScene,
    index: usize,
    baked: Baked,
    mut output: OutputKind,
) -> Result<(Body, PreparedObject), RuntimeError> {
    let rest: Vec<Vec3> = baked.object.surface.rest.iter().map(|p| Vec3::from(*p)).collect();
    let world_bounds = bounds(&rest);
    let specs = clamp_specs(scene, index, world_bounds);
    let (object, clamps) = basis(&baked.object, &scene.bake, &specs)
        .map_err(|e| scene_err(scene, format!("objects[{index}] {:?}: {e}", o.name)))?;
    if let OutputKind::Splats { jacobians, .. } = &mut output {
        *jacobians = object.surface.jacobians(object.columns);
    }
    let base = o.material();
    let point_materials =
        point_materials(o, &base, &object, baked.object.cubature.len(), world_bounds);
    let densities: Vec<f64> = point_materials.iter().map(|m| m.density).collect();
    let space = Subspace::with_densities(&object, &densities);
    let mut body = Body::new(o.name.clone(), space, base.stable_neohookean()).with_clamps(clamps);
    if !o.regions.is_empty() {
        body.point_materials =
            Some(point_materials.iter().map(|m| m.stable_neohookean()).collect());
    }
    let com = body.space.first_moment() / body.space.total_mass;
    body.set_velocity(o.placement.velocity, o.placement.angular_velocity, [com.x, com.y, com.z]);
    let prepared = PreparedObject {
        name: o.name.clone(),
        units: o.placement.units,
        output,
        bake_ms: baked.total_ms,
        bounds: world_bounds,
    };
    Ok((body, prepared))
}

/// The material at each of the `n` cubature points of `object`: `base`, or the last
/// region of `o` that holds the point.
fn point_materials(
    o: &ObjectScene,
    base: &Material,
    object: &BakedObject,
    n: usize,
    world_bounds: (Vec3, Vec3),
) -> Vec<Material> {
    let mut point_materials: Vec<Material> = vec![*base; n];
    for reg in &o.regions {
        let b = match (&reg.box_, &reg.box_fraction) {
            (Some(b), _) => b.clone(),
            (None, Some(f)) => f.of_bounds(world_bounds),
            (None, None) => continue,
        };
        let m = reg.material(base);
        for (pm, c) in point_materials.iter_mut().zip(&object.cubature) {
            if b.contains(&c.rest) {
                *pm = m;
            }
        }
    }
    point_materials
}

/// The clamps (pins of kind "clamp") of object `index`, named by their scene keys.
fn clamp_specs(scene: &Scene, index: usize, bounds: (Vec3, Vec3)) -> Vec<ClampSpec> {
    scene
        .pins
        .iter()
        .enumerate()
        .filter(|(_, p)| !p.is_spring() && p.body(scene) == index)
        .filter_map(|(k, p)| p.clamp_spec(k, bounds))
        .collect()
}

/// The object's final basis: the bake's columns (or only its rigid one), the polynomial
/// and spectral columns beside them, then the clamps built in (`physskin_sim::clamp_basis`).
pub fn basis(
    object: &BakedObject,
    settings: &BakeSettings,
    clamps: &[ClampSpec],
) -> Result<(BakedObject, Vec<Clamp>), String> {
    let start = if settings.learned_columns { object.clone() } else { rigid_column_only(object) };
    let hybrid = with_polynomial_columns(&start, settings.polynomial_degree);
    let hybrid = with_spectral_columns(&hybrid, settings.spectral_columns);
    let (out, clamps) = clamp_basis(&hybrid, clamps, &settings.clamp_ramp)?;
    out.check()?;
    Ok((out, clamps))
}

/// Each scene pin's body, motion and pivot, in scene order.
fn pin_motions(
    scene: &Scene,
    bodies: &[Body],
    springs: &[(usize, Pin)],
) -> Vec<(usize, Motion, Vector3<f64>)> {
    let mut spring = springs.iter();
    scene
        .pins
        .iter()
        .enumerate()
        .filter_map(|(k, p)| {
            let i = p.body(scene);
            if p.is_spring() {
                let (_, pin) = spring.next()?;
                return Some((i, pin.motion().clone(), pin.pivot()));
            }
            let key = format!("effects.pins[{k}]");
            let c = bodies[i].clamps().iter().find(|c| c.name.split(" + ").any(|n| n == key))?;
            Some((i, c.motion().clone(), c.pivot()))
        })
        .collect()
}
