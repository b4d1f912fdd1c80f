//! Where a shape starts and how it is moving at t = 0: the values objects and obstacles
//! both carry, resolved once into one type.

use physskin_sim::Motion;

use crate::effects::{KeyframeScene, motion};

/// A shape's scale, pose and velocity at t = 0, shared by `[[objects]]` and
/// `[[effects.obstacles]]` (each reads them from the same flat keys of its table).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    /// Metres per file unit (objects: output frames are written back in file units;
    /// obstacles: of the mesh file).
    pub units: f64,
    /// Where the shape goes, m (objects: where the anchor goes; obstacles: the centre).
    pub position: [f64; 3],
    /// Initial orientation, XYZ Euler angles in degrees (objects: about the anchor).
    pub rotation: [f64; 3],
    /// Initial (objects) or kinematic (obstacles) velocity, m/s.
    pub velocity: [f64; 3],
    /// Initial angular velocity, rad/s (objects: about the centre of mass; obstacles:
    /// kinematic, about `position`).
    pub angular_velocity: [f64; 3],
}

impl Placement {
    /// Whether position, rotation and both velocities are finite.
    pub(crate) fn is_finite(&self) -> bool {
        let p = self.position.iter().chain(&self.velocity).chain(&self.rotation);
        p.chain(&self.angular_velocity).all(|v| v.is_finite())
    }

    /// The rotation as a rotation vector (axis × angle, radians).
    pub(crate) fn rotation_vector(&self) -> [f64; 3] {
        crate::euler_degrees_to_rotation_vector(self.rotation)
    }

    /// A kinematic motion: `keys` when given, else the velocities.
    pub(crate) fn motion(&self, keys: &[KeyframeScene]) -> Motion {
        motion(self.velocity, self.angular_velocity, keys)
    }
}
