//! `[effects.contact]`: its table, check and how a body gets it.

use physskin_sim::Body;
use serde::Deserialize;

use super::law::{check_law, contact_law, positive};

/// `[effects.contact]`: object–object contact between every pair of objects.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContactScene {
    /// Dimensionless penalty stiffness.
    pub stiffness: f64,
    /// Coulomb friction coefficient.
    pub friction: f64,
    /// Slip speed below which friction is smoothed, m/s.
    pub friction_velocity: f64,
    /// Deepest impact penetration aimed for, fraction of the object size.
    pub penetration: f64,
    /// Contact radius of a surface sample, in multiples of the sample spacing.
    pub radius_scale: f64,
}

impl Default for ContactScene {
    fn default() -> Self {
        ContactScene {
            stiffness: 3e3,
            friction: 0.3,
            friction_velocity: 1e-3,
            penetration: 2.5e-3,
            radius_scale: 0.6,
        }
    }
}

impl ContactScene {
    /// Checks the table against the scene's object count; the message names the key.
    pub(crate) fn check(&self, objects: usize) -> Result<(), String> {
        check_law(
            "effects.contact",
            self.stiffness,
            self.friction,
            self.friction_velocity,
            self.penetration,
        )?;
        if !positive(self.radius_scale) {
            return Err(format!(
                "effects.contact.radius_scale = {} must be positive",
                self.radius_scale
            ));
        }
        if objects < 2 {
            return Err("effects.contact needs at least two [[objects]] (contact is between objects; use [effects.floor] or [[effects.obstacles]] for one)".into());
        }
        Ok(())
    }

    /// Turns on object–object contact for `body`.
    pub(crate) fn enable(&self, body: &mut Body) {
        let law =
            contact_law(self.stiffness, self.friction, self.friction_velocity, self.penetration);
        body.enable_contact(law, self.radius_scale);
    }
}
