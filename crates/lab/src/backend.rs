//! The one place that chooses a burn backend: `--backend` → `Device`.

use anyhow::Result;
#[cfg(not(feature = "wgpu"))]
use anyhow::bail;
use burn::prelude::*;

/// Compute backends selectable at run time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Backend {
    /// burn-flex, pure-Rust CPU (the default: faster than ndarray here, see README).
    Flex,
    /// burn-ndarray CPU (deprecated upstream, kept for comparison).
    Ndarray,
    /// wgpu (Vulkan / Metal / DX12; lavapipe on CPU-only machines). Needs the `wgpu` feature.
    Wgpu,
}

/// Builds the device for `backend`.
pub fn device(backend: Backend) -> Result<Device> {
    Ok(match backend {
        Backend::Flex => Device::flex(),
        #[allow(deprecated)]
        Backend::Ndarray => Device::ndarray(),
        Backend::Wgpu => wgpu_device()?,
    })
}

/// The device for a rank of a data-parallel job whose node-local rank is `local_rank`:
/// under wgpu, one GPU per rank (the `local_rank`-th discrete GPU, unless
/// `CUBECL_WGPU_DEFAULT_DEVICE` picks one); CPU backends are shared (the ranks split the
/// cores). `None` (one process): [`device`].
pub fn device_for_rank(backend: Backend, local_rank: Option<usize>) -> Result<Device> {
    match (backend, local_rank) {
        (Backend::Wgpu, Some(rank)) if std::env::var_os("CUBECL_WGPU_DEFAULT_DEVICE").is_none() => {
            rank_gpu(rank)
        }
        _ => device(backend),
    }
}

#[cfg(feature = "wgpu")]
fn wgpu_device() -> Result<Device> {
    Ok(Device::wgpu(burn::tensor::DeviceKind::DefaultDevice))
}

#[cfg(feature = "wgpu")]
fn rank_gpu(rank: usize) -> Result<Device> {
    Ok(Device::wgpu(burn::tensor::DeviceKind::DiscreteGpu(rank)))
}

#[cfg(not(feature = "wgpu"))]
fn rank_gpu(_rank: usize) -> Result<Device> {
    wgpu_device()
}

#[cfg(not(feature = "wgpu"))]
fn wgpu_device() -> Result<Device> {
    bail!(
        "this physskin was built without GPU support; rebuild with \
         `cargo build --release -p physskin-cli --features wgpu` (adds ~7 min to a cold build) \
         and run `target/release/physskin ... --backend wgpu`"
    )
}
