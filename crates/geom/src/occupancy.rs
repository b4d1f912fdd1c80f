//! Inside test for point clouds and Gaussian splats, which have no surface to take a
//! winding number of: voxel occupancy with a morphological closing.
//!
//! 1. Mark every grid cell that holds a point (for splats: every cell within the 2σ box of
//!    a Gaussian with opacity ≥ 0.05, boxes capped at 2 cells each way so floaters cannot
//!    flood the grid) — the shell.
//! 2. Dilate the shell by one cell (closes holes up to two cells wide in a scan).
//! 3. Flood-fill the outside from the grid border; everything not reached is inside.
//! 4. Erode the inside by one cell where it touches the outside (undoes the dilation).
//!
//! The result is the same [`InteriorSamples`] the mesh path produces (cell centres, cell
//! volumes; shell cells count half, as they straddle the surface), so everything
//! downstream treats both alike.

use std::collections::VecDeque;
use std::path::Path;

use crate::{GaussianSplats, GeomError, InteriorSamples, Vec3};

/// The inside of a point set on a regular grid, after the closing above: what the bake
/// samples ([`OccupancyGrid::interior`]) and what the accuracy study's FEM reference
/// meshes ([`OccupancyGrid::contains`]), so both see the same solid.
#[derive(Debug, Clone)]
pub struct OccupancyGrid {
    origin: Vec3,
    /// Cell side, in the points' units.
    pub cell: f64,
    dims: [usize; 3],
    /// 0 = outside, 1 = shell (a cell holding a point), 2 = interior.
    state: Vec<u8>,
}

impl OccupancyGrid {
    /// The grid of a point set; `extents` (per point, half-size of the box it covers)
    /// defaults to a point. `resolution` cells span the longest side.
    pub fn of_points(
        points: &[Vec3],
        extents: Option<&[Vec3]>,
        resolution: usize,
        source: &Path,
    ) -> Result<OccupancyGrid, GeomError> {
        if points.is_empty() {
            return Err(GeomError::invalid(source, "no points to take an occupancy of"));
        }
        let (lo, hi) = points
            .iter()
            .fold((Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY)), |(l, h), p| {
                (l.inf(p), h.sup(p))
            });
        let h = (hi - lo).max() / resolution.max(4) as f64;
        if !(h > 0.0) {
            return Err(GeomError::invalid(source, "all points coincide: the cloud has no extent"));
        }
        let pad = 3.0;
        let origin = lo - Vec3::repeat(pad * h);
        let cells = Cells { n: ((hi - lo) / h).map(|e| e.ceil() as usize + 2 * pad as usize + 1) };
        let shell = cells.shell(points, extents, origin, h);
        let dilated = cells.dilate(&shell);
        let outside = cells.outside(&dilated);
        let state = cells.classify(&shell, &outside);
        let n = cells.n;
        Ok(OccupancyGrid { origin, cell: h, dims: [n.x, n.y, n.z], state })
    }

    /// The grid of a splat scene (2σ boxes of Gaussians with opacity ≥ 0.05).
    pub fn of_splats(
        splats: &GaussianSplats,
        resolution: usize,
        source: &Path,
    ) -> Result<OccupancyGrid, GeomError> {
        let keep: Vec<usize> = (0..splats.len()).filter(|&i| splats.opacity(i) >= 0.05).collect();
        if keep.is_empty() {
            return Err(GeomError::invalid(
                source,
                "every Gaussian has opacity below 0.05: nothing to fill",
            ));
        }
        let centers: Vec<Vec3> = keep.iter().map(|&i| splats.center(i)).collect();
        let extents: Vec<Vec3> = keep
            .iter()
            .map(|&i| {
                let cov = splats.covariance(i);
                Vec3::new(cov[(0, 0)], cov[(1, 1)], cov[(2, 2)])
                    .map(|v| if v.is_finite() { 2.0 * v.max(0.0).sqrt() } else { 0.0 })
            })
            .collect();
        Self::of_points(&centers, Some(&extents), resolution, source)
    }

    /// Whether `p` lies in a cell of the solid (shell or interior).
    pub fn contains(&self, p: &Vec3) -> bool {
        let c = (p - self.origin) / self.cell;
        if !c.iter().all(|v| *v >= 0.0 && v.is_finite()) {
            return false;
        }
        let [i, j, k] = [0, 1, 2].map(|a| c[a].floor() as usize);
        let [nx, ny, nz] = self.dims;
        i < nx && j < ny && k < nz && self.state[(i * ny + j) * nz + k] != 0
    }

    /// The solid's cells as interior samples: cell centres and volumes, shell cells half
    /// (they straddle the surface: on average half of each is inside).
    pub fn interior(&self) -> InteriorSamples {
        let [nx, ny, nz] = self.dims;
        let h = self.cell;
        let volume = h * h * h;
        let mut result = InteriorSamples::default();
        for i in 0..nx {
            for j in 0..ny {
                for k in 0..nz {
                    let s = self.state[(i * ny + j) * nz + k];
                    if s == 0 {
                        continue;
                    }
                    result.points.push(
                        self.origin + h * Vec3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5),
                    );
                    result.volumes.push(if s == 1 { 0.5 * volume } else { volume });
                }
            }
        }
        result
    }
}

/// Interior cells of a point set ([`OccupancyGrid::of_points`]'s samples).
pub fn occupancy_interior(
    points: &[Vec3],
    extents: Option<&[Vec3]>,
    resolution: usize,
    source: &Path,
) -> Result<InteriorSamples, GeomError> {
    Ok(OccupancyGrid::of_points(points, extents, resolution, source)?.interior())
}

/// [`occupancy_interior`] of a splat scene (2σ boxes of Gaussians with opacity ≥ 0.05).
pub fn splat_interior(
    splats: &GaussianSplats,
    resolution: usize,
    source: &Path,
) -> Result<InteriorSamples, GeomError> {
    Ok(OccupancyGrid::of_splats(splats, resolution, source)?.interior())
}

/// The cell lattice of [`OccupancyGrid::of_points`] while it is built: `n` cells per axis,
/// indexed (i · n_y + j) · n_z + k, and the steps of the closing (module docs).
struct Cells {
    n: nalgebra::Vector3<usize>,
}

impl Cells {
    /// The index of cell (i, j, k).
    fn id(&self, i: usize, j: usize, k: usize) -> usize {
        (i * self.n.y + j) * self.n.z + k
    }

    /// The face neighbours of cell (i, j, k) inside the lattice.
    fn neighbours(&self, i: usize, j: usize, k: usize) -> Vec<(usize, usize, usize)> {
        let n = self.n;
        let mut out = Vec::with_capacity(6);
        if i > 0 {
            out.push((i - 1, j, k));
        }
        if j > 0 {
            out.push((i, j - 1, k));
        }
        if k > 0 {
            out.push((i, j, k - 1));
        }
        if i + 1 < n.x {
            out.push((i + 1, j, k));
        }
        if j + 1 < n.y {
            out.push((i, j + 1, k));
        }
        if k + 1 < n.z {
            out.push((i, j, k + 1));
        }
        out
    }

    /// Step 1: the cells holding a point, or within its extent (capped at 2 cells each way),
    /// on the lattice of spacing `h` from `origin`.
    fn shell(&self, points: &[Vec3], extents: Option<&[Vec3]>, origin: Vec3, h: f64) -> Vec<bool> {
        let n = self.n;
        let cell = |p: &Vec3| ((p - origin) / h).map(|c| c.floor().max(0.0) as usize);
        let mut shell = vec![false; n.x * n.y * n.z];
        for (pi, p) in points.iter().enumerate() {
            let c = cell(p);
            let r =
                extents.map_or(Vec3::zeros(), |e| e[pi]).map(|e| ((e / h).ceil() as usize).min(2));
            for i in c.x.saturating_sub(r.x)..=(c.x + r.x).min(n.x - 1) {
                for j in c.y.saturating_sub(r.y)..=(c.y + r.y).min(n.y - 1) {
                    for k in c.z.saturating_sub(r.z)..=(c.z + r.z).min(n.z - 1) {
                        shell[self.id(i, j, k)] = true;
                    }
                }
            }
        }
        shell
    }

    /// Step 2: the shell dilated by one cell.
    fn dilate(&self, shell: &[bool]) -> Vec<bool> {
        let n = self.n;
        let mut dilated = shell.to_vec();
        for i in 0..n.x {
            for j in 0..n.y {
                for k in 0..n.z {
                    if shell[self.id(i, j, k)] {
                        for (a, b, c) in self.neighbours(i, j, k) {
                            dilated[self.id(a, b, c)] = true;
                        }
                    }
                }
            }
        }
        dilated
    }

    /// Step 3: the cells the outside reaches from the corner cell without crossing `dilated`.
    fn outside(&self, dilated: &[bool]) -> Vec<bool> {
        let mut outside = vec![false; dilated.len()];
        let mut queue = VecDeque::from([(0usize, 0usize, 0usize)]);
        outside[0] = true;
        while let Some((i, j, k)) = queue.pop_front() {
            for (a, b, c) in self.neighbours(i, j, k) {
                let x = self.id(a, b, c);
                if !outside[x] && !dilated[x] {
                    outside[x] = true;
                    queue.push_back((a, b, c));
                }
            }
        }
        outside
    }

    /// Step 4: each cell's state (0 outside, 1 shell, 2 interior), the dilation eroded
    /// where it touches the outside.
    fn classify(&self, shell: &[bool], outside: &[bool]) -> Vec<u8> {
        let n = self.n;
        let mut state = vec![0u8; shell.len()];
        for i in 0..n.x {
            for j in 0..n.y {
                for k in 0..n.z {
                    let x = self.id(i, j, k);
                    if outside[x] {
                        continue;
                    }
                    // Erosion: a dilation-only cell next to the outside goes back outside.
                    if !shell[x]
                        && self
                            .neighbours(i, j, k)
                            .iter()
                            .any(|&(a, b, c)| outside[self.id(a, b, c)])
                    {
                        continue;
                    }
                    state[x] = if shell[x] { 1 } else { 2 };
                }
            }
        }
        state
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ProceduralKind, ProceduralShape, sample_surface};
    use rand::SeedableRng;

    #[test]
    fn a_scanned_sphere_fills_to_its_volume() {
        let m = ProceduralShape::new(ProceduralKind::Sphere, [0.5, 0.5, 0.5]).mesh();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let scan = sample_surface(&m, 20_000, &mut rng);
        let s = occupancy_interior(&scan.points, None, 32, Path::new("scan")).unwrap();
        let exact = m.signed_volume();
        let rel = (s.total_volume() - exact) / exact;
        assert!(rel.abs() < 0.04, "occupancy volume {} vs {exact}", s.total_volume());
    }

    #[test]
    fn the_grid_contains_its_interior_samples_and_not_the_outside() {
        let m = ProceduralShape::new(ProceduralKind::Sphere, [0.5, 0.5, 0.5]).mesh();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let scan = sample_surface(&m, 20_000, &mut rng);
        let grid = OccupancyGrid::of_points(&scan.points, None, 24, Path::new("scan")).unwrap();
        let samples = grid.interior();
        assert!(samples.points.iter().all(|p| grid.contains(p)));
        for outside in [Vec3::new(0.4, 0.4, 0.4), Vec3::new(2.0, 0.0, 0.0), Vec3::repeat(-9.0)] {
            assert!(!grid.contains(&outside), "{outside:?} lies outside the sphere");
        }
        assert!(grid.contains(&Vec3::zeros()));
    }
}
