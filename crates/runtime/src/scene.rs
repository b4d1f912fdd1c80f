//! Scene files. Read with serde defaults and `deny_unknown_fields` (unknown keys are
//! errors that list the allowed ones), then validated with dotted key paths. An effect is
//! present exactly when its table is: `[effects.gravity]`, `[effects.floor]`.

use std::path::{Path, PathBuf};

use physskin_geom::ProceduralShape;
use serde::Deserialize;

use crate::{BakeSettings, RuntimeError};

/// `[output]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OutputScene {
    /// Directory for `frame_NNNN.obj` and `frames.csv` (relative to the working directory).
    pub dir: PathBuf,
    /// Frames to simulate (one solver step each).
    pub frames: usize,
}

impl Default for OutputScene {
    fn default() -> Self {
        OutputScene { dir: "runs/scene".into(), frames: 120 }
    }
}

/// `[solver]`, see `physskin_sim::SolverParams` for the meaning of each value.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SolverScene {
    /// Time step, s.
    pub dt: f64,
    /// Newton iterations per step at most.
    pub newton_iterations: usize,
    /// Newton tolerance (fraction of the body size).
    pub tolerance: f64,
    /// Hessian regularisation (fraction of the mean mass diagonal).
    pub regularization: f64,
    /// Roll a step back when points move faster than this, m/s.
    pub max_speed: f64,
}

impl Default for SolverScene {
    fn default() -> Self {
        let d = physskin_sim::SolverParams::default();
        SolverScene {
            dt: d.dt,
            newton_iterations: d.max_newton_iterations,
            tolerance: d.tolerance,
            regularization: d.regularization,
            max_speed: d.max_speed,
        }
    }
}

/// `[bake]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct BakeScene {
    cubature_points: usize,
    interior_resolution: usize,
    max_contact_points: usize,
}

impl Default for BakeScene {
    fn default() -> Self {
        let d = BakeSettings::default();
        BakeScene {
            cubature_points: d.cubature_points,
            interior_resolution: d.interior_resolution,
            max_contact_points: d.max_contact_points,
        }
    }
}

/// Where an object's shape comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum ObjectSource {
    /// A mesh file.
    Mesh(PathBuf),
    /// A procedural shape.
    Procedural(ProceduralShape),
}

/// `[[objects]]` as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct ObjectFile {
    name: Option<String>,
    mesh: Option<PathBuf>,
    procedural: Option<ProceduralShape>,
    model: Option<PathBuf>,
    units: f64,
    anchor: Anchor,
    position: [f64; 3],
    velocity: [f64; 3],
    youngs_modulus: f64,
    poisson_ratio: f64,
    density: f64,
}

impl Default for ObjectFile {
    fn default() -> Self {
        ObjectFile {
            name: None,
            mesh: None,
            procedural: None,
            model: None,
            units: 1.0,
            anchor: Anchor::Origin,
            position: [0.0; 3],
            velocity: [0.0; 3],
            youngs_modulus: 1e5,
            poisson_ratio: 0.4,
            density: 1000.0,
        }
    }
}

/// Which point of the shape `position` places.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Anchor {
    /// The file's origin goes to `position` (the shape keeps its own placement).
    Origin,
    /// The centre of the bounding box's bottom face (along the up axis: the floor's axis,
    /// else y) goes to `position`, so any mesh starts where the scene expects it.
    BottomCenter,
}

/// One object of a scene, resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectScene {
    /// Name in reports.
    pub name: String,
    /// Shape source.
    pub source: ObjectSource,
    /// Exported model file.
    pub model: PathBuf,
    /// Metres per file unit (output frames are written back in file units).
    pub units: f64,
    /// What `position` places.
    pub anchor: Anchor,
    /// Where the anchor goes in the world, m.
    pub position: [f64; 3],
    /// Initial velocity, m/s.
    pub velocity: [f64; 3],
    /// Young's modulus, Pa.
    pub youngs_modulus: f64,
    /// Poisson ratio.
    pub poisson_ratio: f64,
    /// Density, kg/m³.
    pub density: f64,
}

/// `[effects.gravity]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GravityScene {
    /// m/s².
    pub acceleration: [f64; 3],
}

impl Default for GravityScene {
    fn default() -> Self {
        GravityScene { acceleration: [0.0, -9.81, 0.0] }
    }
}

/// `[effects.floor]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FloorScene {
    /// Height along `axis`, m.
    pub height: f64,
    /// "x", "y" or "z".
    pub axis: String,
    /// Dimensionless penalty stiffness (see `physskin_sim::Floor`).
    pub stiffness: f64,
}

impl Default for FloorScene {
    fn default() -> Self {
        FloorScene { height: 0.0, axis: "y".into(), stiffness: 1e3 }
    }
}

impl FloorScene {
    /// The axis as an index.
    pub fn axis_index(&self) -> usize {
        match self.axis.as_str() {
            "x" => 0,
            "z" => 2,
            _ => 1,
        }
    }
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct EffectsFile {
    gravity: Option<GravityScene>,
    floor: Option<FloorScene>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct SceneFile {
    output: OutputScene,
    solver: SolverScene,
    bake: BakeScene,
    objects: Vec<ObjectFile>,
    effects: EffectsFile,
}

/// A resolved, validated scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// The scene file.
    pub path: PathBuf,
    /// `[output]`.
    pub output: OutputScene,
    /// `[solver]`.
    pub solver: SolverScene,
    /// `[bake]`.
    pub bake: BakeSettings,
    /// `[[objects]]`.
    pub objects: Vec<ObjectScene>,
    /// `[effects.gravity]`, if listed.
    pub gravity: Option<GravityScene>,
    /// `[effects.floor]`, if listed.
    pub floor: Option<FloorScene>,
}

impl Scene {
    /// Reads and validates a scene file.
    pub fn from_file(path: &Path) -> Result<Scene, RuntimeError> {
        let text = std::fs::read_to_string(path).map_err(|e| RuntimeError::Scene {
            path: path.into(),
            message: format!("cannot read the scene: {e}"),
        })?;
        Self::from_toml(&text, path)
    }

    /// Parses scene TOML; `path` names the source in errors.
    pub fn from_toml(text: &str, path: &Path) -> Result<Scene, RuntimeError> {
        let err = |message: String| RuntimeError::Scene { path: path.into(), message };
        let f: SceneFile = toml::from_str(text).map_err(|e| err(e.to_string()))?;
        if f.objects.is_empty() {
            return Err(err("the scene has no [[objects]]; add one with `mesh = \"file.obj\"` or `procedural = { kind = \"box\", dims = [0.4, 0.4, 0.4] }`".into()));
        }
        let mut objects = Vec::new();
        for (i, o) in f.objects.into_iter().enumerate() {
            let key = |k: &str| format!("objects[{i}].{k}");
            let source = match (o.mesh, o.procedural) {
                (Some(m), None) => ObjectSource::Mesh(m),
                (None, Some(p)) => ObjectSource::Procedural(p),
                _ => {
                    return Err(err(format!(
                        "objects[{i}] needs exactly one of `mesh` or `procedural`"
                    )));
                }
            };
            let model = o.model.ok_or_else(|| {
                err(format!(
                    "{} is missing: the exported model file (`physskin export`)",
                    key("model")
                ))
            })?;
            let mat = physskin_sim::Material {
                youngs_modulus: o.youngs_modulus,
                poisson_ratio: o.poisson_ratio,
                density: o.density,
            };
            mat.check().map_err(|m| err(format!("objects[{i}].{m}")))?;
            if !(o.units > 0.0 && o.units.is_finite()) {
                return Err(err(format!(
                    "{} = {} must be a positive number of metres per file unit",
                    key("units"),
                    o.units
                )));
            }
            if !o.position.iter().chain(&o.velocity).all(|v| v.is_finite()) {
                return Err(err(format!(
                    "{} / {} must be finite",
                    key("position"),
                    key("velocity")
                )));
            }
            if let ObjectSource::Procedural(p) = &source
                && (!p.dims.iter().all(|d| d.is_finite() && *d >= 0.0)
                    || p.dims[0] <= 0.0
                    || p.dims[1] <= 0.0)
            {
                return Err(err(format!(
                    "{} = {:?} must be positive sizes in metres",
                    key("procedural.dims"),
                    p.dims
                )));
            }
            objects.push(ObjectScene {
                name: o.name.unwrap_or_else(|| format!("object{i}")),
                source,
                model,
                units: o.units,
                anchor: o.anchor,
                position: o.position,
                velocity: o.velocity,
                youngs_modulus: o.youngs_modulus,
                poisson_ratio: o.poisson_ratio,
                density: o.density,
            });
        }
        let s = &f.solver;
        if !(s.dt > 0.0 && s.dt.is_finite()) {
            return Err(err(format!("solver.dt = {} must be a positive number of seconds", s.dt)));
        }
        if s.newton_iterations == 0 {
            return Err(err("solver.newton_iterations = 0 must be at least 1".into()));
        }
        for (k, v) in [
            ("solver.tolerance", s.tolerance),
            ("solver.regularization", s.regularization),
            ("solver.max_speed", s.max_speed),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(err(format!("{k} = {v} must be a positive number")));
            }
        }
        if f.bake.cubature_points < 4 {
            return Err(err(format!(
                "bake.cubature_points = {} must be at least 4",
                f.bake.cubature_points
            )));
        }
        if f.bake.interior_resolution < 4 {
            return Err(err(format!(
                "bake.interior_resolution = {} must be at least 4",
                f.bake.interior_resolution
            )));
        }
        if let Some(fl) = &f.effects.floor {
            if !["x", "y", "z"].contains(&fl.axis.as_str()) {
                return Err(err(format!(
                    "effects.floor.axis = {:?} must be \"x\", \"y\" or \"z\"",
                    fl.axis
                )));
            }
            if !(fl.stiffness > 0.0 && fl.stiffness.is_finite() && fl.height.is_finite()) {
                return Err(err(format!(
                    "effects.floor: stiffness = {} must be positive and height = {} finite",
                    fl.stiffness, fl.height
                )));
            }
        }
        if let Some(g) = &f.effects.gravity
            && !g.acceleration.iter().all(|v| v.is_finite())
        {
            return Err(err(format!(
                "effects.gravity.acceleration = {:?} must be finite",
                g.acceleration
            )));
        }
        Ok(Scene {
            path: path.to_path_buf(),
            output: f.output,
            solver: f.solver,
            bake: BakeSettings {
                cubature_points: f.bake.cubature_points,
                interior_resolution: f.bake.interior_resolution,
                max_contact_points: f.bake.max_contact_points,
            },
            objects,
            gravity: f.effects.gravity,
            floor: f.effects.floor,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const OK: &str = r#"
[output]
frames = 10
[[objects]]
procedural = { kind = "box", dims = [0.4, 0.3, 0.2] }
model = "m.psk"
[effects.floor]
"#;

    #[test]
    fn effects_present_only_when_listed() {
        let s = Scene::from_toml(OK, Path::new("s.toml")).unwrap();
        assert!(s.gravity.is_none());
        assert_eq!(s.floor.as_ref().unwrap().stiffness, 1e3);
        assert_eq!(s.output.frames, 10);
        assert_eq!(s.objects[0].density, 1000.0);
    }

    #[test]
    fn bad_scenes_are_named() {
        let cases = [
            (OK.replace("[effects.floor]", "[effects.wind]"), "wind"),
            (OK.replace("frames = 10", "framez = 10"), "framez"),
            (
                OK.replace("model = \"m.psk\"", "model = \"m.psk\"\npoisson_ratio = 0.5"),
                "objects[0].poisson_ratio",
            ),
            (OK.replace("model = \"m.psk\"", ""), "objects[0].model"),
            (OK.replace("[output]", "[solver]\ndt = -1.0\n[output]"), "solver.dt"),
            (OK.replace("[effects.floor]", "[effects.floor]\naxis = \"w\""), "effects.floor.axis"),
        ];
        for (text, needle) in cases {
            let e = Scene::from_toml(&text, Path::new("s.toml")).unwrap_err().to_string();
            assert!(e.contains("s.toml") && e.contains(needle), "{needle}: {e}");
        }
    }
}
