//! The penalty contact law every touching effect shares (floor, obstacles, object contact):
//! its check and its construction.

use physskin_sim::ContactLaw;

/// Checks the four values of a contact law written under `key`.
pub(crate) fn check_law(
    key: &str,
    stiffness: f64,
    friction: f64,
    fv: f64,
    pen: f64,
) -> Result<(), String> {
    if !(pen > 0.0 && pen < 1.0) {
        return Err(format!(
            "{key}.penetration = {pen} must lie in (0, 1) (a fraction of the size)"
        ));
    }
    if !positive(stiffness) {
        return Err(format!("{key}.stiffness = {stiffness} must be a positive number"));
    }
    if !(friction >= 0.0 && friction.is_finite()) {
        return Err(format!("{key}.friction = {friction} must be ≥ 0"));
    }
    if !positive(fv) {
        return Err(format!("{key}.friction_velocity = {fv} must be a positive speed in m/s"));
    }
    Ok(())
}

/// The simulator's contact law from the four scene values.
pub(crate) fn contact_law(
    stiffness: f64,
    friction: f64,
    friction_velocity: f64,
    penetration: f64,
) -> ContactLaw {
    ContactLaw { stiffness, friction, friction_velocity, penetration }
}

/// Whether every value is finite.
pub(crate) fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Whether `v` is a positive finite number.
pub(crate) fn positive(v: f64) -> bool {
    v > 0.0 && v.is_finite()
}

/// Checks that an effect's `object` names an object of the scene.
pub(crate) fn check_object(
    key: &str,
    o: &Option<String>,
    objects: &[String],
) -> Result<(), String> {
    match o {
        Some(name) if !objects.contains(name) => Err(format!(
            "{key}.object = {name:?} is not an object of the scene (objects: {objects:?})"
        )),
        _ => Ok(()),
    }
}
