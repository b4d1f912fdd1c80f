//! The neural skinning field of PhysSkin (PAPER.md §1–2) as burn modules: a shape encoder
//! maps surface samples to a shape code, a decoder maps (code, X) to m signed weights W(X);
//! the constant rigid column is appended by [`append_rigid_column`].
//!
//! Every module takes a `&Device` at `init` and never picks one. The exported-model format
//! ([`ExportHeader`], [`encode_export`], [`decode_export`]) is defined here because both the
//! trainer (writer) and the runtime (reader) depend on this crate and on nothing else of
//! each other; it works on bytes, the callers own the files.

mod config;
mod decoder;
mod encoder;
mod export;
mod field;
mod fourier;

pub use config::SkinningFieldConfig;
pub use decoder::WeightDecoder;
pub use encoder::PointEncoder;
pub use export::{
    EXPORT_FORMAT_VERSION, ExportError, ExportHeader, Provenance, WeightConvention, decode_export,
    encode_export,
};
pub use field::{SkinningField, append_rigid_column, column_norms};
pub use fourier::FourierEmbedding;
