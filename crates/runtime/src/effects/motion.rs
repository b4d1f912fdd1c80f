//! How a pin or an obstacle moves: keyframes as written, their check, and the simulator's
//! [`Motion`].

use physskin_sim::{Keyframe, Motion};
use serde::Deserialize;

use super::law::finite;

/// A keyframe as written: time (s), translation (m), rotation (XYZ Euler, degrees).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct KeyframeScene {
    /// s.
    pub time: f64,
    /// m.
    pub translation: [f64; 3],
    /// XYZ Euler angles, degrees.
    pub rotation: [f64; 3],
}

impl Default for KeyframeScene {
    fn default() -> Self {
        KeyframeScene { time: 0.0, translation: [0.0; 3], rotation: [0.0; 3] }
    }
}

/// XYZ Euler angles in degrees → a rotation vector (axis × angle, radians).
pub fn euler_degrees_to_rotation_vector(e: [f64; 3]) -> [f64; 3] {
    let r = e.map(f64::to_radians);
    let q = physskin_sim::nalgebra::UnitQuaternion::from_euler_angles(r[0], r[1], r[2]);
    let v = q.scaled_axis();
    [v.x, v.y, v.z]
}

/// Checks the keyframes under `key`: finite, times strictly increasing.
pub(crate) fn check_keyframes(key: &str, k: &[KeyframeScene]) -> Result<(), String> {
    for (i, kf) in k.iter().enumerate() {
        if !finite(&[kf.time]) || !finite(&kf.translation) || !finite(&kf.rotation) {
            return Err(format!("{key}.keyframes[{i}] has a non-finite value"));
        }
        if i > 0 && kf.time <= k[i - 1].time {
            return Err(format!(
                "{key}.keyframes[{i}].time = {} must be later than the previous one ({})",
                kf.time,
                k[i - 1].time
            ));
        }
    }
    Ok(())
}

fn keyframes(k: &[KeyframeScene]) -> Vec<Keyframe> {
    k.iter()
        .map(|k| Keyframe {
            time: k.time,
            translation: k.translation,
            rotation: euler_degrees_to_rotation_vector(k.rotation),
        })
        .collect()
}

/// The motion of velocities or keyframes (keyframes win; static when both are zero).
pub(crate) fn motion(velocity: [f64; 3], angular: [f64; 3], keys: &[KeyframeScene]) -> Motion {
    if !keys.is_empty() {
        Motion::Keyframes(keyframes(keys))
    } else if velocity.iter().chain(&angular).any(|v| *v != 0.0) {
        Motion::Velocity { linear: velocity, angular }
    } else {
        Motion::Static
    }
}
