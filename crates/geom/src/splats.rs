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

    /// Unit normal of Gaussian `i`: its shortest principal axis (a splat is a disc).
    pub fn normal(&self, i: usize) -> Vec3 {
        let s = self.scales(i);
        let k = if s.x <= s.y && s.x <= s.z {
            0
        } else if s.y <= s.z {
            1
        } else {
            2
        };
        self.rotation(i).to_rotation_matrix().into_inner().column(k).into_owned()
    }

    /// Moves Gaussian `i` to `center` with covariance `cov` (symmetric PSD), re-deriving
    /// its log scales and rotation quaternion from the eigen-decomposition (a proper
    /// rotation; eigenvalues floored at 1e-24 so a collapsed axis stays finite). Every other
    /// property is left as it was.
    pub fn set_center_covariance(&mut self, i: usize, center: &Vec3, cov: &Matrix3<f64>) {
        let sym = 0.5 * (cov + cov.transpose());
        let eig = sym.symmetric_eigen();
        let mut r = eig.eigenvectors;
        if r.determinant() < 0.0 {
            r.column_mut(2).neg_mut();
        }
        let q = UnitQuaternion::from_matrix(&r);
        let p = self.data.vertex_properties.len();
        let row = &mut self.data.vertex_values[i * p..(i + 1) * p];
        for k in 0..3 {
            row[self.xyz[k]] = center[k];
            row[self.scale[k]] = 0.5 * eig.eigenvalues[k].max(1e-24).ln();
        }
        let qv = [q.w, q.i, q.j, q.k];
        for k in 0..4 {
            row[self.rot[k]] = qv[k];
        }
    }

    /// A splat scene of flat Gaussians on a surface: one disc per sample (tangent scale
    /// `radius`, normal scale `radius`/10), coloured by the normal, opacity 0.9; standard
    /// 3DGS properties with SH degree 0. For fixtures and demos.
    pub fn from_surface(points: &[Vec3], normals: &[Vec3], radius: f64) -> GaussianSplats {
        let names = [
            "x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0",
            "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3",
        ];
        let mut values = Vec::with_capacity(points.len() * names.len());
        for (p, n) in points.iter().zip(normals) {
            let n = n.try_normalize(1e-300).unwrap_or(Vec3::z());
            // Rotation taking ẑ to n: the disc's thin axis is scale_2.
            let q = UnitQuaternion::rotation_between(&Vec3::z(), &n).unwrap_or_else(|| {
                UnitQuaternion::from_axis_angle(&Vec3::x_axis(), std::f64::consts::PI)
            });
            let (ls, lt) = (radius.ln(), (0.1 * radius).ln());
            // SH degree 0: colour c = 0.5 + 0.2821 f_dc.
            let dc = n.map(|v| (0.5 * v) / 0.282_094_8);
            values.extend_from_slice(&[
                p.x, p.y, p.z, n.x, n.y, n.z, dc.x, dc.y, dc.z, 2.197, ls, ls, lt, q.w, q.i, q.j,
                q.k,
            ]);
        }
        let data = PlyData {
            vertex_properties: names
                .iter()
                .map(|n| (n.to_string(), crate::io::PlyScalar::F32))
                .collect(),
            vertex_values: values,
            faces: Vec::new(),
        };
        GaussianSplats {
            xyz: [0, 1, 2],
            scale: [10, 11, 12],
            rot: [13, 14, 15, 16],
            opacity: 9,
            data,
        }
    }

    /// Writes the scene as binary little-endian PLY with every property as read.
    pub fn write(&self, path: &Path) -> Result<(), GeomError> {
        write_ply(path, &self.data)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn covariance_round_trips_through_scales_and_rotation() {
        let pts = vec![Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 0.0, 0.0)];
        let nrm = vec![Vec3::new(0.0, 1.0, 0.0), Vec3::new(1.0, 1.0, 0.0)];
        let mut s = GaussianSplats::from_surface(&pts, &nrm, 0.05);
        assert!(
            (s.normal(1) - nrm[1].normalize()).norm() < 1e-9
                || (s.normal(1) + nrm[1].normalize()).norm() < 1e-9
        );
        // A sheared covariance F Σ Fᵀ is represented exactly after the write-back.
        let f = Matrix3::new(1.2, 0.3, 0.0, 0.0, 0.9, 0.1, 0.05, 0.0, 1.1);
        let target = f * s.covariance(0) * f.transpose();
        s.set_center_covariance(0, &Vec3::new(0.5, 0.5, 0.5), &target);
        assert!((s.covariance(0) - target).norm() < 1e-9 * target.norm());
        assert_eq!(s.center(0), Vec3::new(0.5, 0.5, 0.5));
        assert!((s.opacity(0) - 0.9).abs() < 1e-3);
    }
}
