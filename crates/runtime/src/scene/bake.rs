//! `[bake]` as written, checked and turned into [`BakeSettings`].

use physskin_sim::{ClampRamp, RampShape};
use serde::Deserialize;

use crate::{BakeSettings, MAX_SPECTRAL_COLUMNS};

/// `[bake]` as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub(crate) struct BakeFile {
    cubature_points: usize,
    interior_resolution: usize,
    max_contact_points: usize,
    field_lattice: usize,
    cubature_moments: usize,
    polynomial_degree: usize,
    spectral_columns: usize,
    /// "learned" (the network's columns, + polynomials) or "polynomial" (no learned ones).
    basis: String,
    clamp_ramp: f64,
    /// "linear" or "smooth".
    clamp_ramp_shape: String,
}

impl Default for BakeFile {
    fn default() -> Self {
        let d = BakeSettings::default();
        BakeFile {
            cubature_points: d.cubature_points,
            interior_resolution: d.interior_resolution,
            max_contact_points: d.max_contact_points,
            field_lattice: d.field_lattice,
            cubature_moments: d.cubature_moments,
            polynomial_degree: d.polynomial_degree,
            spectral_columns: d.spectral_columns,
            basis: "learned".into(),
            clamp_ramp: d.clamp_ramp.length,
            clamp_ramp_shape: "smooth".into(),
        }
    }
}

impl BakeFile {
    /// The checked settings; messages name the key.
    pub(crate) fn settings(&self) -> Result<BakeSettings, String> {
        self.check_sizes()?;
        self.check_basis()?;
        let b = self;
        if !(b.clamp_ramp > 0.0 && b.clamp_ramp <= 100.0) {
            return Err(format!(
                "bake.clamp_ramp = {} must lie in (0, 100] (a fraction of the object's size)",
                b.clamp_ramp
            ));
        }
        let shape = match b.clamp_ramp_shape.as_str() {
            "linear" => RampShape::Linear,
            "smooth" => RampShape::Smooth,
            other => {
                return Err(format!(
                    "bake.clamp_ramp_shape = {other:?} must be \"linear\" or \"smooth\""
                ));
            }
        };
        Ok(BakeSettings {
            cubature_points: b.cubature_points,
            interior_resolution: b.interior_resolution,
            max_contact_points: b.max_contact_points,
            field_lattice: b.field_lattice,
            cubature_moments: b.cubature_moments,
            polynomial_degree: b.polynomial_degree,
            spectral_columns: b.spectral_columns,
            learned_columns: b.basis == "learned",
            clamp_ramp: ClampRamp { length: b.clamp_ramp, shape },
            // Per object (`objects[i].handles`), set at setup.
            handles: None,
        })
    }

    /// Sample counts and lattice sizes in range.
    fn check_sizes(&self) -> Result<(), String> {
        let b = self;
        if b.cubature_points < 4 {
            return Err(format!("bake.cubature_points = {} must be at least 4", b.cubature_points));
        }
        if b.interior_resolution < 4 {
            return Err(format!(
                "bake.interior_resolution = {} must be at least 4",
                b.interior_resolution
            ));
        }
        if b.field_lattice == 1 || b.field_lattice > 512 {
            return Err(format!(
                "bake.field_lattice = {} must be 0 (finite differences of the network) or lie in \
                 2..=512 (lattice cells along the object's longest side)",
                b.field_lattice
            ));
        }
        if b.cubature_moments > 4 {
            return Err(format!(
                "bake.cubature_moments = {} must lie in 0..=4 (0 = nearest-sample weights)",
                b.cubature_moments
            ));
        }
        Ok(())
    }

    /// A known basis with a polynomial degree it can use.
    fn check_basis(&self) -> Result<(), String> {
        let b = self;
        if b.polynomial_degree > 4 {
            return Err(format!(
                "bake.polynomial_degree = {} must lie in 0..=4 (degree 4 adds 34 columns)",
                b.polynomial_degree
            ));
        }
        if b.spectral_columns > MAX_SPECTRAL_COLUMNS {
            return Err(format!(
                "bake.spectral_columns = {} must lie in 0..={MAX_SPECTRAL_COLUMNS} (each adds 12 \
                 unknowns to the object's Newton system)",
                b.spectral_columns
            ));
        }
        if b.basis != "learned" && b.basis != "polynomial" {
            return Err(format!(
                "bake.basis = {:?} must be \"learned\" or \"polynomial\"",
                b.basis
            ));
        }
        if b.basis == "polynomial" && b.polynomial_degree == 0 {
            return Err(
                "bake.basis = \"polynomial\" needs bake.polynomial_degree ≥ 1 (degree 0 leaves \
                 only the rigid column)"
                    .into(),
            );
        }
        Ok(())
    }
}
