//! Helpers every crate's tests share, so one switch reaches all of them: the device the
//! tests run on ([`test_device`]) and a fresh scratch folder ([`temp_dir`]).
//!
//! Crates take this as a dev-dependency (`tests/` as a plain one). The wgpu backend is a
//! feature of this crate, and cargo cannot switch a dev-dependency's feature through a
//! feature of the crate under test, so name it directly:
//!
//! ```text
//! cargo test --release -p physskin-model --features physskin-testkit/wgpu --lib
//! PHYSSKIN_TEST_BACKEND=wgpu cargo test --release --workspace \
//!     --features physskin-testkit/wgpu --lib --test end_to_end
//! ```

use burn::prelude::Device;

/// The device tests run on: flex (CPU) unless `PHYSSKIN_TEST_BACKEND` says `ndarray` (or
/// `wgpu`, in a build with this crate's `wgpu` feature), so one variable switches every
/// crate's tests.
///
/// # Panics
///
/// On any other value (or `wgpu` without the feature): an unknown backend is an error, not
/// a silent CPU run.
pub fn test_device() -> Device {
    match std::env::var("PHYSSKIN_TEST_BACKEND").as_deref() {
        Err(_) | Ok("") | Ok("flex") => Device::flex(),
        #[allow(deprecated)]
        Ok("ndarray") => Device::ndarray(),
        #[cfg(feature = "wgpu")]
        Ok("wgpu") => Device::wgpu(burn::tensor::DeviceKind::DefaultDevice),
        Ok(other) => panic!(
            "PHYSSKIN_TEST_BACKEND={other:?}: use flex, ndarray or (built with --features \
             physskin-testkit/wgpu) wgpu"
        ),
    }
}

/// A fresh, empty temporary directory unique to this process and `tag`
/// (`<tmp>/physskin-<tag>-<pid>`), so parallel tests and test binaries do not collide.
///
/// # Panics
///
/// When the directory cannot be created (a test set-up failure).
pub fn temp_dir(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("physskin-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::prelude::*;

    /// With `PHYSSKIN_TEST_BACKEND` set, tests really run there (not on a fallback): the
    /// device names the backend, and a tensor made on it computes.
    #[test]
    fn tests_run_on_the_requested_backend() {
        let device = test_device();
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

    #[test]
    fn temp_dir_is_fresh_and_empty() {
        let d = temp_dir("testkit-self");
        std::fs::write(d.join("x"), b"1").unwrap();
        let again = temp_dir("testkit-self");
        assert_eq!(again, d);
        assert_eq!(std::fs::read_dir(&again).unwrap().count(), 0);
        let _ = std::fs::remove_dir_all(&again);
    }
}
