//! `[[effects.forces]]`: its table, check and simulator effect.

use physskin_sim::{Force, ForceKind, Subspace};
use serde::Deserialize;

use super::law::{check_object, finite};

/// `[[effects.forces]]`: `kind` = "constant" (force, N, spread by mass), "point" (force,
/// N, at the surface point nearest `at`, m) or "wind" (velocity, m/s; drag, N·s/m per m²).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ForceScene {
    /// "constant", "point" or "wind".
    pub kind: String,
    /// N.
    pub force: [f64; 3],
    /// World point at t = 0, m.
    pub at: [f64; 3],
    /// Wind velocity, m/s.
    pub velocity: [f64; 3],
    /// Wind drag, N·s/m per m² of surface.
    pub drag: f64,
    /// Only this object (default: all).
    pub object: Option<String>,
}

impl Default for ForceScene {
    fn default() -> Self {
        ForceScene {
            kind: "constant".into(),
            force: [0.0; 3],
            at: [0.0; 3],
            velocity: [0.0; 3],
            drag: 1.0,
            object: None,
        }
    }
}

impl ForceScene {
    /// Checks entry `i`; `objects` are the scene's object names.
    pub(crate) fn check(&self, i: usize, objects: &[String]) -> Result<(), String> {
        let key = format!("effects.forces[{i}]");
        check_object(&key, &self.object, objects)?;
        if !["constant", "point", "wind"].contains(&self.kind.as_str()) {
            return Err(format!(
                "{key}.kind = {:?} must be \"constant\", \"point\" or \"wind\"",
                self.kind
            ));
        }
        let drag_ok = self.drag >= 0.0 && self.drag.is_finite();
        if !(finite(&self.force) && finite(&self.at) && finite(&self.velocity) && drag_ok) {
            return Err(format!("{key}: force, at, velocity must be finite and drag ≥ 0"));
        }
        Ok(())
    }

    /// The simulator's effect on the body with subspace `space`.
    pub(crate) fn effect(&self, space: &Subspace) -> Force {
        let kind = match self.kind.as_str() {
            "point" => ForceKind::Point(self.force, self.at),
            "wind" => ForceKind::Wind(self.velocity, self.drag),
            _ => ForceKind::Constant(self.force),
        };
        Force::new(kind, space)
    }
}
