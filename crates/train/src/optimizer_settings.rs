//! The inner optimiser's constants as config keys (`[train.adam]`, `[pretrain.adam]`), so no
//! optimiser hyper-parameter is a loose default inside the code. Their defaults are burn's
//! `AdamConfig::new()`, the values every run used before the keys existed.

use std::path::Path;

use burn::optim::AdamConfig;
use serde::{Deserialize, Serialize};

use crate::TrainError;

/// Adam's constants, for ConFIG and the sum in training and for pre-training. M-ConFIG
/// steps a plain SGD (no momentum, no weight decay: it keeps its own moments,
/// `train.mconfig_betas`), which has no constants of its own.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdamSettings {
    /// β₁ and β₂, the decay rates of Adam's first and second moments, each in [0, 1).
    /// Default `[0.9, 0.999]`.
    pub betas: [f64; 2],
    /// ε added to the root of the second moment before dividing, for numerical
    /// stability; > 0. Default `1e-5`.
    pub epsilon: f64,
}

impl Default for AdamSettings {
    fn default() -> Self {
        AdamSettings { betas: [0.9, 0.999], epsilon: 1e-5 }
    }
}

impl AdamSettings {
    /// Whether these are the defaults. The resolved config leaves default settings out, so
    /// a run started before the keys existed still resumes (its `config.toml` has none).
    pub fn is_default(&self) -> bool {
        *self == AdamSettings::default()
    }

    /// burn's Adam with these constants (burn keeps them in f32).
    pub fn config(&self) -> AdamConfig {
        AdamConfig::new()
            .with_beta_1(self.betas[0] as f32)
            .with_beta_2(self.betas[1] as f32)
            .with_epsilon(self.epsilon as f32)
    }

    /// Refuses a β outside [0, 1) or an ε that is not a positive finite number (NaN
    /// included), naming the key below `section` (`train.adam`, `pretrain.adam`).
    pub(crate) fn check(&self, path: &Path, section: &str) -> Result<(), TrainError> {
        let bad = |key: String, value: f64, reason: &str| TrainError::Value {
            path: path.to_path_buf(),
            key,
            value: value.to_string(),
            reason: reason.into(),
        };
        for (i, &b) in self.betas.iter().enumerate() {
            if !(0.0..1.0).contains(&b) {
                return Err(bad(format!("{section}.betas[{i}]"), b, "must lie in [0, 1)"));
            }
        }
        let eps = self.epsilon;
        if !(eps > 0.0 && (eps as f32) > 0.0 && (eps as f32).is_finite()) {
            return Err(bad(
                format!("{section}.epsilon"),
                eps,
                "must be a positive finite number (of f32 size)",
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_burns_adam() {
        let ours = AdamSettings::default().config();
        assert_eq!(format!("{ours:?}"), format!("{:?}", AdamConfig::new()));
    }

    #[test]
    fn bad_values_are_refused_by_key() {
        let cases = [
            (AdamSettings { betas: [1.0, 0.999], ..Default::default() }, "train.adam.betas[0]"),
            (AdamSettings { betas: [0.9, -0.1], ..Default::default() }, "train.adam.betas[1]"),
            (AdamSettings { betas: [f64::NAN, 0.9], ..Default::default() }, "train.adam.betas[0]"),
            (AdamSettings { epsilon: 0.0, ..Default::default() }, "train.adam.epsilon"),
            (AdamSettings { epsilon: -1e-8, ..Default::default() }, "train.adam.epsilon"),
            (AdamSettings { epsilon: f64::NAN, ..Default::default() }, "train.adam.epsilon"),
            (AdamSettings { epsilon: 1e-60, ..Default::default() }, "train.adam.epsilon"),
        ];
        for (settings, key) in cases {
            let e = settings.check(Path::new("c.toml"), "train.adam").unwrap_err().to_string();
            assert!(e.contains(key), "missing {key:?} in: {e}");
        }
        AdamSettings { betas: [0.0, 0.5], epsilon: 1e-8 }
            .check(Path::new("c.toml"), "train.adam")
            .unwrap();
    }
}
