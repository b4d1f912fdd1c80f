//! Cross-crate tests live in `tests/tests/`; this library holds their shared helpers.

use burn::prelude::Device;

/// The device every cross-crate test runs on: flex (CPU) unless `PHYSSKIN_TEST_BACKEND`
/// says `ndarray`, so one variable switches the whole suite.
pub fn test_device() -> Device {
    match std::env::var("PHYSSKIN_TEST_BACKEND").as_deref() {
        #[allow(deprecated)]
        Ok("ndarray") => Device::ndarray(),
        _ => Device::flex(),
    }
}

/// A fresh, empty temporary directory unique to this process and `tag`.
pub fn temp_dir(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("physskin-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
