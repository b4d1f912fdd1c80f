//! A study scene: any scene file with one deformable object, read as the runtime reads it,
//! with what the FEM reference must reproduce taken from it (gravity, a frictionless floor,
//! pins, damping, constant and point forces, the initial velocity). An effect the FEM does
//! not model is refused by its key, so no row compares the two methods on different physics.
//! The built-in scenes are such files (`configs/scenes/accuracy/`).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use physskin_fem::FemFloor;
use physskin_geom::Vec3;
use physskin_runtime::{ObjectSource, Scene};

/// The spring pins' penalty stiffness in the subspace's `spring` rows, where the scene gives
/// none (clamps and the FEM pins are exact).
pub(super) const PIN_STIFFNESS: f64 = 1e5;

/// A pin's region as the FEM reference tests its nodes.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum FemPin {
    /// A box in fractions of the object's bounds (`box_fraction`).
    Fraction { lo: [f64; 3], hi: [f64; 3] },
    /// A world box at t = 0, m.
    Box { min: [f64; 3], max: [f64; 3] },
    /// A world ball at t = 0, m.
    Sphere { center: [f64; 3], radius: f64 },
}

/// One scene of the study.
pub(super) struct StudyScene {
    /// Row label: the scene file's stem.
    pub(super) name: String,
    /// The scene as read (with `--object` applied); every row starts from it.
    pub(super) scene: Scene,
    /// The object's file, or "procedural …", for messages.
    pub(super) source: String,
    /// Gravity, m/s² (zero where the scene has none).
    pub(super) gravity: Vec3,
    /// The floor, if any (frictionless: checked).
    pub(super) floor: Option<FemFloor>,
    /// In `[[effects.pins]]` order; their motions come from the built scene.
    pub(super) pins: Vec<FemPin>,
    /// Rayleigh α (1/s) and β (s).
    pub(super) damping: Option<(f64, f64)>,
    /// The constant forces' sum, N (spread by mass).
    pub(super) constant_force: Vec3,
    /// Point forces: (force N, the world point at t = 0 whose nearest surface point it loads).
    pub(super) point_forces: Vec<(Vec3, Vec3)>,
}

impl StudyScene {
    /// Reads `entry` of the config's `scenes` (a built-in name or a scene file; its
    /// object's source replaced by `object` if given) and checks that the FEM reference
    /// models every effect it lists.
    pub(super) fn load(entry: &SceneEntry, object: Option<&Path>) -> Result<StudyScene> {
        let (name, mut scene, path) = match entry {
            SceneEntry::BuiltIn(name) => {
                let path = PathBuf::from(format!("configs/scenes/accuracy/{name}.toml"));
                (name.to_string(), Scene::from_toml(built_in_text(name), &path)?, path)
            }
            SceneEntry::File(path) => {
                let stem = path.file_stem().map_or("scene".into(), |s| s.to_string_lossy());
                (stem.into_owned(), Scene::from_file(path)?, path.clone())
            }
        };
        if let Some(o) = object {
            // The object keeps its scene name, so pins and forces naming it still apply.
            scene.objects[0].source = ObjectSource::File(o.to_path_buf());
        }
        Self::from_scene(name, scene).with_context(|| format!("{}", path.display()))
    }

    fn from_scene(name: String, scene: Scene) -> Result<StudyScene> {
        if scene.objects.len() != 1 {
            let names: Vec<&str> = scene.objects.iter().map(|o| o.name.as_str()).collect();
            bail!(
                "the accuracy study compares one deformable object with full-space FEM, and this \
                 scene has {} ({}); keep one of them (the FEM reference has no object–object \
                 contact)",
                names.len(),
                names.join(", ")
            );
        }
        let o = &scene.objects[0];
        if !o.regions.is_empty() {
            bail!(
                "objects[0] {:?}: regions: the FEM reference gives an object one material; \
                 remove the regions to compare",
                o.name
            );
        }
        if let Some((i, ob)) = scene.obstacles.iter().enumerate().next() {
            let label = ob.name.clone().unwrap_or_else(|| ob.shape.clone());
            bail!(
                "effects.obstacles[{i}] ({label}): the FEM reference does not model obstacles, so \
                 the comparison would be unfair; remove them (a floor it does model)"
            );
        }
        if scene.contact.is_some() {
            bail!(
                "effects.contact: the FEM reference does not model object–object contact; remove \
                 the table"
            );
        }
        let floor = match &scene.floor {
            Some(f) if f.friction != 0.0 => bail!(
                "effects.floor.friction = {}: the FEM reference's floor is frictionless; set \
                 friction = 0.0 to compare",
                f.friction
            ),
            Some(f) => {
                Some(FemFloor { height: f.height, axis: f.axis_index(), stiffness: f.stiffness })
            }
            None => None,
        };
        let mut pins = Vec::new();
        for (i, p) in scene.pins.iter().enumerate() {
            pins.push(match (&p.box_, &p.box_fraction, &p.sphere, &p.vertices) {
                (Some(b), ..) => FemPin::Box { min: b.min, max: b.max },
                (_, Some(f), ..) => FemPin::Fraction { lo: f.min, hi: f.max },
                (_, _, Some(s), _) => FemPin::Sphere { center: s.center, radius: s.radius },
                (_, _, _, Some(_)) => bail!(
                    "effects.pins[{i}].vertices: the FEM reference pins a region of the solid, \
                     not surface vertices; give the pin a `box`, `box_fraction` or `sphere`"
                ),
                _ => bail!("effects.pins[{i}] has no region"),
            });
        }
        let mut constant_force = Vec3::zeros();
        let mut point_forces = Vec::new();
        for (i, f) in scene.forces.iter().enumerate() {
            match f.kind.as_str() {
                "constant" => constant_force += Vec3::from(f.force),
                "point" => point_forces.push((Vec3::from(f.force), Vec3::from(f.at))),
                other => bail!(
                    "effects.forces[{i}] ({other}): the FEM reference does not model this force; \
                     remove it to compare"
                ),
            }
        }
        let source = match &o.source {
            ObjectSource::File(p) => p.display().to_string(),
            ObjectSource::Procedural(s) => format!("procedural {}", s.kind.name()),
        };
        Ok(StudyScene {
            name,
            gravity: scene.gravity.as_ref().map_or(Vec3::zeros(), |g| Vec3::from(g.acceleration)),
            floor,
            pins,
            damping: scene.damping.as_ref().map(|d| (d.mass, d.stiffness)),
            constant_force,
            point_forces,
            source,
            scene,
        })
    }

    /// Whether the scene holds the object with any pin.
    pub(super) fn pinned(&self) -> bool {
        !self.pins.is_empty()
    }
}

/// An entry of the config's `scenes`.
#[derive(Debug, Clone, PartialEq)]
pub enum SceneEntry {
    /// One of the built-in names (cantilever, bent_rod, blob, twist, drop):
    /// `configs/scenes/accuracy/NAME.toml`, compiled in, so the study runs from any folder.
    BuiltIn(&'static str),
    /// A scene file.
    File(PathBuf),
}

impl SceneEntry {
    /// `text` as written in the config: a built-in name, else a path from `folder`.
    pub fn parse(text: &str, folder: &Path) -> SceneEntry {
        match BUILT_IN.iter().find(|b| **b == text) {
            Some(b) => SceneEntry::BuiltIn(b),
            None => SceneEntry::File(folder.join(text)),
        }
    }
}

/// The built-in scenes' names, in the study's order.
pub const BUILT_IN: [&str; 5] = ["cantilever", "bent_rod", "blob", "twist", "drop"];

fn built_in_text(name: &str) -> &'static str {
    match name {
        "cantilever" => include_str!("../../../../configs/scenes/accuracy/cantilever.toml"),
        "bent_rod" => include_str!("../../../../configs/scenes/accuracy/bent_rod.toml"),
        "blob" => include_str!("../../../../configs/scenes/accuracy/blob.toml"),
        "twist" => include_str!("../../../../configs/scenes/accuracy/twist.toml"),
        _ => include_str!("../../../../configs/scenes/accuracy/drop.toml"),
    }
}
