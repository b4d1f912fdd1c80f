//! What a user asks the study for (the command line's flags), resolved into the config and
//! output folder the study runs with.

use std::path::{Path, PathBuf};

use anyhow::Result;
use physskin_runtime::Scene;

use super::{AccuracyConfig, DEFAULT_MODEL, ModelEntry, PerObject, SceneEntry};

/// The study as asked for: a config file or the defaults, narrowed by the flags.
#[derive(Debug, Clone, Default)]
pub struct StudyRequest {
    /// Study config file; the defaults apply without one.
    pub config: Option<PathBuf>,
    /// Study this scene file instead of the config's scenes.
    pub scene: Option<PathBuf>,
    /// Replace the scene's object with this mesh, point cloud or splat file.
    pub object: Option<PathBuf>,
    /// The small variant (the test suite's): same models, fewer knob settings.
    pub quick: bool,
    /// Measure this exported model instead of the config's list.
    pub model: Option<PathBuf>,
    /// Output folder; by default one that no committed report lives in (see
    /// [`StudyRequest::out_dir`]).
    pub out: Option<PathBuf>,
}

impl StudyRequest {
    /// `runs/accuracy`, `runs/accuracy/<scene>` with a scene, and a `quick` folder below
    /// either for the quick variant, so a user's run never overwrites the committed reports.
    pub fn out_dir(&self) -> PathBuf {
        if let Some(out) = &self.out {
            return out.clone();
        }
        let mut dir = PathBuf::from("runs/accuracy");
        if let Some(stem) = self.scene.as_deref().and_then(Path::file_stem) {
            dir.push(stem);
        }
        if self.quick {
            dir.push("quick");
        }
        dir
    }

    /// The config file (or the defaults) as read, before the flags narrow it.
    pub fn file_config(&self) -> Result<AccuracyConfig> {
        match &self.config {
            Some(p) => AccuracyConfig::from_file(p),
            None => Ok(AccuracyConfig::default()),
        }
    }

    /// The config the study runs: the file's, with `--model` (or, with no model anywhere,
    /// the scene's own or the demo's), the quick variant and the scene and object applied.
    pub fn resolve(&self) -> Result<AccuracyConfig> {
        let mut cfg = self.file_config()?;
        if let Some(m) = &self.model {
            cfg.models = vec![ModelEntry { label: model_label(m), path: m.clone(), handles: None }];
        } else if cfg.models.is_empty() {
            // No model named: a user's scene measures its own, else the demo's.
            let m = match &self.scene {
                Some(s) => Scene::from_file(s)?.objects[0].model.clone(),
                None => PathBuf::from(DEFAULT_MODEL),
            };
            cfg.models = vec![ModelEntry { label: model_label(&m), path: m, handles: None }];
        }
        if self.quick {
            // The small variant keeps the config's models and (briefly) its per-object
            // baseline.
            let per_object = cfg.per_object.map(|p| PerObject { steps: p.steps.min(20), ..p });
            cfg = AccuracyConfig {
                per_object,
                truth_tolerance: cfg.truth_tolerance,
                scene_truth_cells: cfg.scene_truth_cells,
                ..AccuracyConfig::quick(cfg.models)
            };
        }
        if let Some(s) = &self.scene {
            cfg.scenes = vec![SceneEntry::File(s.clone())];
        }
        cfg.object = self.object.clone();
        Ok(cfg)
    }
}

/// A model's row label: "pretrained/model.psk", since the run folder names the model better
/// than the file.
pub fn model_label(m: &Path) -> String {
    let name = |p: Option<&std::ffi::OsStr>| p.map(|s| s.to_string_lossy().into_owned());
    match (name(m.parent().and_then(Path::file_name)), name(m.file_name())) {
        (Some(dir), Some(file)) => format!("{dir}/{file}"),
        (_, file) => file.unwrap_or_else(|| "model".into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_quick_and_scene_runs_write_below_the_committed_reports() {
        let mut r = StudyRequest::default();
        assert_eq!(r.out_dir(), PathBuf::from("runs/accuracy"));
        r.quick = true;
        assert_eq!(r.out_dir(), PathBuf::from("runs/accuracy/quick"));
        r.scene = Some("configs/scenes/clamped_real_mesh.toml".into());
        assert_eq!(r.out_dir(), PathBuf::from("runs/accuracy/clamped_real_mesh/quick"));
        r.out = Some("elsewhere".into());
        assert_eq!(r.out_dir(), PathBuf::from("elsewhere"));
    }

    #[test]
    fn a_model_is_labelled_by_its_folder() {
        assert_eq!(model_label(Path::new("runs/pretrained/model.psk")), "pretrained/model.psk");
        assert_eq!(model_label(Path::new("model.psk")), "model.psk");
    }

    #[test]
    fn the_model_flag_replaces_the_configs_models_and_quick_keeps_them() {
        let r = StudyRequest {
            model: Some("runs/m4/model.psk".into()),
            quick: true,
            ..Default::default()
        };
        let cfg = r.resolve().unwrap();
        assert_eq!(cfg.models.len(), 1);
        assert_eq!(cfg.models[0].label, "m4/model.psk");
        let full = StudyRequest { model: r.model.clone(), ..Default::default() };
        assert!(cfg.scenes.len() <= full.resolve().unwrap().scenes.len());
    }
}
