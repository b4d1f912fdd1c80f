//! `[effects.damping]`: its table, check and simulator effect.

use physskin_sim::{Body, RayleighDamping};
use serde::Deserialize;

use super::law::check_object;

/// `[effects.damping]`: Rayleigh damping α M + β K₀.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DampingScene {
    /// α, 1/s.
    pub mass: f64,
    /// β, s.
    pub stiffness: f64,
    /// Only this object (default: all).
    pub object: Option<String>,
}

impl Default for DampingScene {
    fn default() -> Self {
        DampingScene { mass: 0.0, stiffness: 0.01, object: None }
    }
}

impl DampingScene {
    /// Checks the table; `objects` are the scene's object names.
    pub(crate) fn check(&self, objects: &[String]) -> Result<(), String> {
        check_object("effects.damping", &self.object, objects)?;
        let (m, k) = (self.mass, self.stiffness);
        if !(m >= 0.0 && m.is_finite() && k >= 0.0 && k.is_finite()) {
            return Err(format!("effects.damping: mass = {m} and stiffness = {k} must be ≥ 0"));
        }
        Ok(())
    }

    /// The simulator's effect for `body`, with its rest stiffness K₀.
    pub(crate) fn effect(&self, body: &Body) -> RayleighDamping {
        let k0 = body.elastic(&body.z.map(|_| 0.0), false, true).2.unwrap_or_default();
        RayleighDamping::new(&body.space, &k0, self.mass, self.stiffness)
    }
}
