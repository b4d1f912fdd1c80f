//! `[effects.gravity]`: its table, check and simulator effect.

use physskin_sim::Gravity;
use serde::Deserialize;

use super::law::finite;

/// `[effects.gravity]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GravityScene {
    /// m/s².
    pub acceleration: [f64; 3],
}

impl Default for GravityScene {
    fn default() -> Self {
        GravityScene { acceleration: [0.0, -9.81, 0.0] }
    }
}

impl GravityScene {
    /// Checks the table; the message names the key.
    pub(crate) fn check(&self) -> Result<(), String> {
        if !finite(&self.acceleration) {
            return Err(format!(
                "effects.gravity.acceleration = {:?} must be finite",
                self.acceleration
            ));
        }
        Ok(())
    }

    /// The simulator's effect.
    pub(crate) fn effect(&self) -> Gravity {
        Gravity { acceleration: self.acceleration }
    }
}
