use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::prelude::*;
use burn::store::ModuleRecord;
use burn::tensor::Bytes;
use physskin_model::{ExportHeader, SkinningField, decode_export};

use crate::RuntimeError;
use crate::error::io_err;

/// An exported model loaded for inference on one device.
#[derive(Debug)]
pub struct LoadedModel {
    /// The file it came from.
    pub path: PathBuf,
    /// Its header (sizes, weight convention, provenance).
    pub header: ExportHeader,
    /// The network.
    pub field: SkinningField,
    /// Where it runs.
    pub device: Device,
}

impl LoadedModel {
    /// Reads and checks an exported model and loads it onto `device`.
    pub fn load(path: &Path, device: &Device) -> Result<LoadedModel, RuntimeError> {
        let bytes = std::fs::read(path).map_err(io_err(path))?;
        let err = |message: String| RuntimeError::Model { path: path.to_path_buf(), message };
        let (header, weights) = decode_export(&bytes).map_err(|e| err(e.to_string()))?;
        let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(weights.to_vec()))
            .map_err(|e| err(format!("the weights section is not a burnpack record: {e}")))?;
        let field = SkinningField::init(&header.model, device)
            .try_load_record(record)
            .map_err(|e| err(format!("the weights do not fit the header's model sizes: {e}")))?;
        Ok(LoadedModel { path: path.to_path_buf(), header, field, device: device.clone() })
    }
}
