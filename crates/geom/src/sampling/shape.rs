//! What one shape's sampling yields ([`ShapeSamples`]: surface, sharp-edge and interior
//! samples in the normalised frame), how densely ([`SamplingConfig`]), and the encoder's
//! and the loss's draws from it.

use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{sample_interior, sample_sharp_edges, sample_surface};
use crate::{GeomError, Normalization, TriMesh, Vec3};

/// How densely a shape is sampled. Counts, not physical sizes: the frame is normalised.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SamplingConfig {
    /// Area-weighted surface samples.
    pub surface_points: usize,
    /// Interior grid cells along the longest bounding-box side; the grid is refined
    /// automatically (up to 4×) for shapes so thin that fewer than 64 cells fall inside.
    pub interior_resolution: usize,
    /// Samples along sharp edges (dihedral angle above `sharp_angle_deg`).
    pub sharp_edge_points: usize,
    /// Dihedral angle that makes an edge sharp, degrees.
    pub sharp_angle_deg: f64,
}

impl Default for SamplingConfig {
    fn default() -> Self {
        SamplingConfig {
            surface_points: 2048,
            interior_resolution: 24,
            sharp_edge_points: 256,
            sharp_angle_deg: 15.0,
        }
    }
}

/// Surface samples with unit normals (from the face, so orientation follows the mesh).
#[derive(Debug, Clone, Default)]
pub struct SurfaceSamples {
    /// Sample positions.
    pub points: Vec<Vec3>,
    /// Unit face normals at the samples.
    pub normals: Vec<Vec3>,
}

/// Interior points, each standing for a volume; the volumes sum to the shape's volume.
#[derive(Debug, Clone, Default)]
pub struct InteriorSamples {
    /// Cell centres classified inside (winding number ≥ 0.5).
    pub points: Vec<Vec3>,
    /// Volume each point stands for, in the frame's units cubed.
    pub volumes: Vec<f64>,
}

impl InteriorSamples {
    /// Sum of the volumes.
    pub fn total_volume(&self) -> f64 {
        self.volumes.iter().sum()
    }
}

/// Everything sampled from one shape, in its normalised frame.
#[derive(Debug, Clone)]
pub struct ShapeSamples {
    /// Input units ↔ normalised frame.
    pub normalization: Normalization,
    /// Surface samples (normalised frame).
    pub surface: SurfaceSamples,
    /// Sharp-edge samples (normalised frame; empty for smooth shapes).
    pub sharp: SurfaceSamples,
    /// Interior samples (normalised frame, volumes in normalised units³).
    pub interior: InteriorSamples,
}

impl ShapeSamples {
    /// Normalises `mesh` and samples it. `source` names the shape in errors.
    pub fn from_mesh(
        mesh: &TriMesh,
        config: &SamplingConfig,
        seed: u64,
        source: &Path,
    ) -> Result<ShapeSamples, GeomError> {
        mesh.validate(source)?;
        let (lo, hi) = mesh.bounds();
        let extent = hi - lo;
        if extent.min() <= 1e-9 * extent.max() {
            let axis = ["x", "y", "z"][extent.imin()];
            return Err(GeomError::invalid(
                source,
                format!(
                    "the mesh is flat (zero thickness along {axis}): a solid needs a volume; give the sheet a thickness (a shell or a thin box)"
                ),
            ));
        }
        let normalization = Normalization::of_mesh(mesh);
        let unit = mesh.map_vertices(|v| normalization.to_unit(v));
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let surface = sample_surface(&unit, config.surface_points, &mut rng);
        let interior = sample_interior(&unit, config.interior_resolution, source)?;
        let sharp =
            sample_sharp_edges(&unit, config.sharp_edge_points, config.sharp_angle_deg, &mut rng);
        Ok(ShapeSamples { normalization, surface, sharp, interior })
    }
}

impl ShapeSamples {
    /// Samples a point cloud or splat centres (input units): the surface samples are drawn
    /// from the points (seeded), their normals come from `normals` or, without them, from
    /// a PCA of the 12 nearest points, oriented away from the centroid; `interior` is the
    /// cloud's occupancy interior in input units (see `occupancy.rs`). No sharp edges.
    pub fn from_cloud(
        points: &[Vec3],
        normals: Option<&[Vec3]>,
        interior: &InteriorSamples,
        config: &SamplingConfig,
        seed: u64,
        source: &Path,
    ) -> Result<ShapeSamples, GeomError> {
        if points.len() < 4 {
            return Err(GeomError::invalid(source, "fewer than 4 points: nothing to sample"));
        }
        let (lo, hi) = points
            .iter()
            .fold((Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY)), |(l, h), p| {
                (l.inf(p), h.sup(p))
            });
        let c = 0.5 * (lo + hi);
        let normalization = Normalization { center: [c.x, c.y, c.z], scale: 0.5 * (hi - lo).max() };
        if !(normalization.scale > 0.0 && normalization.scale.is_finite()) {
            return Err(GeomError::invalid(source, "the points have no extent"));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let picks: Vec<usize> =
            (0..config.surface_points).map(|_| rng.random_range(0..points.len())).collect();
        let unit: Vec<Vec3> = points.iter().map(|p| normalization.to_unit(p)).collect();
        let centroid = unit.iter().sum::<Vec3>() / unit.len() as f64;
        let estimated;
        let normals_of: &dyn Fn(usize) -> Vec3 = match normals {
            Some(n) => &move |i| n[i],
            None => {
                estimated = PcaNormals::new(&unit);
                &|i| estimated.normal(i)
            }
        };
        let mut surface = SurfaceSamples::default();
        for &i in &picks {
            let mut n = normals_of(i);
            if !(n.norm() > 0.0) || !n.iter().all(|v| v.is_finite()) {
                n = unit[i] - centroid;
            }
            let mut n = n.try_normalize(1e-300).unwrap_or(Vec3::y());
            if n.dot(&(unit[i] - centroid)) < 0.0 && normals.is_none() {
                n = -n;
            }
            surface.points.push(unit[i]);
            surface.normals.push(n);
        }
        let s3 = normalization.scale.powi(3);
        let interior = InteriorSamples {
            points: interior.points.iter().map(|p| normalization.to_unit(p)).collect(),
            volumes: interior.volumes.iter().map(|v| v / s3).collect(),
        };
        if interior.points.is_empty() {
            return Err(GeomError::invalid(source, "the occupancy found no interior"));
        }
        Ok(ShapeSamples { normalization, surface, sharp: SurfaceSamples::default(), interior })
    }
}

/// Normals of a point set by PCA of each point's 12 nearest neighbours (uniform grid).
struct PcaNormals<'a> {
    points: &'a [Vec3],
    cells: std::collections::HashMap<[i64; 3], Vec<usize>>,
    h: f64,
}

impl<'a> PcaNormals<'a> {
    fn new(points: &'a [Vec3]) -> PcaNormals<'a> {
        // About 8 points per cell for a surface-like cloud spanning [-1, 1]².
        let h = (2.0 * (8.0 / points.len() as f64).sqrt()).clamp(1e-4, 1.0);
        let mut cells: std::collections::HashMap<[i64; 3], Vec<usize>> = Default::default();
        for (i, p) in points.iter().enumerate() {
            cells.entry(Self::key(p, h)).or_default().push(i);
        }
        PcaNormals { points, cells, h }
    }

    fn key(p: &Vec3, h: f64) -> [i64; 3] {
        [(p.x / h).floor() as i64, (p.y / h).floor() as i64, (p.z / h).floor() as i64]
    }

    fn normal(&self, i: usize) -> Vec3 {
        let p = self.points[i];
        let k = Self::key(&p, self.h);
        let mut near: Vec<(f64, usize)> = Vec::new();
        for r in 1..=4i64 {
            near.clear();
            for dx in -r..=r {
                for dy in -r..=r {
                    for dz in -r..=r {
                        if let Some(list) = self.cells.get(&[k[0] + dx, k[1] + dy, k[2] + dz]) {
                            near.extend(
                                list.iter().map(|&j| ((self.points[j] - p).norm_squared(), j)),
                            );
                        }
                    }
                }
            }
            if near.len() >= 13 {
                break;
            }
        }
        near.sort_by(|a, b| a.0.total_cmp(&b.0));
        near.truncate(13);
        if near.len() < 3 {
            return Vec3::zeros();
        }
        let mean = near.iter().map(|(_, j)| self.points[*j]).sum::<Vec3>() / near.len() as f64;
        let mut cov = nalgebra::Matrix3::zeros();
        for (_, j) in &near {
            let d = self.points[*j] - mean;
            cov += d * d.transpose();
        }
        let eig = cov.symmetric_eigen();
        let imin =
            (0..3).min_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b])).unwrap_or(0);
        eig.eigenvectors.column(imin).into_owned()
    }
}

impl ShapeSamples {
    /// How many sharp-edge and surface samples an encoder input of `n` rows takes: ⌊n/8⌋
    /// sharp ones (as many as there are) and surface ones for the rest. Pre-training's
    /// random inputs draw in the same proportions as [`Self::encoder_input`].
    pub fn encoder_input_counts(&self, n: usize) -> (usize, usize) {
        let sharp = (n / 8).min(self.sharp.points.len());
        (sharp, (n - sharp).min(self.surface.points.len()))
    }

    /// The encoder's input: `n` samples with normals, a fixed rule so every stage (pre-
    /// training, training, runtime) feeds the same points — the first ⌊n/8⌋ sharp-edge
    /// samples (when the shape has sharp edges) and the first surface samples for the rest.
    /// Rows are `[x, y, z, nx, ny, nz]`, normalised frame.
    pub fn encoder_input(&self, n: usize) -> Vec<[f64; 6]> {
        let (sharp, surface) = self.encoder_input_counts(n);
        let row = |p: &Vec3, q: &Vec3| [p.x, p.y, p.z, q.x, q.y, q.z];
        self.sharp.points[..sharp]
            .iter()
            .zip(&self.sharp.normals)
            .map(|(p, q)| row(p, q))
            .chain(
                self.surface.points[..surface]
                    .iter()
                    .zip(&self.surface.normals)
                    .map(|(p, q)| row(p, q)),
            )
            .collect()
    }

    /// `n` points drawn with replacement, alternately from the surface and the interior
    /// samples (PAPER.md §3's loss points; the runtime's normalisation set uses the same
    /// rule so it sees the point distribution training saw).
    pub fn draw_mixed(&self, n: usize, rng: &mut impl Rng) -> Vec<Vec3> {
        (0..n)
            .map(|i| {
                if i % 2 == 0 || self.interior.points.is_empty() {
                    self.surface.points[rng.random_range(0..self.surface.points.len())]
                } else {
                    self.interior.points[rng.random_range(0..self.interior.points.len())]
                }
            })
            .collect()
    }
}
