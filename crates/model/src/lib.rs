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
mod config;
mod decoder;
mod encoder;
mod export;
mod field;
mod fourier;
mod occupancy;
mod oni;

pub use attention::{AttentionBlock, locality_bias};
pub use config::{
    DecoderConfig, EncoderConfig, LatentQueries, PerObjectConfig, SkinningFieldConfig,
};
pub use decoder::{OutputLayer, SkinningDecoder};
pub use encoder::{EncoderInput, ShapeEncoder};
pub use export::{
    EXPORT_FORMAT_VERSION, ExportError, ExportHeader, Provenance, WeightConvention, decode_export,
    encode_export,
};
pub use field::{SkinningField, append_rigid_column, column_norms};
pub use fourier::FourierEmbedding;
pub use occupancy::{OccupancyDecoder, OccupancyDecoderConfig, binary_cross_entropy_with_logits};
pub use oni::OniLinear;

/// The device the model's tests run on: flex unless `PHYSSKIN_TEST_BACKEND=ndarray`
/// (or `wgpu` in a build with that feature), so one variable reruns them elsewhere.
#[cfg(test)]
pub(crate) fn test_device() -> burn::prelude::Device {
    use burn::prelude::Device;
    match std::env::var("PHYSSKIN_TEST_BACKEND").as_deref() {
        Err(_) | Ok("") | Ok("flex") => Device::flex(),
        #[allow(deprecated)]
        Ok("ndarray") => Device::ndarray(),
        #[cfg(feature = "wgpu")]
        Ok("wgpu") => Device::wgpu(burn::tensor::DeviceKind::DefaultDevice),
        Ok(other) => panic!(
            "PHYSSKIN_TEST_BACKEND={other:?}: use flex, ndarray or (built with --features \
             physskin-model/wgpu) wgpu"
        ),
    }
}

#[cfg(test)]
mod backend_tests {
    /// With `PHYSSKIN_TEST_BACKEND` set, the suite really runs there (not on a fallback):
    /// the device names the backend, and a tensor made on it computes.
    #[test]
    fn tests_run_on_the_requested_backend() {
        use burn::prelude::*;
        let device = crate::test_device();
        let name = format!("{device:?}").to_lowercase();
        eprintln!("test device: {device:?}");
        if let Ok(want) = std::env::var("PHYSSKIN_TEST_BACKEND")
            && !want.is_empty()
        {
            assert!(name.contains(&want.to_lowercase()), "asked for {want}, got {device:?}");
        }
        let t = Tensor::<1>::from_floats([1.0, 2.0, 3.0], &device);
        assert_eq!(t.sum().into_scalar::<f32>(), 6.0);
    }
}
