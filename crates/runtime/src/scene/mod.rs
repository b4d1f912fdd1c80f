//! Scene files. Read with serde defaults and `deny_unknown_fields` (unknown keys are
//! errors that list the allowed ones), then validated with dotted key paths. An effect is
//! present exactly when its table is: `[effects.gravity]`, `[effects.floor]`,
//! `[[effects.pins]]`, `[[effects.obstacles]]`, `[effects.contact]`, `[effects.damping]`,
//! `[[effects.forces]]`.
//!
//! Paths follow `physskin_geom::io::paths`: inputs (object sources, models, obstacle meshes)
//! are taken from the scene file's folder; `output.dir` must stay below it (no `..`, not
//! absolute) and defaults to `runs/<scene file name>` in the working directory.

mod effects;

pub use effects::{
    BoxRegion, ContactScene, DampingScene, FloorScene, ForceScene, GravityScene, KeyframeScene,
    ObstacleScene, PinScene, SphereRegion, euler_degrees_to_rotation_vector,
};
use effects::{EffectsFile, check_effects};

use std::path::{Path, PathBuf};

use physskin_geom::ProceduralShape;
use serde::Deserialize;

use crate::{BakeSettings, RuntimeError};

/// `[output]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OutputScene {
    /// Output directory: relative to the scene file's folder and inside it; when absent,
    /// `runs/<scene file name>` in the working directory. `--out` overrides it.
    pub dir: PathBuf,
    /// Frames to simulate (one solver step each).
    pub frames: usize,
    /// What to write: any of "obj", "ply" (meshes per frame), "glb" (one animated glTF),
    /// "usda" (one time-sampled USD), "splats" (3DGS PLY per frame, for splat objects),
    /// "png" (preview frames and a contact sheet). `frames.csv` is always written.
    pub formats: Vec<String>,
    /// Frames of the contact sheet, each also written as `preview_NNNN.png` (default:
    /// 8 evenly spaced frames, first and last included, on the sheet only).
    pub preview_frames: Vec<usize>,
    /// Side of one preview image, pixels.
    pub preview_size: u32,
}

impl Default for OutputScene {
    fn default() -> Self {
        OutputScene {
            dir: PathBuf::new(),
            frames: 120,
            formats: vec!["obj".into(), "glb".into(), "png".into()],
            preview_frames: Vec::new(),
            preview_size: 320,
        }
    }
}

/// The output formats a scene may ask for.
pub const OUTPUT_FORMATS: [&str; 6] = ["obj", "ply", "glb", "usda", "splats", "png"];

impl OutputScene {
    /// Whether `format` was asked for.
    pub fn wants(&self, format: &str) -> bool {
        self.formats.iter().any(|f| f == format)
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
    /// "full" (assemble the Hessian every iteration) or "fast" (reuse the rest Hessian).
    pub mode: String,
    /// Fast mode: steps between Hessian refreshes (0 = keep the rest Hessian).
    pub refresh_every: usize,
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
            mode: "full".into(),
            refresh_every: 0,
        }
    }
}

impl SolverScene {
    /// The simulator's settings.
    pub fn params(&self) -> physskin_sim::SolverParams {
        physskin_sim::SolverParams {
            dt: self.dt,
            max_newton_iterations: self.newton_iterations,
            tolerance: self.tolerance,
            regularization: self.regularization,
            max_speed: self.max_speed,
            mode: if self.mode == "fast" {
                physskin_sim::NewtonMode::Fast { refresh_every: self.refresh_every }
            } else {
                physskin_sim::NewtonMode::Full
            },
            ..physskin_sim::SolverParams::default()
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
    field_lattice: usize,
    cubature_moments: usize,
    polynomial_degree: usize,
    /// "learned" (the network's columns, + polynomials) or "polynomial" (no learned ones).
    basis: String,
    clamp_ramp: f64,
    /// "linear" or "smooth".
    clamp_ramp_shape: String,
}

impl Default for BakeScene {
    fn default() -> Self {
        let d = BakeSettings::default();
        BakeScene {
            cubature_points: d.cubature_points,
            interior_resolution: d.interior_resolution,
            max_contact_points: d.max_contact_points,
            field_lattice: d.field_lattice,
            cubature_moments: d.cubature_moments,
            polynomial_degree: d.polynomial_degree,
            basis: "learned".into(),
            clamp_ramp: d.clamp_ramp.length,
            clamp_ramp_shape: "smooth".into(),
        }
    }
}

/// Where an object's shape comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum ObjectSource {
    /// A shape file: mesh (OBJ, PLY, STL), point cloud (XYZ, PLY without faces) or 3DGS
    /// PLY; the reader decides by content.
    File(PathBuf),
    /// A procedural shape.
    Procedural(ProceduralShape),
}

/// `[[objects.regions]]`: other material constants inside a box (m, world at t = 0).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegionScene {
    /// World box at t = 0, m.
    #[serde(rename = "box")]
    pub box_: Option<BoxRegion>,
    /// Box in fractions of the object's bounds (0..1 per axis).
    pub box_fraction: Option<BoxRegion>,
    /// Pa (default: the object's).
    pub youngs_modulus: Option<f64>,
    /// Default: the object's.
    pub poisson_ratio: Option<f64>,
    /// kg/m³ (default: the object's).
    pub density: Option<f64>,
}

/// `[[objects]]` as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct ObjectFile {
    name: Option<String>,
    #[serde(alias = "mesh")]
    source: Option<PathBuf>,
    procedural: Option<ProceduralShape>,
    model: Option<PathBuf>,
    units: f64,
    anchor: Anchor,
    position: [f64; 3],
    rotation: [f64; 3],
    velocity: [f64; 3],
    angular_velocity: [f64; 3],
    youngs_modulus: f64,
    poisson_ratio: f64,
    density: f64,
    regions: Vec<RegionScene>,
}

impl Default for ObjectFile {
    fn default() -> Self {
        ObjectFile {
            name: None,
            source: None,
            procedural: None,
            model: None,
            units: 1.0,
            anchor: Anchor::Origin,
            position: [0.0; 3],
            rotation: [0.0; 3],
            velocity: [0.0; 3],
            angular_velocity: [0.0; 3],
            youngs_modulus: 1e5,
            poisson_ratio: 0.4,
            density: 1000.0,
            regions: Vec::new(),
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
    /// Initial orientation, XYZ Euler angles in degrees, about the anchor.
    pub rotation: [f64; 3],
    /// Initial velocity, m/s.
    pub velocity: [f64; 3],
    /// Initial angular velocity about the centre of mass, rad/s.
    pub angular_velocity: [f64; 3],
    /// Material overrides by region, in order (later regions win).
    pub regions: Vec<RegionScene>,
    /// Young's modulus, Pa.
    pub youngs_modulus: f64,
    /// Poisson ratio.
    pub poisson_ratio: f64,
    /// Density, kg/m³.
    pub density: f64,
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
    /// `[[effects.pins]]`.
    pub pins: Vec<PinScene>,
    /// `[[effects.obstacles]]`.
    pub obstacles: Vec<ObstacleScene>,
    /// `[effects.contact]`, if listed.
    pub contact: Option<ContactScene>,
    /// `[effects.damping]`, if listed.
    pub damping: Option<DampingScene>,
    /// `[[effects.forces]]`.
    pub forces: Vec<ForceScene>,
}

impl Scene {
    /// Reads and validates a scene file, which may come from anyone: its `output.dir` must
    /// stay inside the file's folder.
    pub fn from_file(path: &Path) -> Result<Scene, RuntimeError> {
        let text = std::fs::read_to_string(path).map_err(|e| RuntimeError::Scene {
            path: path.into(),
            message: format!("cannot read the scene: {e}"),
        })?;
        Self::parse(&text, path, true)
    }

    /// Parses scene TOML written by the caller's own code; `path` names the source in
    /// errors and is the folder relative paths are taken from. Unlike [`Scene::from_file`],
    /// `output.dir` is taken as given.
    pub fn from_toml(text: &str, path: &Path) -> Result<Scene, RuntimeError> {
        Self::parse(text, path, false)
    }

    fn parse(text: &str, path: &Path, untrusted: bool) -> Result<Scene, RuntimeError> {
        use physskin_geom::io::paths::{is_plain_file_name, resolve_input, resolve_output};
        let err = |message: String| RuntimeError::Scene { path: path.into(), message };
        let f: SceneFile = toml::from_str(text).map_err(|e| err(e.to_string()))?;
        if f.objects.is_empty() {
            return Err(err("the scene has no [[objects]]; add one with `mesh = \"file.obj\"` or `procedural = { kind = \"box\", dims = [0.4, 0.4, 0.4] }`".into()));
        }
        let mut objects = Vec::new();
        for (i, o) in f.objects.into_iter().enumerate() {
            let key = |k: &str| format!("objects[{i}].{k}");
            let source = match (o.source, o.procedural) {
                (Some(m), None) => ObjectSource::File(resolve_input(path, &m)),
                (None, Some(p)) => ObjectSource::Procedural(p),
                _ => {
                    return Err(err(format!(
                        "objects[{i}] needs exactly one of `source` (a mesh, point cloud or 3DGS file) or `procedural`"
                    )));
                }
            };
            let model = o.model.map(|m| resolve_input(path, &m)).ok_or_else(|| {
                err(format!(
                    "{} is missing: the exported model file (`physskin export`)",
                    key("model")
                ))
            })?;
            if let Some(name) = o.name.as_deref().filter(|n| !is_plain_file_name(n)) {
                return Err(err(format!(
                    "{} = {name:?} must be a plain name (it names output files): no `/`, `\\` or `..`",
                    key("name")
                )));
            }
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
            if !o
                .position
                .iter()
                .chain(&o.velocity)
                .chain(&o.rotation)
                .chain(&o.angular_velocity)
                .all(|v| v.is_finite())
            {
                return Err(err(format!(
                    "{}, rotation, velocity and angular_velocity must be finite",
                    key("position"),
                )));
            }
            for (r, reg) in o.regions.iter().enumerate() {
                let rk = key(&format!("regions[{r}]"));
                if reg.box_.is_some() == reg.box_fraction.is_some() {
                    return Err(err(format!("{rk} needs exactly one of `box` or `box_fraction`")));
                }
                let m = physskin_sim::Material {
                    youngs_modulus: reg.youngs_modulus.unwrap_or(o.youngs_modulus),
                    poisson_ratio: reg.poisson_ratio.unwrap_or(o.poisson_ratio),
                    density: reg.density.unwrap_or(o.density),
                };
                m.check().map_err(|m| err(format!("{rk}.{m}")))?;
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
                rotation: o.rotation,
                velocity: o.velocity,
                angular_velocity: o.angular_velocity,
                regions: o.regions,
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
        let b = &f.bake;
        if b.field_lattice == 1 || b.field_lattice > 512 {
            return Err(err(format!(
                "bake.field_lattice = {} must be 0 (finite differences of the network) or lie in \
                 2..=512 (lattice cells along the object's longest side)",
                b.field_lattice
            )));
        }
        if b.cubature_moments > 4 {
            return Err(err(format!(
                "bake.cubature_moments = {} must lie in 0..=4 (0 = nearest-sample weights)",
                b.cubature_moments
            )));
        }
        if b.polynomial_degree > 4 {
            return Err(err(format!(
                "bake.polynomial_degree = {} must lie in 0..=4 (degree 4 adds 34 columns)",
                b.polynomial_degree
            )));
        }
        if b.basis != "learned" && b.basis != "polynomial" {
            return Err(err(format!(
                "bake.basis = {:?} must be \"learned\" or \"polynomial\"",
                b.basis
            )));
        }
        if b.basis == "polynomial" && b.polynomial_degree == 0 {
            return Err(err(
                "bake.basis = \"polynomial\" needs bake.polynomial_degree ≥ 1 (degree 0 leaves \
                 only the rigid column)"
                    .into(),
            ));
        }
        if !(b.clamp_ramp > 0.0 && b.clamp_ramp <= 100.0) {
            return Err(err(format!(
                "bake.clamp_ramp = {} must lie in (0, 100] (a fraction of the object's size)",
                b.clamp_ramp
            )));
        }
        let ramp_shape = match b.clamp_ramp_shape.as_str() {
            "linear" => physskin_sim::RampShape::Linear,
            "smooth" => physskin_sim::RampShape::Smooth,
            other => {
                return Err(err(format!(
                    "bake.clamp_ramp_shape = {other:?} must be \"linear\" or \"smooth\""
                )));
            }
        };
        if f.solver.mode != "full" && f.solver.mode != "fast" {
            return Err(err(format!(
                "solver.mode = {:?} must be \"full\" or \"fast\"",
                f.solver.mode
            )));
        }
        for fmt in &f.output.formats {
            if !OUTPUT_FORMATS.contains(&fmt.as_str()) {
                return Err(err(format!(
                    "output.formats: {fmt:?} is not one of {OUTPUT_FORMATS:?}"
                )));
            }
        }
        if f.output.frames == 0 {
            return Err(err("output.frames = 0 must be at least 1".into()));
        }
        if let Some(bad) = f.output.preview_frames.iter().find(|&&p| p > f.output.frames) {
            return Err(err(format!(
                "output.preview_frames has frame {bad}, beyond output.frames = {}",
                f.output.frames
            )));
        }
        if !(16..=4096).contains(&f.output.preview_size) {
            return Err(err(format!(
                "output.preview_size = {} must lie in 16..=4096 pixels",
                f.output.preview_size
            )));
        }
        let names: Vec<String> = objects.iter().map(|o| o.name.clone()).collect();
        if let Some(d) = names.iter().enumerate().find(|(i, n)| names[..*i].contains(n)) {
            return Err(err(format!("two objects are named {:?}; names must be unique", d.1)));
        }
        check_effects(&f.effects, &names).map_err(err)?;
        let mut output = f.output;
        output.dir = if output.dir.as_os_str().is_empty() {
            let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned());
            Path::new("runs").join(stem.filter(|s| is_plain_file_name(s)).unwrap_or("scene".into()))
        } else if untrusted {
            resolve_output(path, "output.dir", &output.dir).map_err(err)?
        } else {
            resolve_input(path, &output.dir)
        };
        let mut obstacles = f.effects.obstacles;
        for o in &mut obstacles {
            o.mesh = o.mesh.as_ref().map(|m| resolve_input(path, m));
        }
        Ok(Scene {
            path: path.to_path_buf(),
            output,
            solver: f.solver,
            bake: BakeSettings {
                cubature_points: f.bake.cubature_points,
                interior_resolution: f.bake.interior_resolution,
                max_contact_points: f.bake.max_contact_points,
                field_lattice: f.bake.field_lattice,
                cubature_moments: f.bake.cubature_moments,
                polynomial_degree: f.bake.polynomial_degree,
                learned_columns: f.bake.basis == "learned",
                clamp_ramp: physskin_sim::ClampRamp {
                    length: f.bake.clamp_ramp,
                    shape: ramp_shape,
                },
            },
            objects,
            gravity: f.effects.gravity,
            floor: f.effects.floor,
            pins: f.effects.pins,
            obstacles,
            contact: f.effects.contact,
            damping: f.effects.damping,
            forces: f.effects.forces,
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
        assert_eq!(s.floor.as_ref().unwrap().stiffness, 3e3);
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
            (OK.replace("[effects.floor]", "[[effects.pins]]\nkind = \"spring\""), "effects.pins[0] needs exactly one region"),
            (
                OK.replace("[effects.floor]", "[[effects.pins]]\nsphere = { center = [0.0, 0.0, 0.0], radius = 0.1 }\nstiffness = 1e4"),
                "effects.pins[0].stiffness = 10000 applies to a spring only",
            ),
            (
                OK.replace("[effects.floor]", "[[effects.pins]]\nsphere = { center = [0.0, 0.0, 0.0], radius = 0.1 }\nkind = \"glue\""),
                "effects.pins[0].kind = \"glue\"",
            ),
            (
                OK.replace("[effects.floor]", "[[effects.pins]]\nsphere = { center = [0.0, 0.0, 0.0], radius = 0.1 }\nkind = \"spring\"\nstiffness = -2.0"),
                "effects.pins[0].stiffness = -2",
            ),
            (OK.replace("[output]", "[bake]\npolynomial_degree = 7\n[output]"), "bake.polynomial_degree = 7"),
            (OK.replace("[output]", "[bake]\nbasis = \"fourier\"\n[output]"), "bake.basis"),
            (OK.replace("[output]", "[bake]\nbasis = \"polynomial\"\npolynomial_degree = 0\n[output]"), "bake.basis = \"polynomial\" needs"),
            (OK.replace("[output]", "[bake]\nclamp_ramp = 0.0\n[output]"), "bake.clamp_ramp = 0"),
            (OK.replace("[output]", "[bake]\ncubature_moments = 5\n[output]"), "bake.cubature_moments = 5"),
            (OK.replace("[output]", "[bake]\nclamp_ramp_shape = \"cubic\"\n[output]"), "bake.clamp_ramp_shape"),
            (
                OK.replace("[effects.floor]", "[[effects.pins]]\nobject = \"nope\"\nsphere = { center = [0.0, 0.0, 0.0], radius = 0.1 }"),
                "effects.pins[0].object = \"nope\"",
            ),
            (OK.replace("[effects.floor]", "[[effects.obstacles]]\nshape = \"cone\""), "effects.obstacles[0].shape"),
            (OK.replace("[effects.floor]", "[[effects.obstacles]]\nshape = \"sphere\"\nradius = -1.0"), "effects.obstacles[0].radius"),
            (OK.replace("[effects.floor]", "[effects.contact]"), "effects.contact needs at least two"),
            (OK.replace("[effects.floor]", "[effects.floor]\nfriction = -0.1"), "effects.floor.friction"),
            (OK.replace("[effects.floor]", "[[effects.forces]]\nkind = \"magnet\""), "effects.forces[0].kind"),
            (OK.replace("[effects.floor]", "[effects.damping]\nmass = -1.0"), "effects.damping"),
            (OK.replace("[output]", "[solver]\nmode = \"turbo\"\n[output]"), "solver.mode"),
            (OK.replace("frames = 10", "frames = 10\nformats = [\"fbx\"]"), "output.formats"),
            (OK.replace("frames = 10", "frames = 10\npreview_frames = [11]"), "output.preview_frames"),
            (
                OK.replace("[effects.floor]", "[[effects.pins]]\nbox_fraction = { min = [0.0, 0.0, 0.0], max = [0.1, 1.0, 1.0] }\nkeyframes = [{ time = 1.0 }, { time = 0.5 }]"),
                "effects.pins[0].keyframes[1].time",
            ),
            (
                OK.replace("model = \"m.psk\"", "model = \"m.psk\"\nregions = [{ box_fraction = { min = [0.0, 0.0, 0.0], max = [1.0, 1.0, 1.0] }, poisson_ratio = 0.7 }]"),
                "objects[0].regions[0].poisson_ratio",
            ),
        ];
        for (text, needle) in cases {
            let e = Scene::from_toml(&text, Path::new("s.toml")).unwrap_err().to_string();
            assert!(e.contains("s.toml") && e.contains(needle), "{needle}: {e}");
        }
    }
}
