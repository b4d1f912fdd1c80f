//! Generalised winding numbers (Jacobson et al. 2013): w(p) = Σ_f Ω_f(p) / 4π, which is 1
//! inside and 0 outside a closed oriented mesh and degrades gracefully (≈ ½ across holes)
//! for open, multi-part or non-manifold ones.
//!
//! [`WindingTree`] is the fast hierarchical evaluation of Barill et al. 2018: a BVH over
//! triangles whose far nodes are replaced by their dipole + quadrupole expansion
//! (area-weighted normals N and the tensor C = Σ a (c − p̃) ⊗ n about the area centroid p̃),
//! near nodes recursed to exact solid angles. Accuracy is set by `beta` (a node is far when
//! its centroid is more than β × its radius away).

use nalgebra::Matrix3;
use rayon::prelude::*;

use crate::{TriMesh, Vec3};

const LEAF: usize = 8;
const FOUR_PI: f64 = 4.0 * std::f64::consts::PI;

#[derive(Debug, Clone)]
struct Node {
    center: Vec3,
    radius: f64,
    normal: Vec3,
    tensor: Matrix3<f64>,
    /// Children for inner nodes, triangle range for leaves.
    kind: NodeKind,
}

#[derive(Debug, Clone)]
enum NodeKind {
    Inner(usize, usize),
    Leaf(usize, usize),
}

/// A BVH of a mesh for fast winding numbers.
#[derive(Debug, Clone)]
pub struct WindingTree {
    tris: Vec<[Vec3; 3]>,
    nodes: Vec<Node>,
    beta: f64,
}

impl WindingTree {
    /// Builds the tree with far-field criterion `beta` (see [`WINDING_BETA`]).
    pub fn new(mesh: &TriMesh, beta: f64) -> WindingTree {
        let mut tris: Vec<[Vec3; 3]> = (0..mesh.faces.len()).map(|f| mesh.corners(f)).collect();
        let mut nodes = Vec::with_capacity(2 * tris.len() / LEAF + 1);
        if !tris.is_empty() {
            let n = tris.len();
            build(&mut tris, 0, n, &mut nodes);
        }
        WindingTree { tris, nodes, beta }
    }

    /// The winding number at `q`.
    pub fn winding(&self, q: &Vec3) -> f64 {
        if self.nodes.is_empty() {
            return 0.0;
        }
        let mut stack = vec![0usize];
        let mut total = 0.0;
        while let Some(i) = stack.pop() {
            let node = &self.nodes[i];
            let r = node.center - q;
            let d = r.norm();
            if d > self.beta * node.radius {
                let d3 = d * d * d;
                total += node.normal.dot(&r) / d3 + node.tensor.trace() / d3
                    - 3.0 * r.dot(&(node.tensor * r)) / (d3 * d * d);
                continue;
            }
            match node.kind {
                NodeKind::Inner(a, b) => {
                    stack.push(a);
                    stack.push(b);
                }
                NodeKind::Leaf(s, e) => {
                    total += self.tris[s..e].iter().map(|t| solid_angle(t, q)).sum::<f64>()
                }
            }
        }
        total / FOUR_PI
    }
}

/// Builds the subtree over `tris[start..end]`, returns its node index.
fn build(tris: &mut [[Vec3; 3]], start: usize, end: usize, nodes: &mut Vec<Node>) -> usize {
    let slice = &tris[start..end];
    let mut area = 0.0;
    let mut normal = Vec3::zeros();
    let mut weighted = Vec3::zeros();
    let (mut lo, mut hi) = (Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY));
    for t in slice {
        let a = 0.5 * (t[1] - t[0]).cross(&(t[2] - t[0]));
        let c = (t[0] + t[1] + t[2]) / 3.0;
        area += a.norm();
        normal += a;
        weighted += a.norm() * c;
        for v in t {
            lo = lo.inf(v);
            hi = hi.sup(v);
        }
    }
    let center = if area > 0.0 { weighted / area } else { 0.5 * (lo + hi) };
    let mut tensor = Matrix3::zeros();
    let mut radius: f64 = 0.0;
    for t in slice {
        let a = 0.5 * (t[1] - t[0]).cross(&(t[2] - t[0]));
        let c = (t[0] + t[1] + t[2]) / 3.0;
        tensor += (c - center) * a.transpose();
        for v in t {
            radius = radius.max((v - center).norm());
        }
    }
    let index = nodes.len();
    nodes.push(Node { center, radius, normal, tensor, kind: NodeKind::Leaf(start, end) });
    if end - start > LEAF {
        let axis = (hi - lo).imax();
        let key = |t: &[Vec3; 3]| t[0][axis] + t[1][axis] + t[2][axis];
        let mid = (end - start) / 2;
        tris[start..end].select_nth_unstable_by(mid, |a, b| key(a).total_cmp(&key(b)));
        let left = build(tris, start, start + mid, nodes);
        let right = build(tris, start + mid, end, nodes);
        nodes[index].kind = NodeKind::Inner(left, right);
    }
    index
}

/// Far-field criterion of [`winding_numbers`]. Measured on a 51k-triangle torus, 100k
/// queries, 2 cores: β = 2 → 0.50 s, worst |error| 0.046; 2.5 → 0.73 s, 0.027; 3 → 1.06 s,
/// 0.016 (against the exact sum). Errors that size cannot flip the ½ threshold away from
/// the surface, and near it the tree is exact.
pub const WINDING_BETA: f64 = 2.5;

/// The winding number of `mesh` at each query point (hierarchical, [`WINDING_BETA`]).
pub fn winding_numbers(mesh: &TriMesh, queries: &[Vec3]) -> Vec<f64> {
    let tree = WindingTree::new(mesh, WINDING_BETA);
    queries.par_iter().map(|q| tree.winding(q)).collect()
}

/// The exact O(faces) winding number, for tests and small meshes.
pub fn winding_numbers_exact(mesh: &TriMesh, queries: &[Vec3]) -> Vec<f64> {
    let tris: Vec<[Vec3; 3]> = (0..mesh.faces.len()).map(|f| mesh.corners(f)).collect();
    queries
        .par_iter()
        .map(|p| tris.iter().map(|t| solid_angle(t, p)).sum::<f64>() / FOUR_PI)
        .collect()
}

/// Signed solid angle of triangle `t` seen from `p` (Van Oosterom & Strackee 1983).
fn solid_angle(t: &[Vec3; 3], p: &Vec3) -> f64 {
    let a = t[0] - p;
    let b = t[1] - p;
    let c = t[2] - p;
    let (la, lb, lc) = (a.norm(), b.norm(), c.norm());
    let num = a.dot(&b.cross(&c));
    let den = la * lb * lc + a.dot(&b) * lc + b.dot(&c) * la + c.dot(&a) * lb;
    2.0 * num.atan2(den)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ProceduralKind, ProceduralShape};
    use rand::{Rng, SeedableRng};

    #[test]
    fn inside_one_outside_zero_open_half() {
        let m = ProceduralShape::new(ProceduralKind::Sphere, [1.0, 1.0, 1.0]).mesh();
        let q = [Vec3::zeros(), Vec3::new(2.0, 0.3, 0.0)];
        let exact = winding_numbers_exact(&m, &q);
        assert!((exact[0] - 1.0).abs() < 1e-9 && exact[1].abs() < 1e-9, "{exact:?}");
        let w = winding_numbers(&m, &q);
        assert!((w[0] - 1.0).abs() < 0.05 && w[1].abs() < 0.05, "{w:?}");
        let mut open = m.clone();
        open.faces.retain(|f| {
            let c =
                (m.vertices[f[0] as usize] + m.vertices[f[1] as usize] + m.vertices[f[2] as usize])
                    / 3.0;
            c.y < 0.0
        });
        let w = winding_numbers(&open, &[Vec3::zeros()]);
        assert!((w[0] - 0.5).abs() < 0.05, "{w:?}");
    }

    /// Ray parity along a generic direction: the ground truth for watertight meshes.
    fn parity_inside(tris: &[[Vec3; 3]], q: &Vec3) -> bool {
        let d = Vec3::new(0.5773, 0.5801, 0.5745).normalize();
        let mut hits = 0;
        for t in tris {
            let (e1, e2) = (t[1] - t[0], t[2] - t[0]);
            let p = d.cross(&e2);
            let det = e1.dot(&p);
            if det.abs() < 1e-14 {
                continue;
            }
            let s = q - t[0];
            let u = s.dot(&p) / det;
            let qv = s.cross(&e1);
            let v = d.dot(&qv) / det;
            let tt = e2.dot(&qv) / det;
            if u >= 0.0 && v >= 0.0 && u + v <= 1.0 && tt > 0.0 {
                hits += 1;
            }
        }
        hits % 2 == 1
    }

    #[test]
    fn hierarchical_agrees_with_ray_parity_and_exact() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        for kind in [ProceduralKind::Torus, ProceduralKind::Capsule, ProceduralKind::Box] {
            let m = ProceduralShape::random(kind, &mut rng).mesh();
            let tris: Vec<[Vec3; 3]> = (0..m.faces.len()).map(|f| m.corners(f)).collect();
            let (lo, hi) = m.bounds();
            let qs: Vec<Vec3> = (0..100_000)
                .map(|_| Vec3::from_fn(|i, _| rng.random_range(lo[i] - 0.1..hi[i] + 0.1)))
                .collect();
            let w = winding_numbers(&m, &qs);
            let agree = qs
                .iter()
                .zip(&w)
                .filter(|(q, w)| (w.abs() > 0.5) == parity_inside(&tris, q))
                .count();
            assert!(
                agree as f64 >= 0.999 * qs.len() as f64,
                "{kind:?}: {agree} of {} agree",
                qs.len()
            );
            let exact = winding_numbers_exact(&m, &qs[..2000]);
            let worst = exact.iter().zip(&w).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(worst < 0.05, "{kind:?}: hierarchical differs from exact by {worst}");
        }
    }

    #[test]
    fn cube_with_one_face_removed_keeps_its_volume() {
        let mut m = ProceduralShape::new(ProceduralKind::Box, [1.0, 1.0, 1.0]).mesh();
        m.faces.retain(|f| f.iter().any(|&k| m.vertices[k as usize].y < 0.5 - 1e-9));
        let s = crate::sample_interior(&m, 24, std::path::Path::new("open cube")).unwrap();
        assert!((s.total_volume() - 1.0).abs() < 0.02, "volume {}", s.total_volume());
    }
}
