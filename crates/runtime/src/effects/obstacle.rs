//! `[[effects.obstacles]]`: the table as written, its check, the resolved obstacle and the
//! simulator's [`Obstacle`] built from it.

use std::path::{Path, PathBuf};

use physskin_geom::io::paths::resolve_input;
use physskin_geom::read_mesh_with_report;
use physskin_sim::{Obstacle, ObstacleShape};
use serde::Deserialize;

use super::law::{check_law, contact_law, finite, positive};
use super::motion::{KeyframeScene, check_keyframes};
use crate::{Placement, RuntimeError};

/// `[[effects.obstacles]]` as written (flat keys; the placement ones become a
/// [`Placement`]).
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub(crate) struct ObstacleFile {
    name: Option<String>,
    shape: String,
    half_extents: [f64; 3],
    radius: f64,
    half_height: f64,
    mesh: Option<PathBuf>,
    units: f64,
    position: [f64; 3],
    rotation: [f64; 3],
    velocity: [f64; 3],
    angular_velocity: [f64; 3],
    keyframes: Vec<KeyframeScene>,
    stiffness: f64,
    friction: f64,
    friction_velocity: f64,
    penetration: f64,
}

impl Default for ObstacleFile {
    fn default() -> Self {
        ObstacleFile {
            name: None,
            shape: "box".into(),
            half_extents: [0.1; 3],
            radius: 0.1,
            half_height: 0.1,
            mesh: None,
            units: 1.0,
            position: [0.0; 3],
            rotation: [0.0; 3],
            velocity: [0.0; 3],
            angular_velocity: [0.0; 3],
            keyframes: Vec::new(),
            stiffness: 3e3,
            friction: 0.3,
            friction_velocity: 1e-3,
            penetration: 2.5e-3,
        }
    }
}

/// `[[effects.obstacles]]`, resolved: a primitive (`box`, `sphere`, `capsule`, `cylinder`)
/// or a closed mesh file, static or kinematic.
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleScene {
    /// Name in reports.
    pub name: Option<String>,
    /// "box", "sphere", "capsule", "cylinder" or "mesh".
    pub shape: String,
    /// Box half extents, m.
    pub half_extents: [f64; 3],
    /// Sphere / capsule / cylinder radius, m.
    pub radius: f64,
    /// Capsule / cylinder half height along its y axis, m.
    pub half_height: f64,
    /// Mesh file (shape = "mesh"), resolved from the scene file's folder.
    pub mesh: Option<PathBuf>,
    /// Mesh units (metres per file unit), centre, orientation and kinematic velocities at
    /// t = 0 (`units`, `position`, `rotation`, `velocity`, `angular_velocity` in the file).
    pub placement: Placement,
    /// Keyframed motion (overrides velocities).
    pub keyframes: Vec<KeyframeScene>,
    /// Dimensionless penalty stiffness.
    pub stiffness: f64,
    /// Coulomb friction coefficient.
    pub friction: f64,
    /// Slip speed below which friction is smoothed, m/s.
    pub friction_velocity: f64,
    /// Deepest impact penetration aimed for, fraction of the object size (the penalty
    /// stiffens for fast impacts; see `physskin_sim::ContactLaw`).
    pub penetration: f64,
}

impl ObstacleFile {
    /// Checks entry `i`; the message names the key.
    pub(crate) fn check(&self, i: usize) -> Result<(), String> {
        let key = format!("effects.obstacles[{i}]");
        self.check_shape(&key)?;
        let o = self;
        if !finite(&o.position)
            || !finite(&o.rotation)
            || !finite(&o.velocity)
            || !finite(&o.angular_velocity)
        {
            return Err(format!("{key}: position, rotation and velocities must be finite"));
        }
        check_keyframes(&key, &o.keyframes)?;
        check_law(&key, o.stiffness, o.friction, o.friction_velocity, o.penetration)
    }

    /// A known shape with sound sizes.
    fn check_shape(&self, key: &str) -> Result<(), String> {
        let o = self;
        match o.shape.as_str() {
            "box" if !o.half_extents.iter().all(|v| positive(*v)) => {
                Err(format!("{key}.half_extents = {:?} must be positive", o.half_extents))
            }
            "sphere" if !positive(o.radius) => {
                Err(format!("{key}.radius = {} must be positive", o.radius))
            }
            "capsule" | "cylinder" if !positive(o.radius) || !positive(o.half_height) => {
                Err(format!(
                    "{key}: radius = {} and half_height = {} must be positive",
                    o.radius, o.half_height
                ))
            }
            "mesh" if o.mesh.is_none() => {
                Err(format!("{key}.shape = \"mesh\" needs `mesh = \"file.obj\"`"))
            }
            "mesh" if !positive(o.units) => {
                Err(format!("{key}.units = {} must be positive", o.units))
            }
            "box" | "sphere" | "capsule" | "cylinder" | "mesh" => Ok(()),
            other => Err(format!(
                "{key}.shape = {other:?} must be \"box\", \"sphere\", \"capsule\", \"cylinder\" or \"mesh\""
            )),
        }
    }

    /// The resolved obstacle; the mesh path is taken from the scene file `scene`'s folder.
    pub(crate) fn resolve(self, scene: &Path) -> ObstacleScene {
        ObstacleScene {
            name: self.name,
            shape: self.shape,
            half_extents: self.half_extents,
            radius: self.radius,
            half_height: self.half_height,
            mesh: self.mesh.map(|m| resolve_input(scene, &m)),
            placement: Placement {
                units: self.units,
                position: self.position,
                rotation: self.rotation,
                velocity: self.velocity,
                angular_velocity: self.angular_velocity,
            },
            keyframes: self.keyframes,
            stiffness: self.stiffness,
            friction: self.friction,
            friction_velocity: self.friction_velocity,
            penetration: self.penetration,
        }
    }
}

impl ObstacleScene {
    /// The simulator's obstacle of scene entry `i` (a mesh is read here); errors name the
    /// scene file `scene`.
    pub(crate) fn build(&self, i: usize, scene: &Path) -> Result<Obstacle, RuntimeError> {
        let key = format!("effects.obstacles[{i}]");
        let law =
            contact_law(self.stiffness, self.friction, self.friction_velocity, self.penetration);
        let m = self.placement.motion(&self.keyframes);
        let rotation = self.placement.rotation_vector();
        let name = self.name.clone().unwrap_or_else(|| key.clone());
        Obstacle::new(name, &self.sim_shape()?, self.placement.position, rotation, m, law)
            .map_err(|e| RuntimeError::Scene { path: scene.into(), message: format!("{key}: {e}") })
    }

    /// The simulator's shape (a mesh file scaled to metres).
    fn sim_shape(&self) -> Result<ObstacleShape, RuntimeError> {
        let units = self.placement.units;
        Ok(match self.shape.as_str() {
            "sphere" => ObstacleShape::Sphere(self.radius),
            "capsule" => ObstacleShape::Capsule(self.half_height, self.radius),
            "cylinder" => ObstacleShape::Cylinder(self.half_height, self.radius),
            "mesh" => {
                let path: &Path = self.mesh.as_deref().unwrap_or(Path::new(""));
                let (mesh, _) = read_mesh_with_report(path)?;
                ObstacleShape::Mesh(
                    mesh.vertices.iter().map(|v| [v.x * units, v.y * units, v.z * units]).collect(),
                    mesh.faces.clone(),
                )
            }
            _ => ObstacleShape::Box(self.half_extents),
        })
    }
}
