//! Samples the network and the simulator need (PAPER.md §4): area-weighted surface points
//! with normals (the encoder's input and half of the loss points) and interior points with a
//! volume each (the other half, and the cubature pool), all in the normalised frame.

use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::{GeomError, Normalization, TriMesh, Vec3, winding_numbers};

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

/// Samples along sharp edges: edges shared by two faces whose normals differ by more than
/// `angle_deg` (PAPER.md §4 uses 15°), placed uniformly by length; the normal of a sample is
/// the mean of the two face normals. Empty for smooth meshes.
pub fn sample_sharp_edges(
    mesh: &TriMesh,
    count: usize,
    angle_deg: f64,
    rng: &mut impl Rng,
) -> SurfaceSamples {
    use std::collections::HashMap;
    let mut faces_of: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
    for (f, tri) in mesh.faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            faces_of.entry((a.min(b), a.max(b))).or_default().push(f);
        }
    }
    let cos_limit = angle_deg.to_radians().cos();
    let unit = |f: usize| {
        let n = mesh.face_cross(f);
        let l = n.norm();
        if l > 0.0 { n / l } else { Vec3::zeros() }
    };
    let mut edges: Vec<(Vec3, Vec3, Vec3)> = faces_of
        .iter()
        .filter(|(_, fs)| fs.len() == 2)
        .filter_map(|(&(a, b), fs)| {
            let (n0, n1) = (unit(fs[0]), unit(fs[1]));
            (n0.dot(&n1) < cos_limit).then(|| {
                let n = n0 + n1;
                let n = if n.norm() > 0.0 { n.normalize() } else { n0 };
                (mesh.vertices[a as usize], mesh.vertices[b as usize], n)
            })
        })
        .collect();
    // HashMap order is random; sort so the same mesh and seed give the same samples.
    edges.sort_by(|x, y| {
        (x.0.x, x.0.y, x.0.z, x.1.x, x.1.y, x.1.z)
            .partial_cmp(&(y.0.x, y.0.y, y.0.z, y.1.x, y.1.y, y.1.z))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let mut out = SurfaceSamples::default();
    let mut cumulative = Vec::with_capacity(edges.len());
    let mut acc = 0.0;
    for (a, b, _) in &edges {
        acc += (b - a).norm();
        cumulative.push(acc);
    }
    if edges.is_empty() || !(acc > 0.0) {
        return out;
    }
    for _ in 0..count {
        let r = rng.random::<f64>() * acc;
        let e = cumulative.partition_point(|&c| c < r).min(edges.len() - 1);
        let (a, b, n) = edges[e];
        out.points.push(a + (b - a) * rng.random::<f64>());
        out.normals.push(n);
    }
    out
}

/// Area-weighted random surface samples.
pub fn sample_surface(mesh: &TriMesh, count: usize, rng: &mut impl Rng) -> SurfaceSamples {
    let mut cumulative = Vec::with_capacity(mesh.faces.len());
    let mut acc = 0.0;
    for f in 0..mesh.faces.len() {
        acc += mesh.face_cross(f).norm();
        cumulative.push(acc);
    }
    let mut out = SurfaceSamples::default();
    for _ in 0..count {
        let r = rng.random::<f64>() * acc;
        let f = cumulative.partition_point(|&c| c < r).min(mesh.faces.len() - 1);
        let [a, b, c] = mesh.corners(f);
        let (mut u, mut v) = (rng.random::<f64>(), rng.random::<f64>());
        if u + v > 1.0 {
            u = 1.0 - u;
            v = 1.0 - v;
        }
        out.points.push(a + (b - a) * u + (c - a) * v);
        let n = mesh.face_cross(f);
        let len = n.norm();
        out.normals.push(if len > 0.0 { n / len } else { Vec3::zeros() });
    }
    out
}

/// Winding-number threshold for "inside". Points exactly on a surface have |w| = 1/2, so a
/// hair above it keeps grid centres that happen to lie on a sheet from counting as volume.
const INSIDE: f64 = 0.5 + 1e-9;

/// Cell centres of a regular grid over the bounding box whose |winding number| is ≥ 0.5,
/// each with an equal share of the volume (the exact volume for closed meshes)
/// (the absolute value, so a mesh with consistently inverted faces still has an inside;
/// see `INSIDE`).
/// `resolution` cells span the longest side; thin shapes get a finer grid until at least 64
/// cells are inside (up to 4× finer), else this is an error naming `source`.
pub fn sample_interior(
    mesh: &TriMesh,
    resolution: usize,
    source: &Path,
) -> Result<InteriorSamples, GeomError> {
    let (lo, hi) = mesh.bounds();
    let extent = hi - lo;
    for refine in [1usize, 2, 4] {
        let res = resolution.max(2) * refine;
        let h = extent.max() / res as f64;
        let dims = extent.map(|e| grid_cells(e, h));
        let origin = 0.5 * (lo + hi) - 0.5 * h * dims.map(|d| d as f64);
        let mut queries = Vec::with_capacity(dims.x * dims.y * dims.z);
        for i in 0..dims.x {
            for j in 0..dims.y {
                for k in 0..dims.z {
                    queries.push(
                        origin + h * Vec3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5),
                    );
                }
            }
        }
        let w = winding_numbers(mesh, &queries);
        let points: Vec<Vec3> =
            queries.into_iter().zip(&w).filter(|(_, w)| w.abs() > INSIDE).map(|(p, _)| p).collect();
        if points.len() >= 64 || refine == 4 && !points.is_empty() {
            let mut cell = h * h * h;
            // A closed mesh knows its volume exactly (divergence theorem); rescale the cells
            // to it when the grid is merely coarse (within 10 %). A larger gap means
            // overlapping parts, whose doubly counted volume must not leak in.
            let grid = cell * points.len() as f64;
            if mesh.is_watertight() {
                let exact = mesh.signed_volume().abs();
                if (grid - exact).abs() < 0.1 * exact {
                    cell *= exact / grid;
                }
            }
            return Ok(InteriorSamples { volumes: vec![cell; points.len()], points });
        }
    }
    Err(GeomError::invalid(
        source,
        "the mesh encloses no volume (no grid point has |winding number| ≥ 0.5); \
         is it a single open sheet? Close it or give it thickness",
    ))
}

/// Cells of side `h` that cover an extent `e`: ⌈e/h⌉, except that a ratio within round-off
/// of a whole number counts as that number. 0.25 / (2/24) evaluates to 3.0000000000000004;
/// a plain ceiling then adds a fourth row whose centres lie exactly on the two faces, where
/// the winding number is ½ ± round-off, and the volume and second moment come out too large.
pub fn grid_cells(e: f64, h: f64) -> usize {
    let ratio = e / h;
    let whole = ratio.round();
    let cells = if (ratio - whole).abs() <= 1e-9 * whole.max(1.0) { whole } else { ratio.ceil() };
    (cells as usize).max(1)
}

/// Greedy farthest-point sampling: `k` indices into `points`, starting from the point
/// farthest from the centroid (ties broken by coordinates), so the chosen set does not
/// depend on the order of the input.
pub fn farthest_point_indices(points: &[Vec3], k: usize) -> Vec<usize> {
    if points.is_empty() {
        return Vec::new();
    }
    let centroid = points.iter().sum::<Vec3>() / points.len() as f64;
    let key = |p: &Vec3| ((p - centroid).norm_squared(), p.x, p.y, p.z);
    let start = (0..points.len())
        .max_by(|&a, &b| {
            key(&points[a]).partial_cmp(&key(&points[b])).unwrap_or(std::cmp::Ordering::Equal)
        })
        .unwrap_or(0);
    let k = k.min(points.len());
    let mut chosen = Vec::with_capacity(k);
    let mut dist = vec![f64::INFINITY; points.len()];
    let mut next = start;
    for _ in 0..k {
        chosen.push(next);
        let p = points[next];
        let mut best = (0, -1.0);
        for (i, q) in points.iter().enumerate() {
            let d = (q - p).norm_squared();
            if d < dist[i] {
                dist[i] = d;
            }
            // Ties go to the larger coordinates, so the order of the input does not matter.
            let q_key = (q.x, q.y, q.z);
            let b = &points[best.0];
            if dist[i] > best.1 || dist[i] == best.1 && q_key > (b.x, b.y, b.z) {
                best = (i, dist[i]);
            }
        }
        next = best.0;
    }
    chosen
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ProceduralKind, ProceduralShape};

    #[test]
    fn interior_volumes_match_analytic_volumes_within_two_percent() {
        use std::f64::consts::PI;
        // Fine tessellations, so the polygonal error of the meshes stays well below 2 %.
        let profile: Vec<(f64, f64)> = (0..=64)
            .map(|i| {
                let t = -PI / 2.0 + PI * i as f64 / 64.0;
                (0.5 * t.cos(), 0.5 * t.sin())
            })
            .collect();
        let sphere = crate::primitives::revolve(&profile, 128);
        let torus = crate::primitives::torus_mesh(0.3, 0.1, 128, 64);
        let cube = ProceduralShape::new(ProceduralKind::Box, [0.6, 0.4, 0.5]).mesh();
        for (name, mesh, exact) in [
            ("sphere", sphere, 4.0 / 3.0 * PI * 0.125),
            ("torus", torus, 2.0 * PI * PI * 0.3 * 0.01),
            ("box", cube, 0.6 * 0.4 * 0.5),
        ] {
            let s = sample_interior(&mesh, 32, Path::new(name)).unwrap();
            let rel = (s.total_volume() - exact).abs() / exact;
            assert!(
                rel < 0.02,
                "{name}: sampled {} vs analytic {exact} ({:.2} %)",
                s.total_volume(),
                100.0 * rel
            );
        }
    }

    #[test]
    fn boxes_of_whole_cells_get_their_exact_volume_and_second_moment() {
        // The sides are whole numbers of cells at each resolution (the longest side has
        // `res` cells), at offsets that make e/h come out a hair above or below the whole
        // number in floating point. The midpoint rule's second moment is low by 1/n² for n
        // cells across a side, so every side has at least 8.
        let cases = [
            ([2.0, 2.0 / 3.0, 1.0], 24usize),
            ([2.0, 2.0 / 3.0, 1.0], 48),
            ([2.0, 0.25, 0.25], 64),
            ([0.8, 0.1, 0.1], 64), // the accuracy study's beam, in metres
            ([0.3, 0.6, 0.45], 40),
        ];
        for (dims, res) in cases {
            for offset in [[0.0, 0.0, 0.0], [0.37, -1.3, 2.9], [1e3, 0.1, -7.7]] {
                let mut m = ProceduralShape::new(ProceduralKind::Box, dims).mesh();
                m.vertices.iter_mut().for_each(|v| *v += Vec3::from(offset));
                let s = sample_interior(&m, res, Path::new("box")).unwrap();
                let exact = dims[0] * dims[1] * dims[2];
                let v = s.total_volume();
                assert!((v - exact).abs() < 1e-9 * exact, "res {res} {offset:?}: {v} vs {exact}");
                // No rescaling hid a wrong count: the cells alone give the volume.
                let h = dims.iter().copied().fold(0.0, f64::max) / res as f64;
                let cells = dims.map(|d| (d / h).round() as usize);
                assert_eq!(s.points.len(), cells[0] * cells[1] * cells[2], "res {res} {offset:?}");
                for axis in 0..3 {
                    let c = offset[axis];
                    let second: f64 = s
                        .points
                        .iter()
                        .zip(&s.volumes)
                        .map(|(p, w)| w * (p[axis] - c).powi(2))
                        .sum();
                    let exact2 = exact * dims[axis] * dims[axis] / 12.0;
                    let rel = (second - exact2).abs() / exact2;
                    assert!(rel < 0.02, "res {res} {offset:?} axis {axis}: {:.2} %", 100.0 * rel);
                }
            }
        }
    }

    #[test]
    fn grid_cells_forgives_round_off_only() {
        assert_eq!(grid_cells(0.25, 2.0 / 24.0), 3);
        assert_eq!(grid_cells(0.6000000000000001, 0.2), 3);
        assert_eq!(grid_cells(0.61, 0.2), 4);
        assert_eq!(grid_cells(0.59, 0.2), 3);
        assert_eq!(grid_cells(0.0, 0.2), 1);
    }

    #[test]
    fn interior_volume_matches_sphere() {
        let m = ProceduralShape::new(ProceduralKind::Sphere, [1.0, 1.0, 1.0]).mesh();
        let s = sample_interior(&m, 24, Path::new("sphere")).unwrap();
        let exact = m.signed_volume();
        let rel = (s.total_volume() - exact).abs() / exact;
        assert!(rel < 0.03, "grid volume {} vs mesh volume {exact}", s.total_volume());
    }

    #[test]
    fn inverted_orientation_still_has_an_inside() {
        let mut m = ProceduralShape::new(ProceduralKind::Sphere, [1.0, 1.0, 1.0]).mesh();
        m.faces.iter_mut().for_each(|f| f.swap(1, 2));
        let s = sample_interior(&m, 12, Path::new("inverted")).unwrap();
        assert!(s.total_volume() > 3.5, "{}", s.total_volume());
    }

    #[test]
    fn open_sheet_is_refused_with_a_reason() {
        let m = TriMesh {
            vertices: vec![
                Vec3::new(0.0, 0.0, 0.0),
                Vec3::new(1.0, 0.0, 0.3),
                Vec3::new(0.0, 1.0, 0.7),
            ],
            faces: vec![[0, 1, 2]],
        };
        let e = sample_interior(&m, 8, Path::new("sheet.obj")).unwrap_err().to_string();
        assert!(e.contains("sheet.obj") && e.contains("encloses no volume"), "{e}");
    }

    #[test]
    fn thin_plate_gets_refined_grid() {
        let m = ProceduralShape::new(ProceduralKind::Plate, [1.0, 0.02, 1.0]).mesh();
        let s = sample_interior(&m, 16, Path::new("plate")).unwrap();
        assert!(s.points.len() >= 64, "{}", s.points.len());
    }

    #[test]
    fn surface_samples_lie_on_the_surface_with_unit_normals() {
        let m = ProceduralShape::new(ProceduralKind::Box, [2.0, 2.0, 2.0]).mesh();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let s = sample_surface(&m, 500, &mut rng);
        for (p, n) in s.points.iter().zip(&s.normals) {
            assert!((p.amax() - 1.0).abs() < 1e-9);
            assert!((n.norm() - 1.0).abs() < 1e-9);
            // Outward normal: points along the coordinate that sits on the face.
            assert!(n.dot(p) > 0.0);
        }
    }

    #[test]
    fn sharp_edges_of_a_box_but_not_of_a_sphere() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let b = ProceduralShape::new(ProceduralKind::Box, [2.0, 2.0, 2.0]).mesh();
        let s = sample_sharp_edges(&b, 300, 15.0, &mut rng);
        assert_eq!(s.points.len(), 300);
        // Every sample lies on a cube edge: two coordinates at ±1.
        for p in &s.points {
            assert!(p.iter().filter(|c| (c.abs() - 1.0).abs() < 1e-9).count() >= 2, "{p:?}");
        }
        let sphere = ProceduralShape::new(ProceduralKind::Sphere, [1.0, 1.0, 1.0]).mesh();
        assert!(sample_sharp_edges(&sphere, 300, 15.0, &mut rng).points.is_empty());
    }

    #[test]
    fn fps_spreads_points() {
        let pts: Vec<Vec3> = (0..100).map(|i| Vec3::new(i as f64, 0.0, 0.0)).collect();
        let idx = farthest_point_indices(&pts, 3);
        // Both ends are farthest from the centroid; the tie goes to the larger coordinate.
        assert_eq!(idx, vec![99, 0, 50]);
        let mut rev = pts.clone();
        rev.reverse();
        let picked: Vec<f64> = farthest_point_indices(&rev, 3).iter().map(|&i| rev[i].x).collect();
        assert_eq!(picked, vec![99.0, 0.0, 50.0], "the chosen set must not depend on input order");
    }
}
