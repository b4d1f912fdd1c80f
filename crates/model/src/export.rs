//! The exported-model container: the contract between `train` (writer) and `runtime`
//! (reader). Layout, all integers little-endian:
//!
//! ```text
//! b"PHYSSKIN" | u32 format version | u64 n | n bytes JSON header | u64 p | p bytes burnpack
//! weights | u32 CRC-32 of everything before it
//! ```
//!
//! The header says what a reader needs to rebuild the network and to reproduce the weights
//! the trainer saw: the model sizes, how columns are normalised and over which point set,
//! the finite-difference step for ∇W, and where the model came from.

use serde::{Deserialize, Serialize};

use crate::SkinningFieldConfig;

/// The container version this build writes and reads.
pub const EXPORT_FORMAT_VERSION: u32 = 1;
const MAGIC: &[u8; 8] = b"PHYSSKIN";

/// How W is produced from the raw network output, so the runtime sees what training saw.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WeightConvention {
    /// Whether each learned column is divided by its ℓ2 norm (PAPER.md §2).
    pub normalize_columns: bool,
    /// The norms are taken over this many points, drawn as in training: half from the
    /// surface samples, half from the interior samples, with a fixed seed. Also sets the
    /// rigid column's value 1/√n.
    pub normalization_points: usize,
    /// Surface samples (with normals) fed to the encoder.
    pub encoder_points: usize,
    /// Central finite-difference step for ∇W, in normalised units.
    pub fd_step: f64,
    /// Orthonormalised columns (`loss.orthonormalize_columns`): 0 = not; else the learned
    /// columns are mixed by the upper-triangular map (Gram–Schmidt in column order, so every
    /// prefix keeps its span) that makes them orthonormal over this many points, drawn like
    /// the normalisation set, with the Gram scaled to `normalization_points` rows as in
    /// training. The span, and so the physics, is the raw columns'; only the basis changes.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub orthonormalization_points: usize,
}

fn is_zero(v: &usize) -> bool {
    *v == 0
}

/// Where an exported model came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// Training run name.
    pub run: String,
    /// Optimiser steps taken.
    pub step: usize,
    /// Shapes in the training split.
    pub training_shapes: usize,
    /// physskin version that wrote the file.
    pub physskin_version: String,
}

/// The JSON header of an exported model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExportHeader {
    /// Network sizes; the weights only load into this architecture.
    pub model: SkinningFieldConfig,
    /// How to turn network output into W.
    pub weights: WeightConvention,
    /// Origin of the file.
    pub provenance: Provenance,
    /// Nested handles: the prefix sizes k < m (= `model.decoder.handles`, m_max) whose first
    /// k learned columns were trained as a subspace of their own, so a bake may keep any
    /// prefix. Empty (and absent from the file): not nested, only all m were trained.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub nested_handles: Vec<usize>,
}

impl ExportHeader {
    /// Whether the model's learned columns were trained nested (every prefix a subspace).
    pub fn is_nested(&self) -> bool {
        !self.nested_handles.is_empty()
    }
}

/// Why an exported model cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The bytes do not start with the physskin magic: not an exported model at all.
    #[error(
        "not a physskin exported model (missing PHYSSKIN magic); export one with `physskin export runs/<name> --out <file>`"
    )]
    NotAnExport,
    /// The file was written by a different container version.
    #[error(
        "exported-model format version {found}, this build reads version {supported}; re-export the run with this build"
    )]
    Version {
        /// Version in the file.
        found: u32,
        /// Version this build reads.
        supported: u32,
    },
    /// The file ends before its declared sections do, or has trailing bytes.
    #[error("the file is truncated or padded: {0}")]
    Truncated(String),
    /// The checksum does not match: the file was damaged after writing.
    #[error(
        "checksum mismatch (stored {stored:08x}, computed {computed:08x}): the file is corrupted"
    )]
    Checksum {
        /// CRC stored in the file.
        stored: u32,
        /// CRC of the bytes read.
        computed: u32,
    },
    /// The header is not valid JSON of the expected shape.
    #[error("header: {0}")]
    Header(String),
}

/// Serialises a header and burnpack weight bytes into the container.
pub fn encode_export(header: &ExportHeader, weights: &[u8]) -> Vec<u8> {
    let json = serde_json::to_vec_pretty(header).expect("header serialises");
    let mut out = Vec::with_capacity(32 + json.len() + weights.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&EXPORT_FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(json.len() as u64).to_le_bytes());
    out.extend_from_slice(&json);
    out.extend_from_slice(&(weights.len() as u64).to_le_bytes());
    out.extend_from_slice(weights);
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

/// Parses the container; returns the header and the weight bytes.
pub fn decode_export(bytes: &[u8]) -> Result<(ExportHeader, &[u8]), ExportError> {
    if bytes.len() < 8 || &bytes[..8] != MAGIC {
        return Err(ExportError::NotAnExport);
    }
    let mut cursor = Cursor { bytes, at: 8 };
    let version = u32::from_le_bytes(cursor.array("version")?);
    if version != EXPORT_FORMAT_VERSION {
        return Err(ExportError::Version { found: version, supported: EXPORT_FORMAT_VERSION });
    }
    let n = u64::from_le_bytes(cursor.array("header length")?);
    let json = cursor.take(usize::try_from(n).unwrap_or(usize::MAX), "header")?;
    let p = u64::from_le_bytes(cursor.array("weights length")?);
    let weights = cursor.take(usize::try_from(p).unwrap_or(usize::MAX), "weights")?;
    let body_end = cursor.at;
    let stored = u32::from_le_bytes(cursor.array("checksum")?);
    if cursor.at != bytes.len() {
        return Err(ExportError::Truncated(format!(
            "{} trailing bytes after the checksum",
            bytes.len() - cursor.at
        )));
    }
    let computed = crc32fast::hash(&bytes[..body_end]);
    if stored != computed {
        return Err(ExportError::Checksum { stored, computed });
    }
    let header: ExportHeader =
        serde_json::from_slice(json).map_err(|e| ExportError::Header(e.to_string()))?;
    header.model.check().map_err(ExportError::Header)?;
    check_sizes(&header, weights.len())?;
    Ok((header, weights))
}

/// Point counts a header may ask a reader to draw (far above any real model's).
pub const MAX_HEADER_POINTS: usize = 1 << 22;

/// Refuses a header whose sizes the file cannot back: the network it describes must fit in
/// the weight bytes (4 per f32 value), and its point counts must be sane, so a forged header
/// cannot make a reader allocate without bound.
fn check_sizes(header: &ExportHeader, weight_bytes: usize) -> Result<(), ExportError> {
    let values = header.model.parameter_count();
    if values.saturating_mul(4) > weight_bytes as u128 {
        return Err(ExportError::Header(format!(
            "model sizes need {values} weights ({} bytes) but the weights section holds {weight_bytes} bytes",
            values.saturating_mul(4)
        )));
    }
    let w = &header.weights;
    for (key, v) in [
        ("weights.normalization_points", w.normalization_points),
        ("weights.encoder_points", w.encoder_points),
        ("model.encoder.input_points", header.model.encoder.input_points),
    ] {
        if v == 0 || v > MAX_HEADER_POINTS {
            return Err(ExportError::Header(format!(
                "{key} = {v} must lie in 1..={MAX_HEADER_POINTS}"
            )));
        }
    }
    if w.orthonormalization_points > MAX_HEADER_POINTS {
        return Err(ExportError::Header(format!(
            "weights.orthonormalization_points = {} must lie in 0..={MAX_HEADER_POINTS}",
            w.orthonormalization_points
        )));
    }
    if !(w.fd_step > 0.0 && w.fd_step < 0.5) {
        return Err(ExportError::Header(format!(
            "weights.fd_step = {} must lie in (0, 0.5)",
            w.fd_step
        )));
    }
    Ok(())
}

/// Reads length-checked slices off the front of a byte buffer.
struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Cursor<'a> {
    fn array<const N: usize>(&mut self, what: &str) -> Result<[u8; N], ExportError> {
        let mut out = [0u8; N];
        out.copy_from_slice(self.take(N, what)?);
        Ok(out)
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], ExportError> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len()).ok_or_else(|| {
            ExportError::Truncated(format!(
                "{what} needs {n} bytes at offset {}, the file has {}",
                self.at,
                self.bytes.len()
            ))
        })?;
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> ExportHeader {
        ExportHeader {
            model: SkinningFieldConfig::tiny(),
            weights: WeightConvention {
                normalize_columns: true,
                normalization_points: 1000,
                encoder_points: 512,
                fd_step: 3e-4,
                orthonormalization_points: 0,
            },
            provenance: Provenance {
                run: "r".into(),
                step: 3,
                training_shapes: 2,
                physskin_version: "0".into(),
            },
            nested_handles: Vec::new(),
        }
    }

    #[test]
    fn round_trip_and_every_damage_is_named() {
        let weights: Vec<u8> =
            (0..header().model.parameter_count() as usize * 4 + 64).map(|i| i as u8).collect();
        let bytes = encode_export(&header(), &weights);
        let (h, w) = decode_export(&bytes).unwrap();
        assert_eq!(h, header());
        assert_eq!(w, weights.as_slice());
        // Off, the orthonormalisation leaves no key: files written before it read the same.
        let json = serde_json::to_string(&header()).unwrap();
        assert!(!json.contains("orthonormalization_points"), "{json}");
        let mut ortho = header();
        ortho.weights.orthonormalization_points = 20_000;
        let (h, _) = decode_export(&encode_export(&ortho, &weights)).unwrap();
        assert_eq!(h.weights.orthonormalization_points, 20_000);
        assert!(matches!(decode_export(b"PK\x03\x04"), Err(ExportError::NotAnExport)));
        assert!(matches!(decode_export(&bytes[..bytes.len() - 3]), Err(ExportError::Truncated(_))));
        let mut flipped = bytes.clone();
        let mid = flipped.len() - 6;
        flipped[mid] ^= 0xff;
        assert!(matches!(decode_export(&flipped), Err(ExportError::Checksum { .. })));
        let mut v2 = bytes.clone();
        v2[8] = 2;
        assert!(matches!(decode_export(&v2), Err(ExportError::Version { found: 2, .. })));
        // Every prefix is refused cleanly, never a panic.
        for n in (0..bytes.len()).step_by(7) {
            assert!(decode_export(&bytes[..n]).is_err());
        }
    }

    #[test]
    fn a_header_the_weights_cannot_back_is_refused_before_any_allocation() {
        let weights = vec![0u8; header().model.parameter_count() as usize * 4];
        let mut wide = header();
        wide.model.decoder.width = 1 << 20; // a 10¹³-value network in a 100 kB file
        wide.model.decoder.heads = 1;
        let e = decode_export(&encode_export(&wide, &weights)).unwrap_err().to_string();
        assert!(e.contains("model sizes need") && e.contains("bytes"), "{e}");
        let mut points = header();
        points.weights.normalization_points = usize::MAX;
        let e = decode_export(&encode_export(&points, &weights)).unwrap_err().to_string();
        assert!(e.contains("weights.normalization_points"), "{e}");
        let mut fd = header();
        fd.weights.fd_step = 3.0;
        let e = decode_export(&encode_export(&fd, &weights)).unwrap_err().to_string();
        assert!(e.contains("weights.fd_step"), "{e}");
        let mut ortho = header();
        ortho.weights.orthonormalization_points = usize::MAX;
        let e = decode_export(&encode_export(&ortho, &weights)).unwrap_err().to_string();
        assert!(e.contains("weights.orthonormalization_points"), "{e}");
    }
}
