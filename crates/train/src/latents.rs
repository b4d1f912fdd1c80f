//! The frozen encoder and its on-disk latent cache (PAPER.md §2): latents are computed
//! once per shape and stored under `<encoder run>/latents/<shape key>_<encoder hash>.lat`,
//! so training never runs the encoder twice on one shape, across runs too.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::prelude::*;
use burn::store::ModuleRecord;
use burn::tensor::{Bytes, TensorData};
use physskin_geom::fnv1a;
use physskin_model::{EncoderConfig, EncoderInput, ShapeEncoder};

use crate::error::io_err;
use crate::{TrainError, TrainingShape};

const MAGIC: &[u8; 8] = b"PSLATENT";

/// A pre-trained encoder on an inference device, with its latent cache.
pub struct FrozenEncoder {
    encoder: ShapeEncoder,
    config: EncoderConfig,
    /// FNV-1a of `encoder.bpk`.
    pub hash: u64,
    cache: PathBuf,
    device: Device,
}

impl FrozenEncoder {
    /// Loads `<run>/encoder.bpk` onto `device` (no autodiff needed).
    pub fn load(run: &Path, config: &EncoderConfig, device: &Device) -> Result<Self, TrainError> {
        let path = run.join("encoder.bpk");
        let bytes = std::fs::read(&path).map_err(io_err(&path))?;
        let hash = fnv1a(&bytes);
        let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(bytes)).map_err(|e| {
            TrainError::Checkpoint {
                path: path.clone(),
                message: format!("not a burnpack record: {e}"),
            }
        })?;
        let encoder = ShapeEncoder::init(config, device).try_load_record(record).map_err(|e| {
            TrainError::Checkpoint {
                path: path.clone(),
                message: format!("does not match model.encoder: {e}"),
            }
        })?;
        Ok(FrozenEncoder {
            encoder,
            config: config.clone(),
            hash,
            cache: run.join("latents"),
            device: device.clone(),
        })
    }

    /// The frozen encoder run `config` trains against: its `model.encoder_run`'s, or that
    /// of its `model.init_from` model, whose latents are then cached in the run directory.
    /// `config_path` names the config in errors.
    pub fn of_run(
        config: &crate::TrainConfig,
        config_path: &Path,
        device: &Device,
    ) -> Result<Self, TrainError> {
        match (&config.model.init_from, &config.model.encoder_run) {
            (Some(init), _) => {
                let (header, field, hash) = crate::export::load_export_field(init, device)?;
                Ok(FrozenEncoder {
                    encoder: field.encoder,
                    config: header.model.encoder,
                    hash,
                    cache: config.run_dir().join("latents"),
                    device: device.clone(),
                })
            }
            (None, Some(run)) => FrozenEncoder::load(run, &config.model.encoder, device),
            (None, None) => Err(TrainError::Value {
                path: config_path.to_path_buf(),
                key: "model.encoder_run".into(),
                value: "(missing)".into(),
                reason: "training needs a pre-trained encoder run (or model.init_from)".into(),
            }),
        }
    }

    /// The encoder module (for export).
    pub fn module(&self) -> &ShapeEncoder {
        &self.encoder
    }

    /// Latents of `shape` as `(values, [1, K, width])`, from the cache when present.
    pub fn latents(&self, shape: &TrainingShape) -> Result<(Vec<f32>, [usize; 3]), TrainError> {
        let file = self.cache.join(format!("{:016x}_{:016x}.lat", shape.sample_key, self.hash));
        let dims = [1, self.config.latents, self.config.width];
        let n = dims.iter().product::<usize>();
        if let Ok(bytes) = std::fs::read(&file)
            && bytes.len() == 8 + 4 * n
            && &bytes[..8] == MAGIC
        {
            let v = bytes[8..]
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            return Ok((v, dims));
        }
        let latents = self.encoder.forward(EncoderInput::from_samples(
            &shape.samples,
            &self.config,
            &self.device,
        ));
        let v: Vec<f32> =
            latents.into_data().convert::<f32>().try_into_vec::<f32>().map_err(|e| {
                TrainError::Checkpoint { path: file.clone(), message: format!("{e:?}") }
            })?;
        std::fs::create_dir_all(&self.cache).map_err(io_err(&self.cache))?;
        let mut bytes = MAGIC.to_vec();
        v.iter().for_each(|x| bytes.extend(x.to_le_bytes()));
        // A name of this process's own: the ranks of a data-parallel run share the cache
        // and may write the same shape's latents at once (the rename is atomic, and every
        // writer writes the same bytes).
        let tmp = file.with_extension(format!("{}.tmp", std::process::id()));
        std::fs::write(&tmp, bytes).map_err(io_err(&tmp))?;
        std::fs::rename(&tmp, &file).map_err(io_err(&file))?;
        Ok((v, dims))
    }
}

/// Latent values as a tensor on `device`.
pub fn latents_tensor(values: &(Vec<f32>, [usize; 3]), device: &Device) -> Tensor<3> {
    Tensor::from_data(TensorData::new(values.0.clone(), values.1), device)
}
