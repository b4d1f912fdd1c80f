//! Scene files. Read into private file structs with serde defaults and
//! `deny_unknown_fields` (unknown keys are errors that list the allowed ones), overridden
//! by [`SceneOverrides`], validated with dotted key paths, then resolved into [`Scene`]. An
//! effect is present exactly when its table is: `[effects.gravity]`, `[effects.floor]`,
//! `[[effects.pins]]`, `[[effects.obstacles]]`, `[effects.contact]`, `[effects.damping]`,
//! `[[effects.forces]]` (see [`crate::effects`]).
//!
//! Paths follow `physskin_geom::io::paths`: inputs (object sources, models, obstacle meshes)
//! are taken from the scene file's folder; `output.dir` must stay below it (no `..`, not
//! absolute) and defaults to `runs/<scene file name>` in the working directory.

mod bake;
mod object;
mod output;
mod overrides;
mod path;
mod solver;

pub use object::{Anchor, ObjectScene, ObjectSource, RegionScene};
pub use output::{OUTPUT_FORMATS, OutputFormat, OutputScene};
pub use overrides::SceneOverrides;

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::effects::EffectsFile;
use crate::{
    BakeSettings, ContactScene, DampingScene, FloorScene, ForceScene, GravityScene, ObstacleScene,
    PinScene, RuntimeError,
};
use bake::BakeFile;
use object::ObjectFile;
use output::OutputFile;
use solver::SolverFile;

/// A scene file as written.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct SceneFile {
    output: OutputFile,
    solver: SolverFile,
    bake: BakeFile,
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
    /// `[solver]`: the simulator's settings (those the file cannot name at their defaults).
    pub solver: physskin_sim::SolverParams,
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
        Self::from_file_with(path, &SceneOverrides::default())
    }

    /// [`Scene::from_file`] with the command line's `overrides` written into the file
    /// before it is checked, so they are checked like the file's values and supply keys it
    /// leaves out.
    pub fn from_file_with(path: &Path, overrides: &SceneOverrides) -> Result<Scene, RuntimeError> {
        let text = std::fs::read_to_string(path).map_err(|e| RuntimeError::Scene {
            path: path.into(),
            message: format!("cannot read the scene: {e}"),
        })?;
        Self::parse(&text, path, true, overrides)
    }

    /// Parses scene TOML written by the caller's own code; `path` names the source in
    /// errors and is the folder relative paths are taken from. Unlike [`Scene::from_file`],
    /// `output.dir` is taken as given.
    pub fn from_toml(text: &str, path: &Path) -> Result<Scene, RuntimeError> {
        Self::from_toml_with(text, path, &SceneOverrides::default())
    }

    /// [`Scene::from_toml`] with `overrides` written in before the checks, as
    /// [`Scene::from_file_with`] does.
    pub fn from_toml_with(
        text: &str,
        path: &Path,
        overrides: &SceneOverrides,
    ) -> Result<Scene, RuntimeError> {
        Self::parse(text, path, false, overrides)
    }

    fn parse(
        text: &str,
        path: &Path,
        untrusted: bool,
        overrides: &SceneOverrides,
    ) -> Result<Scene, RuntimeError> {
        let err = |message: String| RuntimeError::Scene { path: path.into(), message };
        let mut f: SceneFile = toml::from_str(text).map_err(|e| err(e.to_string()))?;
        overrides.apply(&mut f);
        f.resolve(path, untrusted).map_err(err)
    }
}

impl SceneFile {
    /// Checks every table, in file order of importance (objects, solver, bake, output,
    /// effects), and resolves the scene file `path`.
    fn resolve(self, path: &Path, untrusted: bool) -> Result<Scene, String> {
        if self.objects.is_empty() {
            return Err("the scene has no [[objects]]; add one with `mesh = \"file.obj\"` or `procedural = { kind = \"box\", dims = [0.4, 0.4, 0.4] }`".into());
        }
        let objects = self
            .objects
            .into_iter()
            .enumerate()
            .map(|(i, o)| o.resolve(i, path))
            .collect::<Result<Vec<_>, _>>()?;
        self.solver.check_steps()?;
        let bake = self.bake.settings()?;
        let solver = self.solver.params()?;
        let formats = self.output.check()?;
        let names: Vec<String> = objects.iter().map(|o| o.name.clone()).collect();
        if let Some(d) = names.iter().enumerate().find(|(i, n)| names[..*i].contains(n)) {
            return Err(format!("two objects are named {:?}; names must be unique", d.1));
        }
        self.effects.check(&names)?;
        let e = self.effects;
        Ok(Scene {
            path: path.to_path_buf(),
            output: self.output.resolve(formats, path, untrusted)?,
            solver,
            bake,
            objects,
            gravity: e.gravity,
            floor: e.floor,
            pins: e.pins,
            obstacles: e.obstacles.into_iter().map(|o| o.resolve(path)).collect(),
            contact: e.contact,
            damping: e.damping,
            forces: e.forces,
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
            (OK.replace("[output]", "[bake]\nspectral_columns = 33\n[output]"), "bake.spectral_columns = 33"),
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

    /// A scene file `name` with `text` in a fresh folder of the temp dir.
    fn scene_file(name: &str, text: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("physskin-scene-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(format!("{name}.toml"));
        std::fs::write(&path, text).unwrap();
        path
    }

    fn shipped(name: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/scenes").join(name)
    }

    #[test]
    fn frames_override_is_checked_with_the_file() {
        // collide.toml previews frames up to 90; `--frames 30` used to fail at the end of the
        // run (after the override skipped the check) with a doubled message.
        let path = shipped("collide.toml");
        let over = SceneOverrides { frames: Some(30), ..SceneOverrides::default() };
        let s = Scene::from_file_with(&path, &over).unwrap();
        assert_eq!(s.output.frames, 30);
        assert_eq!(s.output.preview_frames, [0, 8, 12, 16, 24]);
        // Without the override the file's own values stand.
        let s = Scene::from_file(&path).unwrap();
        assert_eq!((s.output.frames, s.output.preview_frames.len()), (90, 8));
        // The file's own preview frames are still held to its own frame count.
        let text = std::fs::read_to_string(&path).unwrap().replace("frames = 90", "frames = 30");
        let e = Scene::from_toml(&text, &path).unwrap_err().to_string();
        assert!(e.contains("output.preview_frames has frame 40, beyond output.frames = 30"), "{e}");
        assert_eq!(e.matches("frame 40").count(), 1, "{e}");
    }

    #[test]
    fn zero_frames_are_refused_from_the_flag_too() {
        let over = SceneOverrides { frames: Some(0), ..SceneOverrides::default() };
        let e = Scene::from_file_with(&shipped("drop.toml"), &over).unwrap_err().to_string();
        assert!(e.contains("output.frames = 0 (given by --frames) must be at least 1"), "{e}");
        let e = Scene::from_toml(&OK.replace("frames = 10", "frames = 0"), Path::new("s.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("output.frames = 0 must be at least 1"), "{e}");
    }

    #[test]
    fn model_override_supplies_a_missing_model() {
        let path = scene_file("no_model", &OK.replace("model = \"m.psk\"", ""));
        let e = Scene::from_file(&path).unwrap_err().to_string();
        assert!(e.contains("objects[0].model is missing"), "{e}");
        let model = PathBuf::from("runs/pretrained/model.psk");
        let over = SceneOverrides { model: Some(model.clone()), ..SceneOverrides::default() };
        let s = Scene::from_file_with(&path, &over).unwrap();
        // Taken as given (the working directory's), not from the scene's folder.
        assert_eq!(s.objects[0].model, model);
    }

    #[test]
    fn object_and_out_overrides_are_taken_as_given() {
        let path = scene_file("given", OK);
        let over = SceneOverrides {
            object: Some(PathBuf::from("meshes/bunny.obj")),
            out: Some(PathBuf::from("/tmp/elsewhere")),
            ..SceneOverrides::default()
        };
        let s = Scene::from_file_with(&path, &over).unwrap();
        assert_eq!(s.objects[0].name, "bunny");
        assert_eq!(s.objects[0].source, ObjectSource::File(PathBuf::from("meshes/bunny.obj")));
        assert_eq!(s.output.dir, PathBuf::from("/tmp/elsewhere"));
        // The file itself may not name an absolute output.
        let bad = scene_file("abs", &OK.replace("frames = 10", "frames = 10\ndir = \"/tmp/x\""));
        assert!(Scene::from_file(&bad).unwrap_err().to_string().contains("output.dir"));
    }

    #[test]
    fn the_scene_holds_the_solver_params_and_format_enums() {
        let text = OK.replace(
            "[output]",
            "[solver]\nmode = \"fast\"\nrefresh_every = 5\nnewton_iterations = 3\n[output]",
        );
        let s = Scene::from_toml(&text, Path::new("s.toml")).unwrap();
        let d = physskin_sim::SolverParams::default();
        assert_eq!(s.solver.mode, physskin_sim::NewtonMode::Fast { refresh_every: 5 });
        assert_eq!(s.solver.max_newton_iterations, 3);
        assert_eq!((s.solver.armijo, s.solver.max_substep_depth), (d.armijo, d.max_substep_depth));
        assert_eq!(s.output.formats, [OutputFormat::Obj, OutputFormat::Glb, OutputFormat::Png]);
        assert!(s.output.wants("glb") && s.output.wants(OutputFormat::Glb));
        assert!(!s.output.wants("usda") && !s.output.wants(OutputFormat::Usda));
        for (f, name) in OutputFormat::ALL.iter().zip(OUTPUT_FORMATS) {
            assert_eq!((f.name(), OutputFormat::from_name(name)), (name, Some(*f)));
        }
    }
}
