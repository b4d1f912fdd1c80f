//! Greedy farthest-point sampling, independent of the input order.

use rayon::prelude::*;

use crate::Vec3;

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
        // Blocks of points in parallel, each with its own farthest; the blocks' winners
        // are then compared in order by the same rule, so the pick is the serial one.
        let winners: Vec<(usize, f64)> = dist
            .par_chunks_mut(BLOCK)
            .enumerate()
            .map(|(block, dist)| {
                let offset = block * BLOCK;
                let mut best = (offset, -1.0);
                for (j, slot) in dist.iter_mut().enumerate() {
                    let i = offset + j;
                    let d = (points[i] - p).norm_squared();
                    if d < *slot {
                        *slot = d;
                    }
                    if farther(points, (i, *slot), best) {
                        best = (i, *slot);
                    }
                }
                best
            })
            .collect();
        next = winners
            .iter()
            .fold((0, -1.0), |best, &w| if farther(points, w, best) { w } else { best })
            .0;
    }
    chosen
}

/// Points per parallel block of [`farthest_point_indices`].
const BLOCK: usize = 4096;

/// Whether candidate (index, distance) beats `best`: farther, or as far with larger
/// coordinates (so the order of the input does not matter).
fn farther(points: &[Vec3], (i, d): (usize, f64), best: (usize, f64)) -> bool {
    let (q, b) = (&points[i], &points[best.0]);
    d > best.1 || d == best.1 && (q.x, q.y, q.z) > (b.x, b.y, b.z)
}

#[cfg(test)]
mod tests {
    use super::*;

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
