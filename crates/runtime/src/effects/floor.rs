//! `[effects.floor]`: its table, check and simulator effect.

use physskin_sim::Floor;
use serde::Deserialize;

use super::law::{check_law, contact_law};

/// `[effects.floor]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FloorScene {
    /// Height along `axis`, m.
    pub height: f64,
    /// "x", "y" or "z".
    pub axis: String,
    /// Dimensionless penalty stiffness (see `physskin_sim::ContactLaw`).
    pub stiffness: f64,
    /// Coulomb friction coefficient.
    pub friction: f64,
    /// Slip speed below which friction is smoothed, m/s.
    pub friction_velocity: f64,
    /// Deepest impact penetration aimed for, fraction of the object size (the penalty
    /// stiffens for fast impacts; see `physskin_sim::ContactLaw`).
    pub penetration: f64,
}

impl Default for FloorScene {
    fn default() -> Self {
        FloorScene {
            height: 0.0,
            axis: "y".into(),
            stiffness: 3e3,
            friction: 0.5,
            friction_velocity: 1e-3,
            penetration: 2.5e-3,
        }
    }
}

impl FloorScene {
    /// The axis as an index.
    pub fn axis_index(&self) -> usize {
        match self.axis.as_str() {
            "x" => 0,
            "z" => 2,
            _ => 1,
        }
    }

    /// Checks the table; the message names the key.
    pub(crate) fn check(&self) -> Result<(), String> {
        if !["x", "y", "z"].contains(&self.axis.as_str()) {
            return Err(format!(
                "effects.floor.axis = {:?} must be \"x\", \"y\" or \"z\"",
                self.axis
            ));
        }
        if !self.height.is_finite() {
            return Err(format!("effects.floor.height = {} must be finite", self.height));
        }
        check_law(
            "effects.floor",
            self.stiffness,
            self.friction,
            self.friction_velocity,
            self.penetration,
        )
    }

    /// The simulator's effect.
    pub(crate) fn effect(&self) -> Floor {
        let law =
            contact_law(self.stiffness, self.friction, self.friction_velocity, self.penetration);
        Floor::new(self.height, self.axis_index(), law)
    }
}
