//! A regular lattice over a shape for trilinear fields: the bake samples the network at the
//! lattice nodes and interpolates W and its exact gradient everywhere the simulator needs
//! them. Values and gradients then come from one function, so the subspace is a true Ritz
//! space (its frequencies bound the continuum's from above); finite differences of a field
//! with detail finer than their step gave gradients that disagree with the values, and a
//! subspace softer than the shape (a free ellipsoid rang 6 % below full-space FEM).

use crate::Vec3;

/// Cells of side `cell` from `origin`, `dims` along each axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Lattice {
    /// Lowest corner.
    pub origin: Vec3,
    /// Cell side, in the points' units.
    pub cell: f64,
    /// Cells along x, y, z.
    pub dims: [usize; 3],
}

/// The 8 nodes around a point, their trilinear weights and the weights' gradients.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stencil {
    /// Node indices ([`Lattice::node`] numbering).
    pub nodes: [usize; 8],
    /// Weights (Σ = 1).
    pub weights: [f64; 8],
    /// ∇ of each weight, 1/units.
    pub gradients: [[f64; 3]; 8],
}

impl Lattice {
    /// The lattice with `cells` cells along the longest side of the points' bounding box,
    /// grown by half a cell on every side (so no point sits on the outer faces).
    pub fn covering(points: &[Vec3], cells: usize) -> Lattice {
        let (lo, hi) = crate::TriMesh::bounds_of(points);
        let extent = (hi - lo).max().max(1e-300);
        let cell = extent / cells.max(1) as f64;
        let origin = lo - Vec3::repeat(0.5 * cell);
        let dims = std::array::from_fn(|d| (((hi[d] - lo[d]) / cell).ceil() as usize + 1).max(1));
        Lattice { origin, cell, dims }
    }

    /// Number of nodes, (dims + 1) per axis.
    pub fn nodes(&self) -> usize {
        (self.dims[0] + 1) * (self.dims[1] + 1) * (self.dims[2] + 1)
    }

    /// The index of node (i, j, k).
    pub fn node(&self, i: usize, j: usize, k: usize) -> usize {
        (k * (self.dims[1] + 1) + j) * (self.dims[0] + 1) + i
    }

    /// Position of node `n`.
    pub fn position(&self, n: usize) -> Vec3 {
        let nx = self.dims[0] + 1;
        let ny = self.dims[1] + 1;
        let (i, j, k) = (n % nx, (n / nx) % ny, n / (nx * ny));
        self.origin + Vec3::new(i as f64, j as f64, k as f64) * self.cell
    }

    /// The cell holding `x` (clamped onto the lattice) and the local coordinates in it.
    fn locate(&self, x: &Vec3) -> ([usize; 3], [f64; 3]) {
        let mut cell = [0; 3];
        let mut t = [0.0; 3];
        for d in 0..3 {
            let u = (x[d] - self.origin[d]) / self.cell;
            let c = (u.floor().max(0.0) as usize).min(self.dims[d] - 1);
            cell[d] = c;
            t[d] = (u - c as f64).clamp(0.0, 1.0);
        }
        (cell, t)
    }

    /// The trilinear stencil at `x`.
    pub fn stencil(&self, x: &Vec3) -> Stencil {
        let (c, t) = self.locate(x);
        let mut s = Stencil { nodes: [0; 8], weights: [0.0; 8], gradients: [[0.0; 3]; 8] };
        for corner in 0..8 {
            let b = [corner & 1, (corner >> 1) & 1, (corner >> 2) & 1];
            let f = |d: usize| if b[d] == 1 { t[d] } else { 1.0 - t[d] };
            let df = |d: usize| (if b[d] == 1 { 1.0 } else { -1.0 }) / self.cell;
            s.nodes[corner] = self.node(c[0] + b[0], c[1] + b[1], c[2] + b[2]);
            s.weights[corner] = f(0) * f(1) * f(2);
            s.gradients[corner] = [df(0) * f(1) * f(2), f(0) * df(1) * f(2), f(0) * f(1) * df(2)];
        }
        s
    }

    /// The nodes of every cell that holds one of `points`, ascending.
    pub fn active_nodes(&self, points: &[Vec3]) -> Vec<usize> {
        let mut used = vec![false; self.nodes()];
        for p in points {
            for n in self.stencil(p).nodes {
                used[n] = true;
            }
        }
        (0..used.len()).filter(|&n| used[n]).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trilinear_fields_are_reproduced_and_gradients_are_exact() {
        let pts: Vec<Vec3> = (0..50)
            .map(|i| Vec3::new(i as f64 * 0.02, (i % 7) as f64 * 0.03, 0.1 * (i % 3) as f64))
            .collect();
        let g = Lattice::covering(&pts, 8);
        // An affine field is reproduced exactly with its gradient (trilinear elements).
        let f = |x: &Vec3| 0.3 + 2.0 * x.x - x.y + 0.5 * x.z;
        for p in &pts {
            let s = g.stencil(p);
            assert!((s.weights.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            let v: f64 = s.nodes.iter().zip(&s.weights).map(|(n, w)| w * f(&g.position(*n))).sum();
            assert!((v - f(p)).abs() < 1e-12);
            let grad: Vec<f64> = (0..3)
                .map(|d| {
                    s.nodes.iter().zip(&s.gradients).map(|(n, gw)| gw[d] * f(&g.position(*n))).sum()
                })
                .collect();
            assert!(
                (grad[0] - 2.0).abs() < 1e-9
                    && (grad[1] + 1.0).abs() < 1e-9
                    && (grad[2] - 0.5).abs() < 1e-9
            );
        }
        // The gradient is the derivative of the interpolant (central differences inside a
        // cell) for any nodal values.
        let values: Vec<f64> = (0..g.nodes()).map(|n| ((n * 7919) % 101) as f64 / 101.0).collect();
        let interp = |x: &Vec3| {
            let s = g.stencil(x);
            s.nodes.iter().zip(&s.weights).map(|(n, w)| w * values[*n]).sum::<f64>()
        };
        let x = Vec3::new(0.313, 0.071, 0.117);
        let s = g.stencil(&x);
        for d in 0..3 {
            let mut e = Vec3::zeros();
            e[d] = 1e-6;
            let fd = (interp(&(x + e)) - interp(&(x - e))) / 2e-6;
            let an: f64 = s.nodes.iter().zip(&s.gradients).map(|(n, gw)| gw[d] * values[*n]).sum();
            assert!((fd - an).abs() < 1e-6, "{d}: {fd} vs {an}");
        }
        assert!(g.active_nodes(&pts).len() < g.nodes());
    }
}
