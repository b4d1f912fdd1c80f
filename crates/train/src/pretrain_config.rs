//! The pre-training config (`physskin pretrain --config`): `[run]`, `[data]` (a prepared
//! corpus), `[model]` (the encoder to train) and `[pretrain]` (the loop and the occupancy
//! decoder), read with defaults and `deny_unknown_fields`, every value checked by key.

use std::path::{Path, PathBuf};

use physskin_model::OccupancyDecoderConfig;
use serde::{Deserialize, Serialize};

use crate::config_file::ConfigFile;
use crate::model_config::{ModelFile, PathMode};
use crate::{AdamSettings, ModelSection, RunConfig, TrainError};

/// `[data]` of pre-training: a prepared-sample directory (`physskin data prepare`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PretrainData {
    /// Directory with `index.tsv` and `.samples` files, from the config file's folder;
    /// `datasets/prepared/procedural` in the working directory when absent.
    pub prepared: PathBuf,
    /// Use at most this many training shapes (0 = all).
    pub max_shapes: usize,
}

impl Default for PretrainData {
    fn default() -> Self {
        PretrainData { prepared: PathBuf::new(), max_shapes: 0 }
    }
}

/// `[pretrain]`: the optimisation loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PretrainSettings {
    /// Optimiser steps, one shape each.
    pub steps: usize,
    /// Stop early after this many seconds (0 = no limit); the encoder is still written.
    pub time_limit_s: f64,
    /// Shapes per step (their BCEs are averaged before one backward pass).
    pub shapes_per_step: usize,
    /// Occupancy queries per shape and step.
    pub queries_per_step: usize,
    /// Peak learning rate.
    pub lr: f64,
    /// Final learning rate.
    pub lr_final: f64,
    /// Warm-up fraction of the steps.
    pub warmup_fraction: f64,
    /// Validate (IoU) every this many steps and at the end.
    pub validate_every: usize,
    /// Checkpoint every this many steps.
    pub checkpoint_every: usize,
    /// Keep this many checkpoints.
    pub keep_checkpoints: usize,
    /// Print a progress line every this many steps.
    pub log_every: usize,
    /// Map each step's shape, normals and queries by a random one of the cube's 48
    /// symmetries (labels stay exact).
    pub symmetry_augmentation: bool,
    /// Feed the encoder a fresh random subset of the surface samples each step (validation
    /// and inference read the fixed first ones).
    pub random_input_subsets: bool,
    /// `[pretrain.decoder]`: the occupancy query decoder's sizes.
    pub decoder: OccupancyDecoderConfig,
    /// `[pretrain.adam]`: Adam's constants. Defaults β = [0.9, 0.999], ε = 1e-5, what every
    /// run used before the keys existed; left out of the resolved config while they are
    /// the defaults.
    #[serde(skip_serializing_if = "AdamSettings::is_default")]
    pub adam: AdamSettings,
}

impl Default for PretrainSettings {
    fn default() -> Self {
        PretrainSettings {
            steps: 1500,
            time_limit_s: 0.0,
            shapes_per_step: 4,
            queries_per_step: 1024,
            lr: 1e-3,
            lr_final: 1e-4,
            warmup_fraction: 0.02,
            validate_every: 250,
            checkpoint_every: 500,
            keep_checkpoints: 2,
            log_every: 50,
            symmetry_augmentation: true,
            random_input_subsets: true,
            decoder: OccupancyDecoderConfig::default(),
            adam: AdamSettings::default(),
        }
    }
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct PretrainFile {
    run: RunConfig,
    data: PretrainData,
    model: ModelFile,
    pretrain: PretrainSettings,
}

/// A resolved pre-training config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PretrainConfig {
    /// `[run]`.
    pub run: RunConfig,
    /// `[data]`.
    pub data: PretrainData,
    /// `[model]` (the encoder is what is trained here).
    pub model: ModelSection,
    /// `[pretrain]`.
    pub pretrain: PretrainSettings,
}

impl PretrainConfig {
    /// Reads and validates a pre-training config file, which may come from anyone: its
    /// `run.out_dir` must stay below the file's folder.
    pub fn from_file(path: &Path) -> Result<Self, TrainError> {
        Self::read_file(path)
    }

    /// Parses TOML built by the caller's own code (`run.out_dir` taken as given); `path`
    /// names the source in errors and is the folder relative inputs are taken from.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, TrainError> {
        Self::read_toml(text, path)
    }

    /// Reads the resolved `config.toml` of a pre-training run, paths as written.
    pub fn from_run(run_dir: &Path) -> Result<Self, TrainError> {
        Self::read_run(run_dir)
    }

    /// `<out_dir>/<name>`.
    pub fn run_dir(&self) -> PathBuf {
        self.run.out_dir.join(&self.run.name)
    }
}

impl ConfigFile for PretrainConfig {
    fn parse(text: &str, path: &Path, mode: PathMode) -> Result<Self, TrainError> {
        let f: PretrainFile = toml::from_str(text)
            .map_err(|e| TrainError::Config { path: path.into(), message: e.to_string() })?;
        let mut model = f.model.resolve(path, mode)?;
        model.encoder_run = None;
        let mut run = f.run;
        run.out_dir = mode.output(path, "run.out_dir", &run.out_dir, "runs")?;
        let mut data = f.data;
        data.prepared = mode.input(path, &data.prepared, "datasets/prepared/procedural");
        let c = PretrainConfig { run, data, model, pretrain: f.pretrain };
        let p = &c.pretrain;
        let bad = |key: &str, v: String, why: &str| {
            Err(TrainError::Value {
                path: path.into(),
                key: key.into(),
                value: v,
                reason: why.into(),
            })
        };
        for (k, v) in [
            ("pretrain.steps", p.steps),
            ("pretrain.queries_per_step", p.queries_per_step),
            ("pretrain.shapes_per_step", p.shapes_per_step),
            ("pretrain.validate_every", p.validate_every),
            ("pretrain.checkpoint_every", p.checkpoint_every),
            ("pretrain.log_every", p.log_every),
        ] {
            if v == 0 {
                return bad(k, "0".into(), "must be at least 1");
            }
        }
        for (k, v) in [("pretrain.lr", p.lr), ("pretrain.lr_final", p.lr_final)] {
            if !(v > 0.0 && v.is_finite()) {
                return bad(k, v.to_string(), "must be a positive finite number");
            }
        }
        if !(0.0..1.0).contains(&p.warmup_fraction) {
            return bad(
                "pretrain.warmup_fraction",
                p.warmup_fraction.to_string(),
                "must lie in [0, 1)",
            );
        }
        p.adam.check(path, "pretrain.adam")?;
        p.decoder
            .check(&c.model.encoder)
            .map_err(|message| TrainError::Config { path: path.into(), message })?;
        if !physskin_geom::io::paths::is_plain_file_name(&c.run.name) {
            return bad("run.name", format!("{:?}", c.run.name), "must be a non-empty file name");
        }
        Ok(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positioned_decoder_settings_that_cannot_work_are_named() {
        let parse = |extra: &str| {
            let text = format!("[model]\npreset = \"tiny\"\n{extra}");
            PretrainConfig::from_toml(&text, Path::new("pretrain.toml"))
                .map(|_| ())
                .map_err(|e| e.to_string())
        };
        parse("[pretrain.decoder]\nlocality = [0.2, 0.4, 0.0, 0.0]\nlocal_quadrics = 8").unwrap();
        let err = parse("[pretrain.decoder]\nlocality = [0.2, 0.0]").unwrap_err();
        assert!(err.contains("pretrain.decoder.locality") && err.contains("heads = 4"), "{err}");
        let err = parse("[pretrain.decoder]\nquadric_radius = -1.0").unwrap_err();
        assert!(err.contains("pretrain.decoder.quadric_radius"), "{err}");
        let err =
            parse("[model.encoder]\nqueries = \"learned\"\n[pretrain.decoder]\nlocal_quadrics = 8")
                .unwrap_err();
        assert!(err.contains("fps"), "{err}");
        let err = parse("[model.encoder]\nlocality = [0.1]").unwrap_err();
        assert!(err.contains("model.encoder.locality"), "{err}");
    }

    #[test]
    fn adam_keys_are_read_and_checked_by_key() {
        let parse = |extra: &str| {
            PretrainConfig::from_toml(
                &format!("[model]\npreset = \"tiny\"\n[pretrain.adam]\n{extra}"),
                Path::new("p.toml"),
            )
        };
        assert_eq!(parse("").unwrap().pretrain.adam, AdamSettings::default());
        assert_eq!(parse("epsilon = 1e-7").unwrap().pretrain.adam.epsilon, 1e-7);
        let err = parse("betas = [0.9, 1.5]").unwrap_err().to_string();
        assert!(err.contains("pretrain.adam.betas[1]"), "{err}");
        let err = parse("epsilon = -1.0").unwrap_err().to_string();
        assert!(err.contains("pretrain.adam.epsilon"), "{err}");
    }
}
