//! `physskin export`: turns a run's newest checkpoint into the runtime's exported-model
//! container (see `physskin_model::encode_export`), after checking that the weights load
//! into the run's architecture.

use std::path::Path;

use burn::module::Module;
use burn::prelude::*;
use burn::store::ModuleRecord;
use burn::tensor::Bytes;
use physskin_model::{
    ExportHeader, Provenance, SkinningDecoder, SkinningField, WeightConvention, decode_export,
    encode_export,
};

use crate::checkpoint::read_checkpoint;
use crate::error::io_err;
use crate::{FrozenEncoder, TrainConfig, TrainError, latest_checkpoint};

/// An exported model's header and weight bytes (`model.init_from`), damage named.
pub fn read_export(path: &Path) -> Result<(ExportHeader, Vec<u8>), TrainError> {
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    let (header, weights) = decode_export(&bytes)
        .map_err(|e| TrainError::Checkpoint { path: path.into(), message: e.to_string() })?;
    Ok((header, weights.to_vec()))
}

/// Rewrites exported model `path` (atomically) so the runtime orthonormalises its columns
/// (`weights.orthonormalization_points`): the weights are unchanged, so the subspace is the
/// same span and only its basis becomes orthonormal. Refused for raw (unnormalised)
/// columns, whose scale the runtime keeps as trained.
pub fn set_orthonormalized(path: &Path) -> Result<ExportHeader, TrainError> {
    let (mut header, weights) = read_export(path)?;
    if !header.weights.normalize_columns {
        return Err(TrainError::Checkpoint {
            path: path.into(),
            message: "its columns are not normalised (trained with loss.normalize_columns = false), so they cannot be orthonormalised without changing their scale".into(),
        });
    }
    header.weights.orthonormalization_points = ORTHONORMALIZATION_POINTS;
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, encode_export(&header, &weights)).map_err(io_err(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io_err(path))?;
    Ok(header)
}

/// The header and whole field of an exported model on `device`, and the FNV-1a of its
/// weights.
pub(crate) fn load_export_field(
    path: &Path,
    device: &Device,
) -> Result<(ExportHeader, SkinningField, u64), TrainError> {
    let (header, weights) = read_export(path)?;
    let hash = physskin_geom::fnv1a(&weights);
    let bad = |message: String| TrainError::Checkpoint { path: path.into(), message };
    let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(weights))
        .map_err(|e| bad(format!("the weights section is not a burnpack record: {e}")))?;
    let field = SkinningField::init(&header.model, device)
        .try_load_record(record)
        .map_err(|e| bad(format!("the weights do not fit the header's model sizes: {e}")))?;
    Ok((header, field, hash))
}

/// Exports the newest checkpoint of `run_dir` to `out` (written atomically). `device` is
/// used only to verify that the weights load. Returns the header written.
pub fn export_run(run_dir: &Path, out: &Path, device: &Device) -> Result<ExportHeader, TrainError> {
    let (_, dir) = latest_checkpoint(run_dir)?;
    export_checkpoint(run_dir, &dir, out, device)
}

/// Exports the run's best checkpoint (`checkpoints/best`, by `train.best_metric`).
pub fn export_best(
    run_dir: &Path,
    out: &Path,
    device: &Device,
) -> Result<ExportHeader, TrainError> {
    let (_, dir) = crate::best_checkpoint(run_dir).ok_or_else(|| TrainError::Checkpoint {
        path: run_dir.join("checkpoints/best"),
        message: "no best checkpoint: the run has no validation shapes or has not reached its first checkpoint; export the newest instead (without --best)".into(),
    })?;
    export_checkpoint(run_dir, &dir, out, device)
}

/// Exports checkpoint directory `dir` of run `run_dir`.
fn export_checkpoint(
    run_dir: &Path,
    dir: &Path,
    out: &Path,
    device: &Device,
) -> Result<ExportHeader, TrainError> {
    let config = TrainConfig::from_run(run_dir)?;
    let ckpt = read_checkpoint(dir)?;
    let steps_done = ckpt.steps_done;
    let model_path = dir.join("model.bpk");
    let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(ckpt.model)).map_err(|e| {
        TrainError::Checkpoint {
            path: model_path.clone(),
            message: format!("not a readable burnpack record: {e}"),
        }
    })?;
    let decoder = SkinningDecoder::init(&config.model.decoder, config.model.encoder.width, device)
        .try_load_record(record)
        .map_err(|e| TrainError::Checkpoint {
            path: model_path.clone(),
            message: format!("does not match the run's [model.decoder] config: {e}"),
        })?;
    let config_path = run_dir.join("config.toml");
    let encoder = FrozenEncoder::of_run(&config, &config_path, device)?.module().clone();
    let field = SkinningField { encoder, decoder };
    let bytes = field.into_record().into_bytes().map_err(|e| TrainError::Checkpoint {
        path: run_dir.into(),
        message: format!("cannot serialise the model: {e}"),
    })?;
    let training_shapes = count_shapes(&config);
    let header = ExportHeader {
        model: config.model.field(),
        weights: WeightConvention {
            normalize_columns: config.loss.normalize_columns,
            normalization_points: config.train.points_per_step,
            encoder_points: config.model.encoder.input_points,
            fd_step: config.loss.fd_step,
            orthonormalization_points: if config.loss.orthonormalize_columns {
                ORTHONORMALIZATION_POINTS
            } else {
                0
            },
        },
        provenance: Provenance {
            run: config.run.name.clone(),
            step: steps_done,
            training_shapes,
            physskin_version: env!("CARGO_PKG_VERSION").into(),
        },
        nested_handles: config.train.nested_handles.clone(),
    };
    let container = encode_export(&header, &bytes);
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(io_err(parent))?;
    }
    let tmp = out.with_extension("tmp");
    std::fs::write(&tmp, container).map_err(io_err(&tmp))?;
    std::fs::rename(&tmp, out).map_err(io_err(out))?;
    Ok(header)
}

/// The points a runtime orthonormalises an orthonormalised model's columns over: at 20,000
/// the Gram's sampling error (≈ 1/N in Ω_orth) is that of the paper's 20,000-point metric
/// protocol, where training's 500 points would leave Ω_orth ≈ 0.2 × 1e-2 on fresh points.
pub const ORTHONORMALIZATION_POINTS: usize = 20_000;

/// Shapes the run trained on (the data directory may have changed since; best effort).
fn count_shapes(config: &TrainConfig) -> usize {
    if !config.data.shape.as_os_str().is_empty() {
        return 1;
    }
    if config.data.manifest_split {
        return crate::dataset::manifest_split(&config.data.dir).map_or(0, |(t, _)| {
            if config.data.max_shapes > 0 { t.len().min(config.data.max_shapes) } else { t.len() }
        });
    }
    let n = std::fs::read_dir(&config.data.dir)
        .map(|d| {
            d.filter_map(|e| e.ok()).filter(|e| crate::dataset::is_mesh_file(&e.path())).count()
        })
        .unwrap_or(0);
    let n = if config.data.max_shapes > 0 { n.min(config.data.max_shapes) } else { n };
    n.saturating_sub(config.data.validation_shapes)
}
