//! Prescribed rigid motion over time, for pins and kinematic obstacles.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::Real;

/// A pose at a time: a rotation (axis × angle, radians) about the owner's pivot, then a
/// translation, both relative to the rest placement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keyframe {
    /// Time, s.
    pub time: Real,
    /// Translation, m.
    pub translation: [Real; 3],
    /// Rotation vector (axis × angle), radians.
    pub rotation: [Real; 3],
}

/// How a pinned region or an obstacle moves.
#[derive(Debug, Clone, PartialEq)]
pub enum Motion {
    /// Never moves.
    Static,
    /// Constant linear (m/s) and angular (rad/s, about the pivot) velocity from t = 0.
    Velocity {
        /// m/s.
        linear: [Real; 3],
        /// rad/s.
        angular: [Real; 3],
    },
    /// Piecewise-linear translation and spherical-linear rotation between keyframes,
    /// held constant before the first and after the last.
    Keyframes(Vec<Keyframe>),
}

impl Motion {
    /// The displacement at `time` as an isometry acting on rest positions, rotating about
    /// `pivot` (m).
    pub fn at(&self, time: Real, pivot: &Vector3<Real>) -> Isometry3<Real> {
        let (t, r) = match self {
            Motion::Static => (Vector3::zeros(), UnitQuaternion::identity()),
            Motion::Velocity { linear, angular } => (
                Vector3::from(*linear) * time,
                UnitQuaternion::from_scaled_axis(Vector3::from(*angular) * time),
            ),
            Motion::Keyframes(keys) => interpolate(keys, time),
        };
        // x ↦ pivot + t + R (x − pivot)
        Isometry3::from_parts(Translation3::from(pivot + t - r * pivot), r)
    }

    /// Whether the motion ever differs from the rest placement.
    pub fn is_static(&self) -> bool {
        match self {
            Motion::Static => true,
            Motion::Velocity { linear, angular } => linear.iter().chain(angular).all(|v| *v == 0.0),
            Motion::Keyframes(k) => {
                k.iter().all(|k| k.translation.iter().chain(&k.rotation).all(|v| *v == 0.0))
            }
        }
    }

    /// Checks finiteness and that keyframe times increase; names the problem.
    pub fn check(&self) -> Result<(), String> {
        match self {
            Motion::Static => Ok(()),
            Motion::Velocity { linear, angular } => {
                if linear.iter().chain(angular).all(|v| v.is_finite()) {
                    Ok(())
                } else {
                    Err("velocity and angular_velocity must be finite".into())
                }
            }
            Motion::Keyframes(keys) => {
                if keys.is_empty() {
                    return Err("keyframes is empty".into());
                }
                for (i, k) in keys.iter().enumerate() {
                    if ![k.time]
                        .iter()
                        .chain(&k.translation)
                        .chain(&k.rotation)
                        .all(|v| v.is_finite())
                    {
                        return Err(format!("keyframes[{i}] has a non-finite value"));
                    }
                    if i > 0 && k.time <= keys[i - 1].time {
                        return Err(format!(
                            "keyframes[{i}].time = {} must be later than keyframes[{}].time = {}",
                            k.time,
                            i - 1,
                            keys[i - 1].time
                        ));
                    }
                }
                Ok(())
            }
        }
    }
}

fn interpolate(keys: &[Keyframe], time: Real) -> (Vector3<Real>, UnitQuaternion<Real>) {
    let pose = |k: &Keyframe| {
        (Vector3::from(k.translation), UnitQuaternion::from_scaled_axis(Vector3::from(k.rotation)))
    };
    let Some(first) = keys.first() else {
        return (Vector3::zeros(), UnitQuaternion::identity());
    };
    if time <= first.time {
        return pose(first);
    }
    for w in keys.windows(2) {
        if time <= w[1].time {
            let s = (time - w[0].time) / (w[1].time - w[0].time);
            let (t0, r0) = pose(&w[0]);
            let (t1, r1) = pose(&w[1]);
            let r = r0.try_slerp(&r1, s, 1e-12).unwrap_or(if s < 0.5 { r0 } else { r1 });
            return (t0 + (t1 - t0) * s, r);
        }
    }
    pose(&keys[keys.len() - 1])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keyframes_interpolate_and_hold() {
        let m = Motion::Keyframes(vec![
            Keyframe { time: 0.0, translation: [0.0; 3], rotation: [0.0; 3] },
            Keyframe {
                time: 1.0,
                translation: [1.0, 0.0, 0.0],
                rotation: [0.0, std::f64::consts::FRAC_PI_2, 0.0],
            },
        ]);
        let pivot = Vector3::new(0.0, 0.0, 1.0);
        let half = m.at(0.5, &pivot);
        let p = half * nalgebra::Point3::from(pivot);
        assert!((p.coords - Vector3::new(0.5, 0.0, 1.0)).norm() < 1e-12, "pivot moves by t");
        let end = m.at(5.0, &pivot) * nalgebra::Point3::new(1.0, 0.0, 1.0);
        // R_y(90°) maps x̂ to −ẑ about the pivot, then +1 in x.
        assert!((end.coords - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12, "{end}");
        assert!(m.check().is_ok());
        let bad = Motion::Keyframes(vec![
            Keyframe { time: 1.0, translation: [0.0; 3], rotation: [0.0; 3] },
            Keyframe { time: 1.0, translation: [0.0; 3], rotation: [0.0; 3] },
        ]);
        assert!(bad.check().unwrap_err().contains("keyframes[1].time"));
    }
}
