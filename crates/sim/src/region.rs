//! Regions of a body in rest (t = 0 world) coordinates, as pins name them: which points a
//! region holds, and the distance of any point to it with its gradient (the clamp's
//! cutoff in `basis::clamp` is a function of that distance).

use nalgebra::Vector3;

use crate::Real;

/// Which points a pin holds, in rest (t = 0 world) coordinates.
#[derive(Debug, Clone, PartialEq)]
pub enum PinRegion {
    /// An axis-aligned box (min, max corners), m.
    Box([Real; 3], [Real; 3]),
    /// A ball (centre, radius), m.
    Sphere([Real; 3], Real),
    /// Surface vertices by index (a vertex group).
    Vertices(Vec<u32>),
}

impl PinRegion {
    /// Whether the rest point `x` lies in a box or ball region (never for a vertex group,
    /// which holds its listed vertices only).
    pub fn contains(&self, x: &[Real; 3]) -> bool {
        match self {
            PinRegion::Box(lo, hi) => (0..3).all(|d| x[d] >= lo[d] && x[d] <= hi[d]),
            PinRegion::Sphere(c, r) => (Vector3::from(*x) - Vector3::from(*c)).norm() <= *r,
            PinRegion::Vertices(_) => false,
        }
    }
}

/// Distance to a region and its gradient, for a box, a ball or a set of points (a vertex
/// group's rest positions), m and dimensionless. Inside (or on) the region both are zero.
#[derive(Debug, Clone)]
pub enum RegionDistance {
    /// An axis-aligned box (min, max), m.
    Box([Real; 3], [Real; 3]),
    /// A ball (centre, radius), m.
    Sphere([Real; 3], Real),
    /// The nearest of these points, bucketed in a grid of cell `cell`.
    Points(PointGrid),
}

impl RegionDistance {
    /// The distance field of `region`; `surface` gives a vertex group its positions.
    pub fn of(region: &PinRegion, surface: &[[Real; 3]]) -> RegionDistance {
        match region {
            PinRegion::Box(lo, hi) => RegionDistance::Box(*lo, *hi),
            PinRegion::Sphere(c, r) => RegionDistance::Sphere(*c, *r),
            PinRegion::Vertices(list) => RegionDistance::Points(PointGrid::new(
                list.iter().filter_map(|&v| surface.get(v as usize).copied()).collect(),
            )),
        }
    }

    /// (d, ∇d) at `x`: the Euclidean distance to the region and its gradient (a unit
    /// vector outside, zero inside).
    pub fn at(&self, x: &[Real; 3]) -> (Real, [Real; 3]) {
        let p = Vector3::from(*x);
        let to = |q: Vector3<Real>, offset: Real| {
            let d = p - q;
            let n = d.norm();
            if n <= offset || n == 0.0 { (0.0, [0.0; 3]) } else { (n - offset, (d / n).into()) }
        };
        match self {
            RegionDistance::Box(lo, hi) => {
                let q = Vector3::from_fn(|d, _| x[d].clamp(lo[d], hi[d]));
                to(q, 0.0)
            }
            RegionDistance::Sphere(c, r) => to(Vector3::from(*c), *r),
            RegionDistance::Points(grid) => match grid.nearest(x) {
                Some(q) => to(Vector3::from(q), 0.0),
                None => (Real::INFINITY, [0.0; 3]),
            },
        }
    }
}

/// Points bucketed in a uniform grid, for nearest-point queries (vertex groups can hold
/// thousands of vertices and be asked about every vertex of a 100k-vertex mesh).
#[derive(Debug, Clone)]
pub struct PointGrid {
    points: Vec<[Real; 3]>,
    cells: std::collections::HashMap<[i64; 3], Vec<u32>>,
    cell: Real,
    /// Grid index bounds (min, max) of the occupied cells.
    reach: ([i64; 3], [i64; 3]),
}

impl PointGrid {
    /// Buckets `points` (about 4 to a cell).
    pub fn new(points: Vec<[Real; 3]>) -> PointGrid {
        let (mut lo, mut hi) = ([Real::INFINITY; 3], [Real::NEG_INFINITY; 3]);
        for p in &points {
            for d in 0..3 {
                lo[d] = lo[d].min(p[d]);
                hi[d] = hi[d].max(p[d]);
            }
        }
        let extent = (0..3).map(|d| hi[d] - lo[d]).fold(0.0, Real::max);
        let n = points.len().max(1) as Real;
        let cell = if extent > 0.0 { (extent / (n / 4.0).cbrt().max(1.0)).max(1e-12) } else { 1.0 };
        let mut cells: std::collections::HashMap<[i64; 3], Vec<u32>> = Default::default();
        let mut reach = ([i64::MAX; 3], [i64::MIN; 3]);
        for (i, p) in points.iter().enumerate() {
            let k = key(p, cell);
            for d in 0..3 {
                reach.0[d] = reach.0[d].min(k[d]);
                reach.1[d] = reach.1[d].max(k[d]);
            }
            cells.entry(k).or_default().push(i as u32);
        }
        PointGrid { points, cells, cell, reach }
    }

    /// The nearest point to `x`, by rings of cells until no closer one can exist.
    pub fn nearest(&self, x: &[Real; 3]) -> Option<[Real; 3]> {
        if self.points.is_empty() {
            return None;
        }
        let k = key(x, self.cell);
        // Rings beyond this one hold no point at all.
        let last = (0..3)
            .map(|d| (k[d] - self.reach.0[d]).abs().max((k[d] - self.reach.1[d]).abs()))
            .max()
            .unwrap_or(0);
        let mut best: Option<(Real, usize)> = None;
        for ring in 0..=last {
            // Every point in ring r is at least (r − 1) cells away.
            if let Some((d2, _)) = best
                && ((ring - 1) as Real * self.cell).max(0.0).powi(2) > d2
            {
                break;
            }
            for i in -ring..=ring {
                for j in -ring..=ring {
                    for l in -ring..=ring {
                        if i.abs().max(j.abs()).max(l.abs()) != ring {
                            continue;
                        }
                        let Some(list) = self.cells.get(&[k[0] + i, k[1] + j, k[2] + l]) else {
                            continue;
                        };
                        for &p in list {
                            let q = self.points[p as usize];
                            let d2 = (0..3).map(|d| (q[d] - x[d]).powi(2)).sum::<Real>();
                            if best.is_none_or(|(b, _)| d2 < b) {
                                best = Some((d2, p as usize));
                            }
                        }
                    }
                }
            }
        }
        best.map(|(_, i)| self.points[i])
    }
}

fn key(p: &[Real; 3], cell: Real) -> [i64; 3] {
    std::array::from_fn(|d| (p[d] / cell).floor() as i64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn distances_and_gradients_match_finite_differences() {
        let surface: Vec<[Real; 3]> = vec![[0.3, 0.0, 0.0], [0.0, 0.4, 0.1], [-0.2, -0.1, 0.5]];
        let regions = [
            PinRegion::Box([-0.1, -0.2, -0.3], [0.1, 0.2, 0.0]),
            PinRegion::Sphere([0.1, 0.0, 0.2], 0.15),
            PinRegion::Vertices(vec![0, 1, 2]),
        ];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for region in &regions {
            let dist = RegionDistance::of(region, &surface);
            for _ in 0..200 {
                let x: [Real; 3] = std::array::from_fn(|_| rng.random_range(-0.8..0.8));
                let (d, g) = dist.at(&x);
                if d < 1e-3 {
                    continue;
                }
                for a in 0..3 {
                    let (mut xp, mut xm) = (x, x);
                    xp[a] += 1e-6;
                    xm[a] -= 1e-6;
                    let fd = (dist.at(&xp).0 - dist.at(&xm).0) / 2e-6;
                    assert!((fd - g[a]).abs() < 1e-5, "{region:?} at {x:?}: {fd} vs {}", g[a]);
                }
            }
        }
        // Inside: zero distance and gradient.
        assert_eq!(
            RegionDistance::of(&regions[0], &surface).at(&[0.0, 0.0, -0.1]),
            (0.0, [0.0; 3])
        );
        assert_eq!(RegionDistance::of(&regions[1], &surface).at(&[0.1, 0.0, 0.25]).0, 0.0);
    }

    #[test]
    fn the_grid_finds_the_nearest_point_as_brute_force_does() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let points: Vec<[Real; 3]> = (0..500)
            .map(|_| [rng.random_range(-1.0..1.0), rng.random_range(-0.1..0.1), 0.3])
            .collect();
        let grid = PointGrid::new(points.clone());
        for _ in 0..300 {
            let x: [Real; 3] = std::array::from_fn(|_| rng.random_range(-3.0..3.0));
            let d2 = |q: &[Real; 3]| (0..3).map(|d| (q[d] - x[d]).powi(2)).sum::<Real>();
            let brute = points.iter().map(d2).fold(Real::INFINITY, Real::min);
            assert_eq!(d2(&grid.nearest(&x).unwrap()), brute);
        }
        assert!(PointGrid::new(Vec::new()).nearest(&[0.0; 3]).is_none());
    }
}
