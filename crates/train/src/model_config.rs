//! The `[model]` section shared by pre-training and training configs: a preset plus
//! optional per-field overrides in `[model.encoder]` / `[model.decoder]`, and, for
//! training, `encoder_run`: the pre-training run whose frozen encoder is used (its sizes
//! are taken from that run; overrides that disagree are refused).

use std::path::{Path, PathBuf};

use physskin_model::{DecoderConfig, EncoderConfig, LatentQueries, SkinningFieldConfig};
use serde::{Deserialize, Serialize};

use crate::TrainError;

/// A resolved `[model]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSection {
    /// Pre-training run directory holding `config.toml` and `encoder.bpk` (training only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub encoder_run: Option<PathBuf>,
    /// An exported model to start from (fine-tuning, `physskin refine`): its frozen encoder
    /// replaces `encoder_run`, its decoder is the step-0 weights, its sizes are the run's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init_from: Option<PathBuf>,
    /// Encoder sizes.
    pub encoder: EncoderConfig,
    /// Decoder sizes.
    pub decoder: DecoderConfig,
}

impl ModelSection {
    /// The network's sizes.
    pub fn field(&self) -> SkinningFieldConfig {
        SkinningFieldConfig { encoder: self.encoder.clone(), decoder: self.decoder.clone() }
    }
}

macro_rules! apply {
    ($src:expr, $dst:expr, $($f:ident),*) => { $(if let Some(v) = $src.$f.clone() { $dst.$f = v; })* };
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct EncoderFile {
    input_points: Option<usize>,
    fourier_frequencies: Option<usize>,
    latents: Option<usize>,
    width: Option<usize>,
    heads: Option<usize>,
    layers: Option<usize>,
    queries: Option<LatentQueries>,
    locality: Option<Vec<f64>>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct DecoderFile {
    handles: Option<usize>,
    handle_tokens: Option<usize>,
    fourier_frequencies: Option<usize>,
    width: Option<usize>,
    heads: Option<usize>,
    ffn_ratio: Option<usize>,
    ffn_activation: Option<physskin_model::FfnActivation>,
    mlp: Option<Vec<usize>>,
    oni: Option<bool>,
    oni_iterations: Option<usize>,
    per_object: Option<physskin_model::PerObjectConfig>,
}

impl EncoderFile {
    /// Writes the given overrides into `cfg`.
    fn apply(&self, cfg: &mut EncoderConfig) {
        apply!(
            self,
            cfg,
            input_points,
            fourier_frequencies,
            latents,
            width,
            heads,
            layers,
            queries,
            locality
        );
    }
}

impl DecoderFile {
    /// Writes the given overrides into `cfg`.
    fn apply(&self, cfg: &mut DecoderConfig) {
        apply!(
            self,
            cfg,
            handles,
            handle_tokens,
            fourier_frequencies,
            width,
            heads,
            ffn_ratio,
            ffn_activation,
            mlp,
            oni,
            oni_iterations
        );
        if let Some(p) = &self.per_object {
            cfg.per_object = Some(p.clone());
        }
    }
}

/// How the paths inside a config are taken (the rules are `physskin_geom::io::paths`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum PathMode {
    /// A config file, which may come from anyone: inputs from the file's folder, outputs
    /// must stay below it.
    File,
    /// Text built by the caller's code: inputs from `path`'s folder, outputs as given.
    Code,
    /// A run's own resolved `config.toml`: paths were resolved when it was written. Only
    /// read to compare or to find inputs; nothing is written where it says.
    Resolved,
}

impl PathMode {
    /// An input path named in `file`, or `default` (from the working directory) when the
    /// key was absent (left empty by serde's default).
    pub(crate) fn input(self, file: &Path, named: &Path, default: &str) -> PathBuf {
        match self {
            _ if named.as_os_str().is_empty() => PathBuf::from(default),
            PathMode::Resolved => named.to_path_buf(),
            PathMode::File | PathMode::Code => physskin_geom::io::paths::resolve_input(file, named),
        }
    }

    /// An output directory named in `file` under `key`, or `default` when absent.
    pub(crate) fn output(
        self,
        file: &Path,
        key: &str,
        named: &Path,
        default: &str,
    ) -> Result<PathBuf, TrainError> {
        match self {
            PathMode::File if !named.as_os_str().is_empty() => {
                physskin_geom::io::paths::resolve_output(file, key, named).map_err(|reason| {
                    TrainError::Config { path: file.to_path_buf(), message: reason }
                })
            }
            _ => Ok(self.input(file, named, default)),
        }
    }
}

/// Reads a config file's text, naming it when it cannot be read.
pub(crate) fn read_config(path: &Path) -> Result<String, TrainError> {
    std::fs::read_to_string(path).map_err(|e| TrainError::Config {
        path: path.to_path_buf(),
        message: format!("cannot read the config: {e}"),
    })
}

/// `[model]` as written in a file.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub(crate) struct ModelFile {
    preset: Option<String>,
    encoder_run: Option<PathBuf>,
    init_from: Option<PathBuf>,
    encoder: EncoderFile,
    decoder: DecoderFile,
}

impl ModelFile {
    /// Resolves the preset, the overrides and (when given) the pre-trained encoder's sizes.
    /// `path` names the config in errors.
    pub(crate) fn resolve(self, path: &Path, mode: PathMode) -> Result<ModelSection, TrainError> {
        if let Some(init) = self.init_from.as_ref().map(|i| mode.input(path, i, "")) {
            return self.resolve_from_export(path, init);
        }
        let preset = self.preset.as_deref().unwrap_or("tiny");
        let mut field = SkinningFieldConfig::preset(preset).ok_or_else(|| TrainError::Value {
            path: path.into(),
            key: "model.preset".into(),
            value: format!("{preset:?}"),
            reason: "known presets: \"tiny\", \"small\", \"paper\"".into(),
        })?;
        self.decoder.apply(&mut field.decoder);
        let encoder_run = self.encoder_run.as_ref().map(|r| mode.input(path, r, ""));
        if let Some(run) = &encoder_run {
            let pre = crate::PretrainConfig::from_run(run).map_err(|e| TrainError::Value {
                path: path.into(),
                key: "model.encoder_run".into(),
                value: run.display().to_string(),
                reason: format!(
                    "not a readable pre-training run ({e}); run `physskin pretrain` first"
                ),
            })?;
            let mut mine = pre.model.encoder.clone();
            self.encoder.apply(&mut mine);
            if mine != pre.model.encoder {
                return Err(TrainError::Value {
                    path: path.into(),
                    key: "model.encoder".into(),
                    value: format!("{mine:?}"),
                    reason: format!(
                        "differs from the pre-trained encoder in {}: {:?}",
                        run.display(),
                        pre.model.encoder
                    ),
                });
            }
            field.encoder = pre.model.encoder;
        } else {
            self.encoder.apply(&mut field.encoder);
        }
        field.check().map_err(|reason| TrainError::Value {
            path: path.into(),
            key: "model".into(),
            value: preset.into(),
            reason,
        })?;
        Ok(ModelSection {
            encoder_run,
            init_from: None,
            encoder: field.encoder,
            decoder: field.decoder,
        })
    }

    /// `[model]` with `init_from`: the sizes are the exported model's; a preset, an
    /// `encoder_run` or an override that disagrees with it is refused by key.
    fn resolve_from_export(self, path: &Path, init: PathBuf) -> Result<ModelSection, TrainError> {
        let bad = |key: &str, value: String, reason: String| TrainError::Value {
            path: path.into(),
            key: key.into(),
            value,
            reason,
        };
        let header = crate::export::read_export(&init)
            .map_err(|e| bad("model.init_from", init.display().to_string(), e.to_string()))?
            .0;
        if let Some(p) = &self.preset {
            return Err(bad(
                "model.preset",
                format!("{p:?}"),
                "with model.init_from the sizes are that model's; leave the preset out".into(),
            ));
        }
        if let Some(run) = &self.encoder_run {
            return Err(bad(
                "model.encoder_run",
                run.display().to_string(),
                "model.init_from brings its own encoder; give one of the two".into(),
            ));
        }
        let mut field = header.model.clone();
        self.encoder.apply(&mut field.encoder);
        self.decoder.apply(&mut field.decoder);
        if field != header.model {
            return Err(bad(
                "model",
                format!("{field:?}"),
                format!("differs from the sizes of {}: {:?}", init.display(), header.model),
            ));
        }
        Ok(ModelSection {
            encoder_run: None,
            init_from: Some(init),
            encoder: field.encoder,
            decoder: field.decoder,
        })
    }
}
