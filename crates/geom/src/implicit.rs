//! Implicit surfaces → closed triangle meshes by naive surface nets (Gibson 1998): one
//! vertex per grid cell that the surface crosses (the mean of its edge crossings), one quad
//! per crossed grid edge. Watertight for any field sampled away from the grid boundary,
//! no lookup tables; used for CSG, superquadrics and blobs. Convention: f < 0 inside.

use std::collections::HashMap;

use crate::{TriMesh, Vec3};

/// Meshes {f = 0} inside the box `[lo, hi]` with `res` cells along its longest side.
/// The box is padded by one cell so surfaces touching it still close.
pub fn mesh_implicit(f: &dyn Fn(&Vec3) -> f64, lo: Vec3, hi: Vec3, res: usize) -> TriMesh {
    let grid = Grid::sample(f, lo, hi, res);
    let (cell_vertex, vertices) = grid.cell_vertices();
    let faces = grid.quads(&cell_vertex);
    let mut mesh = TriMesh { vertices, faces };
    if mesh.signed_volume() < 0.0 {
        mesh.faces.iter_mut().for_each(|f| f.swap(1, 2));
    }
    mesh
}

/// The field sampled at the corners of a regular grid: `n` corners per axis, spacing `h`,
/// the first at `origin`.
struct Grid {
    origin: Vec3,
    h: f64,
    n: nalgebra::Vector3<usize>,
    values: Vec<f64>,
}

/// The vertex of each crossed cell, by the cell's lowest corner.
type CellVertices = HashMap<(usize, usize, usize), u32>;

/// A grid cell's corners, as offsets from its lowest one.
const CORNERS: [(usize, usize, usize); 8] =
    [(0, 0, 0), (1, 0, 0), (0, 1, 0), (1, 1, 0), (0, 0, 1), (1, 0, 1), (0, 1, 1), (1, 1, 1)];
/// A grid cell's edges, as pairs of [`CORNERS`].
const EDGES: [(usize, usize); 12] = [
    (0, 1),
    (2, 3),
    (4, 5),
    (6, 7),
    (0, 2),
    (1, 3),
    (4, 6),
    (5, 7),
    (0, 4),
    (1, 5),
    (2, 6),
    (3, 7),
];

impl Grid {
    /// `f` on the grid over `[lo, hi]` padded by a cell, `res` cells along the longest side.
    fn sample(f: &dyn Fn(&Vec3) -> f64, lo: Vec3, hi: Vec3, res: usize) -> Grid {
        let h = (hi - lo).max() / res.max(2) as f64;
        let origin = lo - Vec3::repeat(h);
        let n = ((hi - lo) / h).map(|e| e.ceil() as usize + 3);
        let mut grid = Grid { origin, h, n, values: vec![0.0; n.x * n.y * n.z] };
        for i in 0..n.x {
            for j in 0..n.y {
                for k in 0..n.z {
                    let v = f(&grid.pos(i, j, k));
                    let at = grid.idx(i, j, k);
                    grid.values[at] = v;
                }
            }
        }
        grid
    }

    /// The index of corner (i, j, k) in `values`.
    fn idx(&self, i: usize, j: usize, k: usize) -> usize {
        (i * self.n.y + j) * self.n.z + k
    }

    /// The position of corner (i, j, k).
    fn pos(&self, i: usize, j: usize, k: usize) -> Vec3 {
        self.origin + self.h * Vec3::new(i as f64, j as f64, k as f64)
    }

    /// One vertex per crossed cell (cells indexed by their lowest corner), at the mean of
    /// its edge crossings: the cell → vertex map and the vertices.
    fn cell_vertices(&self) -> (CellVertices, Vec<Vec3>) {
        let (n, values) = (self.n, &self.values);
        let mut cell_vertex: CellVertices = HashMap::new();
        let mut vertices = Vec::new();
        for i in 0..n.x - 1 {
            for j in 0..n.y - 1 {
                for k in 0..n.z - 1 {
                    let v: [f64; 8] =
                        CORNERS.map(|(a, b, c)| values[self.idx(i + a, j + b, k + c)]);
                    let mut sum = Vec3::zeros();
                    let mut count = 0;
                    for (a, b) in EDGES {
                        if (v[a] < 0.0) != (v[b] < 0.0) {
                            let t = v[a] / (v[a] - v[b]);
                            let (ca, cb) = (CORNERS[a], CORNERS[b]);
                            let pa = self.pos(i + ca.0, j + ca.1, k + ca.2);
                            let pb = self.pos(i + cb.0, j + cb.1, k + cb.2);
                            sum += pa + (pb - pa) * t;
                            count += 1;
                        }
                    }
                    if count > 0 {
                        cell_vertex.insert((i, j, k), vertices.len() as u32);
                        vertices.push(sum / count as f64);
                    }
                }
            }
        }
        (cell_vertex, vertices)
    }

    /// One quad (two triangles) per crossed grid edge, joining the four cells around it,
    /// oriented outwards.
    fn quads(&self, cell_vertex: &CellVertices) -> Vec<[u32; 3]> {
        let (n, values) = (self.n, &self.values);
        let mut faces = Vec::new();
        for i in 1..n.x - 1 {
            for j in 1..n.y - 1 {
                for k in 1..n.z - 1 {
                    let here = values[self.idx(i, j, k)] < 0.0;
                    for axis in 0..3 {
                        let (a, b, c) = match axis {
                            0 => (i + 1, j, k),
                            1 => (i, j + 1, k),
                            _ => (i, j, k + 1),
                        };
                        if a >= n.x
                            || b >= n.y
                            || c >= n.z
                            || (values[self.idx(a, b, c)] < 0.0) == here
                        {
                            continue;
                        }
                        // The four cells sharing this edge, in order around the axis.
                        let cells = match axis {
                            0 => [(i, j - 1, k - 1), (i, j, k - 1), (i, j, k), (i, j - 1, k)],
                            1 => [(i - 1, j, k - 1), (i - 1, j, k), (i, j, k), (i, j, k - 1)],
                            _ => [(i - 1, j - 1, k), (i, j - 1, k), (i, j, k), (i - 1, j, k)],
                        };
                        let Some(q) = cells
                            .iter()
                            .map(|c| cell_vertex.get(c).copied())
                            .collect::<Option<Vec<u32>>>()
                        else {
                            continue;
                        };
                        // Inside → outside along +axis keeps this winding outward-facing.
                        if here {
                            faces.push([q[0], q[1], q[2]]);
                            faces.push([q[0], q[2], q[3]]);
                        } else {
                            faces.push([q[0], q[2], q[1]]);
                            faces.push([q[0], q[3], q[2]]);
                        }
                    }
                }
            }
        }
        faces
    }
}

/// Signed distance-like fields for CSG (exact SDFs for sphere and box).
pub mod sdf {
    use crate::Vec3;

    /// Sphere of radius `r` at `c`.
    pub fn sphere(p: &Vec3, c: &Vec3, r: f64) -> f64 {
        (p - c).norm() - r
    }

    /// Axis-aligned box of half-extents `b` at `c`.
    pub fn cuboid(p: &Vec3, c: &Vec3, b: &Vec3) -> f64 {
        let q = (p - c).abs() - b;
        q.sup(&Vec3::zeros()).norm() + q.max().min(0.0)
    }

    /// Cylinder along y of radius `r` and half-height `h` at `c`.
    pub fn cylinder(p: &Vec3, c: &Vec3, r: f64, h: f64) -> f64 {
        let d = p - c;
        let q = [(d.x * d.x + d.z * d.z).sqrt() - r, d.y.abs() - h];
        let outside = (q[0].max(0.0).powi(2) + q[1].max(0.0).powi(2)).sqrt();
        outside + q[0].max(q[1]).min(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    #[test]
    fn sphere_is_closed_with_the_right_volume() {
        let m = mesh_implicit(
            &|p| sdf::sphere(p, &Vec3::zeros(), 0.5),
            Vec3::repeat(-0.5),
            Vec3::repeat(0.5),
            32,
        );
        let mut edges: HashMap<(u32, u32), i32> = HashMap::new();
        for f in &m.faces {
            for k in 0..3 {
                *edges.entry((f[k], f[(k + 1) % 3])).or_default() += 1;
            }
        }
        for (&(a, b), &c) in &edges {
            assert_eq!(c, 1, "edge {a}-{b} used {c} times");
            assert_eq!(edges.get(&(b, a)), Some(&1), "edge {a}-{b} has no twin");
        }
        let exact = 4.0 / 3.0 * std::f64::consts::PI * 0.125;
        assert!((m.signed_volume() - exact).abs() / exact < 0.03, "{}", m.signed_volume());
    }
}
