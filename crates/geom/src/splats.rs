//! 3D Gaussian Splatting scenes (Kerbl et al. 2023 PLY layout: x y z, nx ny nz, f_dc_*,
//! f_rest_*, opacity, scale_0..2 (log), rot_0..3 (quaternion w x y z, unnormalised)).
//! Every property is kept as read so a scene written back equals the input.

use std::path::Path;

use nalgebra::{Matrix3, Quaternion, UnitQuaternion};

use crate::io::{PlyData, write_ply};
use crate::{GeomError, Vec3};

/// A splat scene with all its PLY properties.
#[derive(Debug, Clone, PartialEq)]
pub struct GaussianSplats {
    /// The vertex properties, untouched.
    pub data: PlyData,
    xyz: [usize; 3],
    scale: [usize; 3],
    rot: [usize; 4],
    opacity: usize,
}

const SCALE: [&str; 3] = ["scale_0", "scale_1", "scale_2"];
const ROT: [&str; 4] = ["rot_0", "rot_1", "rot_2", "rot_3"];

impl GaussianSplats {
    /// Whether PLY vertex properties look like a 3DGS scene.
    pub fn is_splat(data: &PlyData) -> bool {
        data.column("opacity").is_some()
            && SCALE.iter().chain(&ROT).all(|n| data.column(n).is_some())
    }

    /// Wraps PLY data, locating the columns it needs.
    pub fn from_ply(data: PlyData, source: &Path) -> Result<GaussianSplats, GeomError> {
        let col = |n: &str| {
            data.column(n).ok_or_else(|| {
                GeomError::invalid(source, format!("3DGS PLY without the `{n}` property"))
            })
        };
        Ok(GaussianSplats {
            xyz: [col("x")?, col("y")?, col("z")?],
            scale: [col(SCALE[0])?, col(SCALE[1])?, col(SCALE[2])?],
            rot: [col(ROT[0])?, col(ROT[1])?, col(ROT[2])?, col(ROT[3])?],
            opacity: col("opacity")?,
            data,
        })
    }

    /// Number of Gaussians.
    pub fn len(&self) -> usize {
        self.data.vertex_count()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn value(&self, i: usize, c: usize) -> f64 {
        self.data.vertex_values[i * self.data.vertex_properties.len() + c]
    }

    /// Centre of Gaussian `i`.
    pub fn center(&self, i: usize) -> Vec3 {
        Vec3::new(
            self.value(i, self.xyz[0]),
            self.value(i, self.xyz[1]),
            self.value(i, self.xyz[2]),
        )
    }

    /// Standard deviations along the principal axes, exp(scale_k).
    pub fn scales(&self, i: usize) -> Vec3 {
        Vec3::new(
            self.value(i, self.scale[0]).exp(),
            self.value(i, self.scale[1]).exp(),
            self.value(i, self.scale[2]).exp(),
        )
    }

    /// Opacity in (0, 1): sigmoid of the stored logit.
    pub fn opacity(&self, i: usize) -> f64 {
        1.0 / (1.0 + (-self.value(i, self.opacity)).exp())
    }

    /// Rotation (normalised; identity for a zero quaternion).
    pub fn rotation(&self, i: usize) -> UnitQuaternion<f64> {
        let q = Quaternion::new(
            self.value(i, self.rot[0]),
            self.value(i, self.rot[1]),
            self.value(i, self.rot[2]),
            self.value(i, self.rot[3]),
        );
        if q.norm() > 0.0 && q.norm().is_finite() {
            UnitQuaternion::from_quaternion(q)
        } else {
            UnitQuaternion::identity()
        }
    }

    /// Σ = R S² Rᵀ of Gaussian `i`.
    pub fn covariance(&self, i: usize) -> Matrix3<f64> {
        let r = self.rotation(i).to_rotation_matrix().into_inner();
        let s = self.scales(i);
        r * Matrix3::from_diagonal(&s.component_mul(&s)) * r.transpose()
    }

    /// Finite centres and at least one Gaussian.
    pub fn validate(&self, source: &Path) -> Result<(), GeomError> {
        if self.is_empty() {
            return Err(GeomError::invalid(source, "the splat scene has no Gaussians"));
        }
        if let Some(i) = (0..self.len()).find(|&i| !self.center(i).iter().all(|c| c.is_finite())) {
            return Err(GeomError::invalid(
                source,
                format!("Gaussian {} has a non-finite centre", i + 1),
            ));
        }
        Ok(())
    }

    /// Writes the scene as binary little-endian PLY with every property as read.
    pub fn write(&self, path: &Path) -> Result<(), GeomError> {
        write_ply(path, &self.data)
    }
}
