//! The neural skinning field of PhysSkin (PAPER.md §1–2) as burn modules: a perceiver
//! encoder (pre-trained by occupancy, then frozen) maps surface samples to shape latents;
//! a cross-attention decoder with an ONI last layer maps (latents, X) to m signed weights
//! W(X); the constant rigid column is appended by [`append_rigid_column`].
//!
//! Every module takes a `&Device` at `init` and never picks one. The exported-model format
//! ([`ExportHeader`], [`encode_export`], [`decode_export`]) is defined here because both the
//! trainer (writer) and the runtime (reader) depend on this crate and on nothing else of
//! each other; it works on bytes, the callers own the files.

mod attention;
mod columns;
mod config;
mod decoder;
mod encoder;
mod export;
mod field;
mod fourier;
mod fused;
mod occupancy;
mod oni;

pub use attention::{AttentionBlock, locality_bias};
pub use columns::{ColumnMap, orthonormalizing_map};
pub use config::{
    DecoderConfig, EncoderConfig, FfnActivation, LatentQueries, PerObjectConfig,
    SkinningFieldConfig,
};
pub use decoder::{OutputLayer, SkinningDecoder};
pub use encoder::{EncoderInput, ShapeEncoder};
pub use export::{
    EXPORT_FORMAT_VERSION, ExportError, ExportHeader, Provenance, WeightConvention, decode_export,
    encode_export,
};
pub use field::{SkinningField, append_rigid_column, column_norms, orthonormalizing_transform};
pub use fourier::FourierEmbedding;
pub use fused::FoldPlan;
pub use occupancy::{OccupancyDecoder, OccupancyDecoderConfig, binary_cross_entropy_with_logits};
pub use oni::OniLinear;
