//! Points bucketed in a uniform grid, for the spectral fields' kernel sums: every query
//! visits only its own cell and the 26 around it.

use crate::Real;

/// Nodes bucketed in cubes of the largest kernel radius: a point's kernels all lie in
/// its cube and the 26 around it.
#[derive(Debug, Clone)]
pub(super) struct NodeGrid {
    origin: [Real; 3],
    cell: Real,
    dims: [usize; 3],
    /// Node indices per cell (x fastest).
    buckets: Vec<Vec<u32>>,
}

impl NodeGrid {
    pub fn new(nodes: &[[Real; 3]], cell: Real) -> NodeGrid {
        let mut lo = [Real::INFINITY; 3];
        let mut hi = [Real::NEG_INFINITY; 3];
        for x in nodes {
            for d in 0..3 {
                lo[d] = lo[d].min(x[d]);
                hi[d] = hi[d].max(x[d]);
            }
        }
        if nodes.is_empty() {
            return NodeGrid { origin: [0.0; 3], cell: 1.0, dims: [1; 3], buckets: vec![vec![]] };
        }
        let extent = (0..3).map(|d| hi[d] - lo[d]).fold(0.0, Real::max);
        // At most 64 cells a side: beyond that the buckets cost more than they save.
        let cell = cell.max(extent / 64.0).max(1e-12);
        let dims: [usize; 3] = std::array::from_fn(|d| ((hi[d] - lo[d]) / cell) as usize + 1);
        let mut grid = NodeGrid { origin: lo, cell, dims, buckets: Vec::new() };
        grid.buckets = vec![Vec::new(); dims[0] * dims[1] * dims[2]];
        for (p, x) in nodes.iter().enumerate() {
            let c = grid.cell_of(x);
            let i = grid.index(c);
            grid.buckets[i].push(p as u32);
        }
        grid
    }

    fn cell_of(&self, x: &[Real; 3]) -> [usize; 3] {
        std::array::from_fn(|d| {
            let t = ((x[d] - self.origin[d]) / self.cell).floor();
            t.clamp(0.0, (self.dims[d] - 1) as Real) as usize
        })
    }

    fn index(&self, c: [usize; 3]) -> usize {
        c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2])
    }

    /// Calls `f` with every node in `x`'s cell and its neighbours (x clamped to the grid).
    pub fn visit(&self, x: &[Real; 3], mut f: impl FnMut(usize)) {
        let c = self.cell_of(x);
        let range = |d: usize| c[d].saturating_sub(1)..=(c[d] + 1).min(self.dims[d] - 1);
        for k in range(2) {
            for j in range(1) {
                for i in range(0) {
                    for &p in &self.buckets[self.index([i, j, k])] {
                        f(p as usize);
                    }
                }
            }
        }
    }
}
