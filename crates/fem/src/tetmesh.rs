//! Tetrahedral meshes of a solid by voxels: the cells of a regular grid whose centres are
//! inside, each split into six tetrahedra around its main diagonal (Kuhn), which conform
//! across neighbouring cells. Robust for any shape the inside test handles (open, multi-part,
//! self-intersecting meshes through winding numbers); the surface is staircased at the cell
//! size, which the convergence study accounts for.

use std::collections::HashMap;

use physskin_geom::{TriMesh, Vec3, WindingTree};
use rayon::prelude::*;

use crate::FemError;

/// Cells allowed in one mesh (≈ 6 M tets), so a bad resolution cannot exhaust memory.
pub const MAX_CELLS: usize = 1_000_000;

/// A tetrahedral mesh with positively oriented tets and its boundary triangles.
#[derive(Debug, Clone)]
pub struct TetMesh {
    /// Rest positions, metres.
    pub vertices: Vec<Vec3>,
    /// Vertex indices, each with det[b − a, c − a, d − a] > 0.
    pub tets: Vec<[usize; 4]>,
    /// Boundary faces, outward (counter-clockwise seen from outside).
    pub surface: Vec<[usize; 3]>,
    /// Cell side, metres.
    pub cell: f64,
}

/// The six tets of the unit cube around the diagonal 000 → 111; corners are bit-indexed
/// (x = 1, y = 2, z = 4).
const KUHN: [[usize; 4]; 6] =
    [[0, 1, 3, 7], [0, 1, 5, 7], [0, 2, 3, 7], [0, 2, 6, 7], [0, 4, 5, 7], [0, 4, 6, 7]];

impl TetMesh {
    /// Voxelises `[lo, hi]` with cells of side `cell`, keeping those whose centre is inside.
    pub fn voxelize(
        inside: &(dyn Fn(&Vec3) -> bool + Sync),
        lo: Vec3,
        hi: Vec3,
        cell: f64,
    ) -> Result<TetMesh, FemError> {
        Self::voxelize_conforming(inside, lo, hi, cell, &[])
    }

    /// As [`TetMesh::voxelize`], with the grid plane nearest to each `(axis, coordinate)`
    /// of `planes` moved onto it, so a box-shaped region (a clamp) is a union of whole
    /// cells and its boundary is a mesh boundary. Cells next to a moved plane are between
    /// ½ and 1½ cells wide.
    pub fn voxelize_conforming(
        inside: &(dyn Fn(&Vec3) -> bool + Sync),
        lo: Vec3,
        hi: Vec3,
        cell: f64,
        planes: &[(usize, f64)],
    ) -> Result<TetMesh, FemError> {
        let finite = lo.iter().chain(hi.iter()).all(|v| v.is_finite());
        if !(cell > 0.0 && cell.is_finite() && finite) {
            return Err(FemError::Mesh(format!(
                "cell = {cell} and bounds must be finite and positive"
            )));
        }
        let n: Vec<usize> =
            (0..3).map(|a| (((hi[a] - lo[a]) / cell).ceil() as usize).max(1)).collect();
        let cells = n[0].saturating_mul(n[1]).saturating_mul(n[2]);
        if cells > MAX_CELLS {
            return Err(FemError::Mesh(format!(
                "{cells} cells exceed {MAX_CELLS}; use a coarser resolution"
            )));
        }
        // Grid planes per axis, the nearest interior one moved onto each requested plane.
        let mut axes: [Vec<f64>; 3] =
            std::array::from_fn(|a| (0..=n[a]).map(|i| lo[a] + i as f64 * cell).collect());
        for &(a, x) in planes {
            let Some(line) = axes.get_mut(a) else { continue };
            let i = ((x - lo[a]) / cell).round();
            if i >= 1.0 && (i as usize) < line.len() - 1 {
                line[i as usize] = x;
            }
        }
        let corner = |i: usize, j: usize, k: usize| Vec3::new(axes[0][i], axes[1][j], axes[2][k]);
        let filled: Vec<bool> = (0..cells)
            .into_par_iter()
            .map(|c| {
                let (i, j, k) = (c % n[0], (c / n[0]) % n[1], c / (n[0] * n[1]));
                inside(&(0.5 * (corner(i, j, k) + corner(i + 1, j + 1, k + 1))))
            })
            .collect();
        let mut index: HashMap<(usize, usize, usize), usize> = HashMap::new();
        let mut vertices = Vec::new();
        let mut tets = Vec::new();
        for c in (0..cells).filter(|&c| filled[c]) {
            let (i, j, k) = (c % n[0], (c / n[0]) % n[1], c / (n[0] * n[1]));
            let ids: Vec<usize> = (0..8)
                .map(|b| {
                    let key = (i + (b & 1), j + ((b >> 1) & 1), k + ((b >> 2) & 1));
                    *index.entry(key).or_insert_with(|| {
                        vertices.push(corner(key.0, key.1, key.2));
                        vertices.len() - 1
                    })
                })
                .collect();
            for t in KUHN {
                let mut tet = t.map(|b| ids[b]);
                if signed_volume(&vertices, &tet) < 0.0 {
                    tet.swap(2, 3);
                }
                tets.push(tet);
            }
        }
        if tets.is_empty() {
            return Err(FemError::Mesh(format!(
                "no cell of side {cell} m has its centre inside the shape; use a finer resolution"
            )));
        }
        let surface = boundary(&tets);
        Ok(TetMesh { vertices, tets, surface, cell })
    }

    /// Voxelises a triangle mesh with `cells` cells along its longest side, inside by
    /// generalised winding number ≥ ½ (so open and self-intersecting meshes work).
    pub fn from_mesh(mesh: &TriMesh, cells: usize) -> Result<TetMesh, FemError> {
        let (lo, hi) = mesh.bounds();
        Self::from_mesh_with_cell(mesh, (hi - lo).max() / cells as f64)
    }

    /// Voxelises a triangle mesh with `cells` cells across its thinnest bounding extent
    /// (what resolves bending of beams and plates).
    pub fn from_mesh_through(mesh: &TriMesh, cells: usize) -> Result<TetMesh, FemError> {
        let (lo, hi) = mesh.bounds();
        Self::from_mesh_with_cell(mesh, (hi - lo).min() / cells as f64)
    }

    /// As [`TetMesh::from_mesh_through`], with grid planes moved onto `planes` (see
    /// [`TetMesh::voxelize_conforming`]): the accuracy study's truth clamps exactly the pin's
    /// box, not the node columns nearest to it.
    pub fn from_mesh_through_conforming(
        mesh: &TriMesh,
        cells: usize,
        planes: &[(usize, f64)],
    ) -> Result<TetMesh, FemError> {
        let (lo, hi) = mesh.bounds();
        Self::from_mesh_with_cell_conforming(mesh, (hi - lo).min() / cells as f64, planes)
    }

    /// Voxelises a triangle mesh with cells of side `cell` (m).
    pub fn from_mesh_with_cell(mesh: &TriMesh, cell: f64) -> Result<TetMesh, FemError> {
        Self::from_mesh_with_cell_conforming(mesh, cell, &[])
    }

    fn from_mesh_with_cell_conforming(
        mesh: &TriMesh,
        cell: f64,
        planes: &[(usize, f64)],
    ) -> Result<TetMesh, FemError> {
        let (lo, hi) = mesh.bounds();
        if !(cell > 0.0 && cell.is_finite()) {
            return Err(FemError::Mesh("cells must be at least 1".into()));
        }
        if !((hi - lo).min() > 0.0) {
            return Err(FemError::Mesh("the mesh is flat: it has no interior to mesh".into()));
        }
        let tree = WindingTree::new(mesh, physskin_geom::WINDING_BETA);
        let inside = |p: &Vec3| tree.winding(p) >= 0.5;
        Self::voxelize_conforming(&inside, lo, hi - Vec3::repeat(1e-9), cell, planes)
    }

    /// For each point, the tet whose barycentric coordinates are least negative among the
    /// tets of nearby cells, with those coordinates: the affine map of that tet carries the
    /// point along (exact inside, a short extrapolation for surface points the voxels miss).
    pub fn locate(&self, points: &[Vec3]) -> Vec<(usize, [f64; 4])> {
        let origin = self.vertices.iter().fold(Vec3::repeat(f64::INFINITY), |a, v| a.inf(v));
        let key = |p: &Vec3| {
            let c = (p - origin) / self.cell;
            (c.x.floor() as i64, c.y.floor() as i64, c.z.floor() as i64)
        };
        let mut cells: HashMap<(i64, i64, i64), Vec<usize>> = HashMap::new();
        for (e, t) in self.tets.iter().enumerate() {
            let centre = t.iter().map(|&i| self.vertices[i]).sum::<Vec3>() / 4.0;
            cells.entry(key(&centre)).or_default().push(e);
        }
        points
            .par_iter()
            .map(|p| {
                let (i, j, k) = key(p);
                let mut best = (0, [0.25; 4], f64::NEG_INFINITY);
                for reach in [1i64, 3, 8] {
                    for di in -reach..=reach {
                        for dj in -reach..=reach {
                            for dk in -reach..=reach {
                                for &e in cells.get(&(i + di, j + dj, k + dk)).into_iter().flatten()
                                {
                                    let b = self.barycentric(e, p);
                                    let worst = b.iter().copied().fold(f64::INFINITY, f64::min);
                                    if worst > best.2 {
                                        best = (e, b, worst);
                                    }
                                }
                            }
                        }
                    }
                    if best.2 > f64::NEG_INFINITY {
                        break;
                    }
                }
                (best.0, best.1)
            })
            .collect()
    }

    /// `x` (one position per vertex) evaluated at located points.
    pub fn interpolate(&self, x: &[Vec3], located: &[(usize, [f64; 4])]) -> Vec<Vec3> {
        located.iter().map(|(e, b)| (0..4).map(|v| b[v] * x[self.tets[*e][v]]).sum()).collect()
    }

    fn barycentric(&self, e: usize, p: &Vec3) -> [f64; 4] {
        let t = &self.tets[e];
        let x = &self.vertices;
        let m = physskin_sim::nalgebra::Matrix3::from_columns(&[
            x[t[1]] - x[t[0]],
            x[t[2]] - x[t[0]],
            x[t[3]] - x[t[0]],
        ]);
        let l = m.try_inverse().map_or(Vec3::repeat(f64::NAN), |inv| inv * (p - x[t[0]]));
        [1.0 - l.sum(), l.x, l.y, l.z]
    }

    /// Total rest volume, m³.
    pub fn volume(&self) -> f64 {
        self.tets.iter().map(|t| signed_volume(&self.vertices, t)).sum()
    }
}

pub(crate) fn signed_volume(x: &[Vec3], t: &[usize; 4]) -> f64 {
    (x[t[1]] - x[t[0]]).cross(&(x[t[2]] - x[t[0]])).dot(&(x[t[3]] - x[t[0]])) / 6.0
}

/// Faces that belong to exactly one tet, oriented outward.
fn boundary(tets: &[[usize; 4]]) -> Vec<[usize; 3]> {
    let mut count: HashMap<[usize; 3], ([usize; 3], u32)> = HashMap::new();
    for &[a, b, c, d] in tets {
        for f in [[a, c, b], [a, b, d], [a, d, c], [b, c, d]] {
            let mut key = f;
            key.sort_unstable();
            count.entry(key).or_insert((f, 0)).1 += 1;
        }
    }
    let mut out: Vec<[usize; 3]> =
        count.into_values().filter(|(_, n)| *n == 1).map(|(f, _)| f).collect();
    out.sort_unstable();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_is_filled_exactly_and_its_boundary_is_closed_and_outward() {
        let inside = |p: &Vec3| p.x.abs() < 0.5 && p.y.abs() < 0.25 && p.z.abs() < 0.1;
        let m = TetMesh::voxelize(
            &inside,
            Vec3::new(-0.5, -0.25, -0.1),
            Vec3::new(0.5, 0.25, 0.1),
            0.05,
        )
        .unwrap();
        assert_eq!(m.tets.len(), 6 * 20 * 10 * 4);
        assert!((m.volume() - 1.0 * 0.5 * 0.2).abs() < 1e-12);
        assert!(m.tets.iter().all(|t| signed_volume(&m.vertices, t) > 0.0));
        // Closed and outward: the divergence theorem gives the volume back from the surface.
        let from_surface: f64 = m
            .surface
            .iter()
            .map(|f| m.vertices[f[0]].dot(&m.vertices[f[1]].cross(&m.vertices[f[2]])) / 6.0)
            .sum();
        assert!((from_surface - m.volume()).abs() < 1e-12, "{from_surface}");
        assert_eq!(m.surface.len(), 2 * 2 * (20 * 10 + 20 * 4 + 10 * 4));
    }

    #[test]
    fn a_conforming_grid_puts_a_node_plane_on_the_clamp_and_keeps_the_volume() {
        let beam = physskin_geom::ProceduralShape::new(
            physskin_geom::ProceduralKind::Box,
            [0.8, 0.1, 0.1],
        )
        .mesh();
        // The accuracy study's clamp: the left 8 % of the beam, x ≤ −0.4 + 0.064.
        let x = -0.4 + 0.064;
        let m = TetMesh::from_mesh_through_conforming(&beam, 6, &[(0, x)]).unwrap();
        assert!((m.volume() - 0.8 * 0.01).abs() < 1e-9, "{}", m.volume());
        assert!(m.tets.iter().all(|t| signed_volume(&m.vertices, t) > 0.0));
        let on_plane = m.vertices.iter().filter(|v| (v.x - x).abs() < 1e-12).count();
        assert_eq!(on_plane, 7 * 7, "one full node plane at the clamp's edge");
        // A plane outside the bounds, or at the boundary, changes nothing.
        let plain = TetMesh::from_mesh_through(&beam, 6).unwrap();
        let same =
            TetMesh::from_mesh_through_conforming(&beam, 6, &[(0, 5.0), (1, -0.05)]).unwrap();
        assert_eq!(plain.vertices, same.vertices);
    }

    #[test]
    fn a_sphere_mesh_converges_in_volume_and_bad_sizes_are_refused() {
        let s =
            physskin_geom::ProceduralShape::new(physskin_geom::ProceduralKind::Sphere, [0.5; 3]);
        let exact = 4.0 / 3.0 * std::f64::consts::PI * 0.125;
        let err =
            |cells| (TetMesh::from_mesh(&s.mesh(), cells).unwrap().volume() - exact).abs() / exact;
        assert!(err(24) < 0.03 && err(24) < err(8), "{} {}", err(8), err(24));
        assert!(TetMesh::from_mesh(&s.mesh(), 0).is_err());
        let none = TetMesh::voxelize(&|_| false, Vec3::zeros(), Vec3::repeat(1.0), 0.5);
        assert!(none.unwrap_err().to_string().contains("finer"));
        let huge = TetMesh::voxelize(&|_| true, Vec3::zeros(), Vec3::repeat(1.0), 1e-4);
        assert!(huge.unwrap_err().to_string().contains("coarser"));
    }

    #[test]
    fn located_points_follow_an_affine_deformation_exactly() {
        let s = physskin_geom::ProceduralShape::new(
            physskin_geom::ProceduralKind::Torus,
            [0.4, 0.15, 0.0],
        );
        let surface = s.mesh();
        let m = TetMesh::from_mesh(&surface, 12).unwrap();
        let a = physskin_sim::nalgebra::Matrix3::new(1.1, 0.2, 0.0, -0.1, 0.9, 0.3, 0.0, 0.1, 1.2);
        let moved: Vec<Vec3> =
            m.vertices.iter().map(|v| a * v + Vec3::new(0.1, 0.2, 0.3)).collect();
        let at = m.interpolate(&moved, &m.locate(&surface.vertices));
        for (p, q) in surface.vertices.iter().zip(&at) {
            assert!((a * p + Vec3::new(0.1, 0.2, 0.3) - q).norm() < 1e-9);
        }
    }
}
