//! From a resolved scene to simulator bodies: read and place each object, bake it, build
//! its final basis ([`basis`]: the polynomial columns beside the learned ones, then the
//! scene's clamps built in, so a clamped region follows its pin's motion exactly and the
//! rest of the body bends freely), give it its materials and initial velocity, and attach
//! exactly the effects the scene lists (spring pins among them).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use physskin_geom::{
    BakedObject, GaussianSplats, Shape, TriMesh, Vec3, read_mesh_with_report, read_shape,
};
use physskin_sim::nalgebra::{Matrix3, Rotation3, Vector3};
use physskin_sim::{
    Body, Clamp, ClampSpec, ContactLaw, Effect, Floor, Force, ForceKind, Gravity, Keyframe,
    Material, Motion, Obstacle, ObstacleShape, Obstacles, Pin, PinRegion, RayleighDamping,
    Subspace, clamp_basis, rigid_column_only, with_polynomial_columns,
};

use crate::{
    Anchor, BakeSettings, BakeShape, LoadedModel, ObjectScene, ObjectSource, PinScene,
    RuntimeError, Scene, bake, euler_degrees_to_rotation_vector,
};
use crate::{BoxRegion, KeyframeScene};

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
struct Placement {
    units: f64,
    rotation: Rotation3<f64>,
    pivot: Vec3,
    offset: Vec3,
}

impl Placement {
    fn of(o: &ObjectScene, points: &[Vec3], axis: usize) -> Placement {
        let rv = euler_degrees_to_rotation_vector(o.rotation);
        let rotation = Rotation3::new(Vector3::from(rv));
        let scaled: Vec<Vec3> = points.iter().map(|p| p * o.units).collect();
        let (lo, hi) = bounds(&scaled);
        let pivot = match o.anchor {
            Anchor::Origin => Vec3::zeros(),
            Anchor::BottomCenter => 0.5 * (lo + hi),
        };
        let mut p = Placement { units: o.units, rotation, pivot, offset: Vec3::from(o.position) };
        if o.anchor == Anchor::BottomCenter {
            let placed: Vec<Vec3> = points.iter().map(|x| p.apply(x)).collect();
            let (lo, hi) = bounds(&placed);
            let mut bottom = 0.5 * (lo + hi);
            bottom[axis] = lo[axis];
            p.offset += Vec3::from(o.position) - bottom;
        }
        p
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

fn keyframes(k: &[KeyframeScene]) -> Vec<Keyframe> {
    k.iter()
        .map(|k| Keyframe {
            time: k.time,
            translation: k.translation,
            rotation: euler_degrees_to_rotation_vector(k.rotation),
        })
        .collect()
}

fn motion(velocity: [f64; 3], angular: [f64; 3], keys: &[KeyframeScene]) -> Motion {
    if !keys.is_empty() {
        Motion::Keyframes(keyframes(keys))
    } else if velocity.iter().chain(&angular).any(|v| *v != 0.0) {
        Motion::Velocity { linear: velocity, angular }
    } else {
        Motion::Static
    }
}

fn in_box(b: &BoxRegion, x: &[f64; 3]) -> bool {
    (0..3).all(|d| x[d] >= b.min[d] && x[d] <= b.max[d])
}

fn fraction_box(b: &BoxRegion, (lo, hi): (Vec3, Vec3)) -> BoxRegion {
    BoxRegion {
        min: std::array::from_fn(|d| lo[d] + b.min[d] * (hi[d] - lo[d])),
        max: std::array::from_fn(|d| lo[d] + b.max[d] * (hi[d] - lo[d])),
    }
}

/// Builds every body of `scene`, loading each model once.
pub fn build(scene: &Scene, device: &burn::prelude::Device) -> Result<Setup, RuntimeError> {
    let axis = up_axis(scene);
    let mut models: HashMap<PathBuf, LoadedModel> = HashMap::new();
    let mut bodies = Vec::new();
    let mut objects = Vec::new();
    let mut warnings = Vec::new();
    for o in &scene.objects {
        if !models.contains_key(&o.model) {
            models.insert(o.model.clone(), LoadedModel::load(&o.model, device)?);
        }
        let model = &models[&o.model];
        let (source, path) = read_source(o, &mut warnings)?;
        let placement = Placement::of(o, &source.points(), axis);
        let (baked, output) = match &source {
            Source::Mesh(mesh) => {
                let world = mesh.map_vertices(|v| placement.apply(v));
                (
                    bake(model, BakeShape::Mesh(&world), &o.name, &path, &scene.bake)?,
                    OutputKind::Mesh,
                )
            }
            Source::Points(points, normals) => {
                let world: Vec<Vec3> = points.iter().map(|p| placement.apply(p)).collect();
                let wn: Option<Vec<Vec3>> =
                    normals.as_ref().map(|n| n.iter().map(|v| placement.rotation * v).collect());
                let b = bake(
                    model,
                    BakeShape::Cloud(&world, wn.as_deref()),
                    &o.name,
                    &path,
                    &scene.bake,
                )?;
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
                let b = bake(model, BakeShape::Splats(&world), &o.name, &path, &scene.bake)?;
                (b, OutputKind::Splats { world: Box::new(world), jacobians: Vec::new() })
            }
        };
        let rest: Vec<Vec3> = baked.object.surface.rest.iter().map(|p| Vec3::from(*p)).collect();
        let world_bounds = bounds(&rest);
        let index = objects.len();
        let specs = clamp_specs(scene, index, world_bounds);
        let (object, clamps) = basis(&baked.object, &scene.bake, &specs)
            .map_err(|e| scene_err(scene, format!("objects[{index}] {:?}: {e}", o.name)))?;
        let mut output = output;
        if let OutputKind::Splats { jacobians, .. } = &mut output {
            *jacobians = object.surface.jacobians(object.columns);
        }
        let base = Material {
            youngs_modulus: o.youngs_modulus,
            poisson_ratio: o.poisson_ratio,
            density: o.density,
        };
        // Per-point materials where regions override the object's.
        let mut point_materials: Vec<Material> = vec![base; baked.object.cubature.len()];
        for reg in &o.regions {
            let b = match (&reg.box_, &reg.box_fraction) {
                (Some(b), _) => b.clone(),
                (None, Some(f)) => fraction_box(f, world_bounds),
                (None, None) => continue,
            };
            let m = Material {
                youngs_modulus: reg.youngs_modulus.unwrap_or(base.youngs_modulus),
                poisson_ratio: reg.poisson_ratio.unwrap_or(base.poisson_ratio),
                density: reg.density.unwrap_or(base.density),
            };
            for (pm, c) in point_materials.iter_mut().zip(&object.cubature) {
                if in_box(&b, &c.rest) {
                    *pm = m;
                }
            }
        }
        let densities: Vec<f64> = point_materials.iter().map(|m| m.density).collect();
        let space = Subspace::with_densities(&object, &densities);
        let mut body =
            Body::new(o.name.clone(), space, base.stable_neohookean()).with_clamps(clamps);
        if !o.regions.is_empty() {
            body.point_materials =
                Some(point_materials.iter().map(|m| m.stable_neohookean()).collect());
        }
        let com = body.space.first_moment() / body.space.total_mass;
        body.set_velocity(o.velocity, o.angular_velocity, [com.x, com.y, com.z]);
        objects.push(PreparedObject {
            name: o.name.clone(),
            units: o.units,
            output,
            bake_ms: baked.total_ms,
            bounds: world_bounds,
        });
        bodies.push(body);
    }
    let obstacles = build_obstacles(scene)?;
    let pins = attach_effects(scene, &mut bodies, &objects, &obstacles)?;
    let pin_motions = pin_motions(scene, &bodies, &pins);
    Ok(Setup { bodies, objects, warnings, pins, pin_motions, obstacles })
}

/// The body index a pin applies to: its `object`, else the first object.
fn pin_body(p: &PinScene, scene: &Scene) -> usize {
    p.object.as_ref().and_then(|n| scene.objects.iter().position(|o| &o.name == n)).unwrap_or(0)
}

/// A pin's region at rest, in world coordinates (`box_fraction` of the object's bounds).
fn pin_region(p: &PinScene, bounds: (Vec3, Vec3)) -> Option<PinRegion> {
    Some(match (&p.box_, &p.box_fraction, &p.sphere, &p.vertices) {
        (Some(b), ..) => PinRegion::Box(b.min, b.max),
        (_, Some(f), ..) => {
            let b = fraction_box(f, bounds);
            PinRegion::Box(b.min, b.max)
        }
        (_, _, Some(s), _) => PinRegion::Sphere(s.center, s.radius),
        (_, _, _, Some(v)) => PinRegion::Vertices(v.clone()),
        _ => return None,
    })
}

/// The clamps (pins of kind "clamp") of object `index`, named by their scene keys.
fn clamp_specs(scene: &Scene, index: usize, bounds: (Vec3, Vec3)) -> Vec<ClampSpec> {
    scene
        .pins
        .iter()
        .enumerate()
        .filter(|(_, p)| !p.is_spring() && pin_body(p, scene) == index)
        .filter_map(|(k, p)| {
            Some(ClampSpec {
                name: format!("effects.pins[{k}]"),
                region: pin_region(p, bounds)?,
                motion: motion(p.velocity, p.angular_velocity, &p.keyframes),
            })
        })
        .collect()
}

/// The object's final basis: the bake's columns (or only its rigid one), the polynomial
/// columns beside them, then the clamps built in (`physskin_sim::clamp_basis`).
pub fn basis(
    object: &BakedObject,
    settings: &BakeSettings,
    clamps: &[ClampSpec],
) -> Result<(BakedObject, Vec<Clamp>), String> {
    let start = if settings.learned_columns { object.clone() } else { rigid_column_only(object) };
    let hybrid = with_polynomial_columns(&start, settings.polynomial_degree);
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
            let i = pin_body(p, scene);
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

/// Attaches the listed effects to each body; returns the pins for later checks.
fn attach_effects(
    scene: &Scene,
    bodies: &mut [Body],
    objects: &[PreparedObject],
    obstacles: &[Obstacle],
) -> Result<Vec<(usize, Pin)>, RuntimeError> {
    let index_of = |name: &Option<String>| -> Option<usize> {
        name.as_ref().and_then(|n| objects.iter().position(|o| &o.name == n))
    };
    let mut pins = Vec::new();
    for (i, body) in bodies.iter_mut().enumerate() {
        let mut effects: Vec<Box<dyn Effect>> = Vec::new();
        if let Some(g) = &scene.gravity {
            effects.push(Box::new(Gravity { acceleration: g.acceleration }));
        }
        if let Some(f) = &scene.floor {
            let law = ContactLaw {
                stiffness: f.stiffness,
                friction: f.friction,
                friction_velocity: f.friction_velocity,
                penetration: f.penetration,
            };
            effects.push(Box::new(Floor::new(f.height, f.axis_index(), law)));
        }
        for (k, p) in scene.pins.iter().enumerate() {
            // Clamps are in the basis already; springs are effects.
            if !p.is_spring() || pin_body(p, scene) != i {
                continue;
            }
            let Some(region) = pin_region(p, objects[i].bounds) else { continue };
            let m = motion(p.velocity, p.angular_velocity, &p.keyframes);
            let stiffness = p.stiffness.unwrap_or(PinScene::DEFAULT_SPRING_STIFFNESS);
            let pin = Pin::new(format!("effects.pins[{k}]"), &body.space, &region, m, stiffness)
                .map_err(|e| scene_err(scene, e))?;
            pins.push((i, pin.clone()));
            effects.push(Box::new(pin));
        }
        if !obstacles.is_empty() {
            effects.push(Box::new(Obstacles::new(obstacles.to_vec())));
        }
        if let Some(d) = &scene.damping
            && index_of(&d.object).is_none_or(|j| j == i)
        {
            let k0 = body.elastic(&body.z.map(|_| 0.0), false, true).2.unwrap_or_default();
            effects.push(Box::new(RayleighDamping::new(&body.space, &k0, d.mass, d.stiffness)));
        }
        for f in &scene.forces {
            if index_of(&f.object).is_some_and(|j| j != i) {
                continue;
            }
            let kind = match f.kind.as_str() {
                "point" => ForceKind::Point(f.force, f.at),
                "wind" => ForceKind::Wind(f.velocity, f.drag),
                _ => ForceKind::Constant(f.force),
            };
            effects.push(Box::new(Force::new(kind, &body.space)));
        }
        body.effects = effects;
        if let Some(c) = &scene.contact {
            let law = ContactLaw {
                stiffness: c.stiffness,
                friction: c.friction,
                friction_velocity: c.friction_velocity,
                penetration: c.penetration,
            };
            body.enable_contact(law, c.radius_scale);
        }
    }
    Ok(pins)
}

fn build_obstacles(scene: &Scene) -> Result<Vec<Obstacle>, RuntimeError> {
    let mut list = Vec::new();
    for (i, o) in scene.obstacles.iter().enumerate() {
        let key = format!("effects.obstacles[{i}]");
        let shape = match o.shape.as_str() {
            "sphere" => ObstacleShape::Sphere(o.radius),
            "capsule" => ObstacleShape::Capsule(o.half_height, o.radius),
            "cylinder" => ObstacleShape::Cylinder(o.half_height, o.radius),
            "mesh" => {
                let path: &Path = o.mesh.as_deref().unwrap_or(Path::new(""));
                let (mesh, _) = read_mesh_with_report(path)?;
                ObstacleShape::Mesh(
                    mesh.vertices
                        .iter()
                        .map(|v| [v.x * o.units, v.y * o.units, v.z * o.units])
                        .collect(),
                    mesh.faces.clone(),
                )
            }
            _ => ObstacleShape::Box(o.half_extents),
        };
        let law = ContactLaw {
            stiffness: o.stiffness,
            friction: o.friction,
            friction_velocity: o.friction_velocity,
            penetration: o.penetration,
        };
        let m = motion(o.velocity, o.angular_velocity, &o.keyframes);
        let rotation = euler_degrees_to_rotation_vector(o.rotation);
        let name = o.name.clone().unwrap_or_else(|| key.clone());
        list.push(
            Obstacle::new(name, &shape, o.position, rotation, m, law)
                .map_err(|e| scene_err(scene, format!("{key}: {e}")))?,
        );
    }
    Ok(list)
}
