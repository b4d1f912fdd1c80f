//! Boundary conditions in the basis (a scene's clamps, the default kind of pin). A penalty
//! spring on every point of a clamped region cannot hold it without stiffening the whole
//! body, because smooth, globally supported weights cannot vanish on an open set (pin
//! locking: the clamped beam sagged 1.8 mm where FEM sags 42 mm). Instead, at bake time:
//!
//! - every free column (learned, polynomial, rigid) is multiplied by a cutoff r(X) that is
//!   0 on every clamped region and grows with the distance d from it,
//!   r = Π_j s(d_j / ℓ_j), with its exact gradient in ∇W;
//! - each region j gets its own affine handle of weight b_j = 1 − s(d_j / ℓ_j), whose
//!   transform Z_j = [R_j − I | t_j] is prescribed by the pin's motion T_j(t) X = R_j X + t_j
//!   and leaves the Newton unknowns.
//!
//! On region j, r = 0 and b_j = 1, so φ(X) = T_j(t) X exactly. The ramps are kept disjoint
//! (ℓ_j ≤ half the gap to the nearest other region), so r + Σ_j b_j = 1 everywhere and a
//! common rigid motion of all regions stays representable. Regions that share a point are
//! merged when their motions agree and refused when they do not.

use nalgebra::{Point3, Vector3};
use physskin_geom::BakedObject;

use crate::{Motion, PinRegion, Real, RegionDistance};

/// How the cutoff grows with the distance d from a clamped region.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RampShape {
    /// s(t) = min(t, 1): displacements start linearly at the clamp.
    Linear,
    /// s(t) = t (2 − t) below 1, then 1: the same start, and C¹ where the ramp ends.
    Smooth,
}

/// The cutoff's ramp: its shape and its length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClampRamp {
    /// The distance over which the cutoff reaches 1, as a fraction of the body's largest
    /// bounding-box side (values ≥ 1 never saturate on an end clamp: r = d / ℓ everywhere).
    pub length: Real,
    /// s(t) of the module docs.
    pub shape: RampShape,
}

impl Default for ClampRamp {
    /// A smooth ramp as long as the body (README, "The basis": the accuracy study's ramp
    /// sweep; capped linear ramps of ¼ and ½ the size cost the cantilever 11–30 points).
    fn default() -> Self {
        ClampRamp { length: 1.0, shape: RampShape::Smooth }
    }
}

impl ClampRamp {
    /// s(t) and s'(t).
    fn eval(&self, t: Real) -> (Real, Real) {
        if t >= 1.0 {
            return (1.0, 0.0);
        }
        match self.shape {
            RampShape::Linear => (t, 1.0),
            RampShape::Smooth => (t * (2.0 - t), 2.0 * (1.0 - t)),
        }
    }
}

/// A clamp as a scene asks for it: a named region held to a rigid motion.
#[derive(Debug, Clone)]
pub struct ClampSpec {
    /// Name in reports and errors (the scene key).
    pub name: String,
    /// The held region at rest.
    pub region: PinRegion,
    /// How the region moves.
    pub motion: Motion,
}

/// A clamp in a body's basis: the handle column its motion prescribes, and the points it
/// holds (for the reports' pin error).
#[derive(Debug, Clone)]
pub struct Clamp {
    /// Name (the scene keys of the merged pins, joined by " + ").
    pub name: String,
    /// The handle's column in the body's basis.
    pub column: usize,
    motion: Motion,
    pivot: Vector3<Real>,
    /// The ramp length used, m.
    pub ramp: Real,
    /// Cubature points and surface vertices in the region: rest position and q (4K).
    held: Vec<([Real; 3], Vec<Real>)>,
}

impl Clamp {
    /// How the held region moves.
    pub fn motion(&self) -> &Motion {
        &self.motion
    }

    /// The point rotations are about (the volume-weighted centroid of the held points), m.
    pub fn pivot(&self) -> Vector3<Real> {
        self.pivot
    }

    /// Number of held cubature points and vertices.
    pub fn held(&self) -> usize {
        self.held.len()
    }

    /// The handle's 3 × 4 transform at `time`: Z = [R − I | t] for T(time) X = R X + t.
    pub fn transform(&self, time: Real) -> [[Real; 4]; 3] {
        let pose = self.motion.at(time, &self.pivot);
        let r = pose.rotation.to_rotation_matrix().into_inner();
        let t = pose.translation.vector;
        std::array::from_fn(|i| {
            std::array::from_fn(|c| if c == 3 { t[i] } else { r[(i, c)] - Real::from(i == c) })
        })
    }

    /// Largest distance of a held point from its target at `time` for state `z`, m (zero
    /// up to round-off: the basis holds the region exactly).
    pub fn max_error(
        &self,
        space: &crate::Subspace,
        z: &nalgebra::DVector<Real>,
        time: Real,
    ) -> Real {
        let pose = self.motion.at(time, &self.pivot);
        self.held
            .iter()
            .map(|(x, q)| {
                let target = pose.transform_point(&Point3::from(*x)).coords;
                (Vector3::from(space.map_point(x, q, z)) - target).norm()
            })
            .fold(0.0, Real::max)
    }
}

/// Points a region holds: cubature indices and surface vertex indices.
#[derive(Debug, Clone, Default)]
struct Held {
    cubature: Vec<usize>,
    vertices: Vec<usize>,
}

impl Held {
    fn of(baked: &BakedObject, region: &PinRegion) -> Result<Held, String> {
        let mut held = Held::default();
        match region {
            PinRegion::Vertices(list) => {
                let n = baked.surface.rest.len();
                for &v in list {
                    if v as usize >= n {
                        return Err(format!(
                            "vertex {v} does not exist (the surface has {n} vertices)"
                        ));
                    }
                    held.vertices.push(v as usize);
                }
                held.vertices.sort_unstable();
                held.vertices.dedup();
            }
            _ => {
                held.cubature = (0..baked.cubature.len())
                    .filter(|&p| region.contains(&baked.cubature[p].rest))
                    .collect();
                held.vertices = (0..baked.surface.rest.len())
                    .filter(|&v| region.contains(&baked.surface.rest[v]))
                    .collect();
            }
        }
        Ok(held)
    }

    fn shares_with(&self, other: &Held) -> bool {
        let any = |a: &[usize], b: &[usize]| a.iter().any(|i| b.binary_search(i).is_ok());
        any(&self.cubature, &other.cubature) || any(&self.vertices, &other.vertices)
    }

    fn extend(&mut self, other: &Held) {
        self.cubature.extend(&other.cubature);
        self.cubature.sort_unstable();
        self.cubature.dedup();
        self.vertices.extend(&other.vertices);
        self.vertices.sort_unstable();
        self.vertices.dedup();
    }

    fn positions<'a>(&'a self, baked: &'a BakedObject) -> impl Iterator<Item = &'a [Real; 3]> + 'a {
        self.cubature
            .iter()
            .map(|&p| &baked.cubature[p].rest)
            .chain(self.vertices.iter().map(|&v| &baked.surface.rest[v]))
    }
}

/// One or more merged regions with one motion.
struct Group {
    names: Vec<String>,
    distances: Vec<RegionDistance>,
    motion: Motion,
    pivot: Vector3<Real>,
    held: Held,
}

impl Group {
    /// Distance to the union of the group's regions, with its gradient.
    fn distance(&self, x: &[Real; 3]) -> (Real, [Real; 3]) {
        self.distances
            .iter()
            .map(|d| d.at(x))
            .fold((Real::INFINITY, [0.0; 3]), |a, b| if b.0 < a.0 { b } else { a })
    }
}

/// The volume-weighted centroid of the held points (a vertex weighs the body's volume over
/// its vertex count).
fn pivot(baked: &BakedObject, held: &Held) -> Vector3<Real> {
    let vertex = baked.volume() / baked.surface.rest.len().max(1) as Real;
    let mut sum = Vector3::zeros();
    let mut weight = 0.0;
    for &p in &held.cubature {
        sum += Vector3::from(baked.cubature[p].rest) * baked.cubature[p].volume;
        weight += baked.cubature[p].volume;
    }
    for &v in &held.vertices {
        sum += Vector3::from(baked.surface.rest[v]) * vertex;
        weight += vertex;
    }
    sum / weight.max(1e-300)
}

/// Whether two motions (each about its own pivot) give the same poses, checked at the
/// keyframe times and a spread of others.
fn same_motion(a: &Motion, pa: &Vector3<Real>, b: &Motion, pb: &Vector3<Real>, size: Real) -> bool {
    let mut times = vec![0.0, 0.1, 0.5, 1.0, 2.0, 10.0];
    for m in [a, b] {
        if let Motion::Keyframes(k) = m {
            times.extend(k.iter().map(|k| k.time));
            times.extend(k.iter().map(|k| k.time + 0.5));
        }
    }
    times.iter().all(|&t| {
        let (x, y) = (a.at(t, pa), b.at(t, pb));
        let dr = (x.rotation.to_rotation_matrix().into_inner()
            - y.rotation.to_rotation_matrix().into_inner())
        .amax();
        let dt = (x.translation.vector - y.translation.vector).amax();
        dr < 1e-9 && dt < 1e-9 * size.max(1e-300)
    })
}

/// r, ∇r and each handle's (b_j, ∇b_j) at a point.
type CutValue = (Real, [Real; 3], Vec<(Real, [Real; 3])>);

/// The cutoff of the module docs: the merged regions and their ramp lengths (m).
struct Cutoff {
    groups: Vec<Group>,
    lengths: Vec<Real>,
    ramp: ClampRamp,
}

impl Cutoff {
    /// r = Π_j s(d_j / ℓ_j) with ∇r by the product rule, and b_j = 1 − s(d_j / ℓ_j).
    fn eval(&self, x: &[Real; 3]) -> CutValue {
        let parts: Vec<(Real, [Real; 3])> = self
            .groups
            .iter()
            .zip(&self.lengths)
            .map(|(g, &l)| {
                let (d, dd) = g.distance(x);
                let (s, ds) = self.ramp.eval(d / l);
                (s, dd.map(|v| v * ds / l))
            })
            .collect();
        let r: Real = parts.iter().map(|p| p.0).product();
        let mut gr = [0.0; 3];
        for (j, (_, g)) in parts.iter().enumerate() {
            let others: Real =
                parts.iter().enumerate().filter(|(k, _)| *k != j).map(|(_, p)| p.0).product();
            for d in 0..3 {
                gr[d] += g[d] * others;
            }
        }
        let handles = parts.iter().map(|(s, g)| (1.0 - s, g.map(|v| -v))).collect();
        (r, gr, handles)
    }
}

/// Largest side of the bounding box of the cubature points and the surface, m.
fn body_size(baked: &BakedObject) -> Real {
    let (lo, hi) = baked.bounds();
    (0..3).map(|d| hi[d] - lo[d]).fold(0.0, Real::max)
}

/// `baked`'s basis with the clamps built in (module docs): the free columns multiplied by
/// the cutoff (those that vanish on every cubature point are dropped, so a body clamped
/// everywhere keeps only its handles), then one handle column per merged region. Fails,
/// naming the pin, when a region holds no cubature point and no vertex, or when regions
/// that share a point move differently.
pub fn clamp_basis(
    baked: &BakedObject,
    specs: &[ClampSpec],
    ramp: &ClampRamp,
) -> Result<(BakedObject, Vec<Clamp>), String> {
    if specs.is_empty() {
        return Ok((baked.clone(), Vec::new()));
    }
    if !(ramp.length > 0.0 && ramp.length.is_finite()) {
        return Err(format!(
            "the clamp ramp length {} must be a positive fraction of the body size",
            ramp.length
        ));
    }
    let size = body_size(baked);
    let groups = merged_groups(baked, specs, size)?;
    let lengths = ramp_lengths(baked, &groups, ramp, size);
    let cutoff = Cutoff { groups, lengths, ramp: *ramp };
    let keep = surviving_columns(baked, &cutoff);
    let out = cut_columns(baked, &cutoff, &keep);
    let clamps = handles(cutoff, keep.len(), &out);
    Ok((out, clamps))
}

/// One group per set of regions that share a point, in spec order: each spec's held
/// points, distance and pivot, merged into every earlier group it touches (their motions
/// must agree).
fn merged_groups(
    baked: &BakedObject,
    specs: &[ClampSpec],
    size: Real,
) -> Result<Vec<Group>, String> {
    let mut groups: Vec<Group> = Vec::new();
    for spec in specs {
        spec.motion.check().map_err(|e| format!("{}: {e}", spec.name))?;
        let held = Held::of(baked, &spec.region).map_err(|e| format!("{}: {e}", spec.name))?;
        if held.cubature.is_empty() && held.vertices.is_empty() {
            return Err(format!(
                "{}: the region {:?} holds no cubature point and no vertex of the object; \
                 move it onto the object or enlarge it",
                spec.name, spec.region
            ));
        }
        let p = pivot(baked, &held);
        let distance = RegionDistance::of(&spec.region, &baked.surface.rest);
        let mut group = Group {
            names: vec![spec.name.clone()],
            distances: vec![distance],
            motion: spec.motion.clone(),
            pivot: p,
            held,
        };
        // Merge every existing group this one shares a point with.
        let mut i = 0;
        while i < groups.len() {
            if groups[i].held.shares_with(&group.held) {
                let g = groups.remove(i);
                if !same_motion(&g.motion, &g.pivot, &group.motion, &group.pivot, size) {
                    return Err(format!(
                        "{} and {} hold the same points but move differently; a point cannot \
                         follow two motions: separate the regions or give them one motion",
                        g.names.join(" + "),
                        spec.name
                    ));
                }
                let mut merged = g;
                merged.names.extend(group.names);
                merged.distances.extend(group.distances);
                merged.held.extend(&group.held);
                group = merged;
            } else {
                i += 1;
            }
        }
        groups.push(group);
    }
    Ok(groups)
}

/// Each group's ramp length, m: the requested one, at most half the gap to the nearest
/// other region (so the ramps stay disjoint).
fn ramp_lengths(baked: &BakedObject, groups: &[Group], ramp: &ClampRamp, size: Real) -> Vec<Real> {
    (0..groups.len())
        .map(|j| {
            let gap = (0..groups.len())
                .filter(|&k| k != j)
                .flat_map(|k| {
                    groups[k]
                        .held
                        .positions(baked)
                        .map(|x| groups[j].distance(x).0)
                        .collect::<Vec<_>>()
                })
                .fold(Real::INFINITY, Real::min);
            (ramp.length * size).min(0.5 * gap).max(1e-12 * size.max(1e-300))
        })
        .collect()
}

/// The free columns that survive the cutoff somewhere in the volume (their cut energy
/// Σ v r² w² is not negligible against the uncut one).
fn surviving_columns(baked: &BakedObject, cutoff: &Cutoff) -> Vec<usize> {
    let cutoff_at_cubature: Vec<Real> =
        baked.cubature.iter().map(|c| cutoff.eval(&c.rest).0).collect();
    (0..baked.columns)
        .filter(|&i| {
            let before: Real =
                baked.cubature.iter().map(|c| c.volume * c.weights[i] * c.weights[i]).sum();
            let after: Real = baked
                .cubature
                .iter()
                .zip(&cutoff_at_cubature)
                .map(|(c, r)| c.volume * (r * c.weights[i]).powi(2))
                .sum();
            after > 1e-18 * before && after > 0.0
        })
        .collect()
}

/// The clamped basis: the kept columns times the cutoff r (gradient r ∇w + w ∇r), then
/// one handle column b_j per group.
fn cut_columns(baked: &BakedObject, cutoff: &Cutoff, keep: &[usize]) -> BakedObject {
    let nk = keep.len() + cutoff.groups.len();
    baked.map_columns(nk, |x, w, g| {
        let (r, gr, handles) = cutoff.eval(x);
        let mut wo = Vec::with_capacity(nk);
        let mut go = Vec::with_capacity(if g.is_empty() { 0 } else { nk });
        for &i in keep {
            wo.push(r * w[i]);
            if !g.is_empty() {
                go.push(std::array::from_fn(|d| r * g[i][d] + w[i] * gr[d]));
            }
        }
        for (b, gb) in handles {
            wo.push(b);
            go.push(gb);
        }
        (wo, go)
    })
}

/// One [`Clamp`] per group, its handle column after the `kept` free ones, with its held
/// points' rest positions and lifted weights [w x, w y, w z, w] in the clamped basis `out`.
fn handles(cutoff: Cutoff, kept: usize, out: &BakedObject) -> Vec<Clamp> {
    let nk = kept + cutoff.groups.len();
    let lift = |w: &[Real], x: &[Real; 3]| -> Vec<Real> {
        w.iter().flat_map(|wi| [wi * x[0], wi * x[1], wi * x[2], *wi]).collect()
    };
    cutoff
        .groups
        .into_iter()
        .zip(cutoff.lengths)
        .enumerate()
        .map(|(j, (g, ramp))| {
            let held = g
                .held
                .cubature
                .iter()
                .map(|&p| {
                    (out.cubature[p].rest, lift(&out.cubature[p].weights, &out.cubature[p].rest))
                })
                .chain(g.held.vertices.iter().map(|&v| {
                    let x = out.surface.rest[v];
                    (x, lift(&out.surface.weights[v * nk..(v + 1) * nk], &x))
                }))
                .collect();
            Clamp {
                name: g.names.join(" + "),
                column: kept + j,
                motion: g.motion,
                pivot: g.pivot,
                ramp,
                held,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_fixture::{assert_gradients_match, toy_bake};
    use crate::{Keyframe, Subspace};
    use nalgebra::DVector;

    fn boxed(name: &str, lo: [Real; 3], hi: [Real; 3], motion: Motion) -> ClampSpec {
        ClampSpec { name: name.into(), region: PinRegion::Box(lo, hi), motion }
    }

    fn left(name: &str, motion: Motion) -> ClampSpec {
        boxed(name, [-1.0; 3], [-0.15, 1.0, 1.0], motion)
    }

    fn turn() -> Motion {
        Motion::Keyframes(vec![
            Keyframe { time: 0.0, translation: [0.0; 3], rotation: [0.0; 3] },
            Keyframe { time: 1.0, translation: [0.1, -0.2, 0.05], rotation: [0.4, -0.3, 0.9] },
        ])
    }

    /// z with arbitrary free coordinates and every handle at its transform for `time`.
    fn state(s: &Subspace, clamps: &[Clamp], time: Real) -> DVector<Real> {
        let mut z = DVector::from_fn(s.dim(), |i, _| ((i * 7919) % 13) as Real * 0.01 - 0.06);
        for c in clamps {
            let t = c.transform(time);
            for r in 0..3 {
                for col in 0..4 {
                    z[r * s.block() + 4 * c.column + col] = t[r][col];
                }
            }
        }
        z
    }

    #[test]
    fn held_points_follow_the_motion_exactly_whatever_the_free_coordinates() {
        let b = toy_bake();
        for shape in [RampShape::Linear, RampShape::Smooth] {
            let ramp = ClampRamp { length: 0.5, shape };
            let (c, clamps) = clamp_basis(&b, &[left("effects.pins[0]", turn())], &ramp).unwrap();
            assert!(c.check().is_ok());
            assert_eq!(c.columns, b.columns + 1);
            let s = Subspace::new(&c, 1000.0);
            let held_vertices = b.surface.rest.iter().filter(|x| x[0] <= -0.15).count();
            assert_eq!(clamps[0].held(), 25 + held_vertices);
            let z = state(&s, &clamps, 0.6);
            let e = clamps[0].max_error(&s, &z, 0.6);
            assert!(e < 1e-12, "{shape:?}: {e}");
        }
    }

    #[test]
    fn the_cutoff_gradients_match_finite_differences() {
        let b = toy_bake();
        let specs = [
            left("a", Motion::Static),
            ClampSpec {
                name: "b".into(),
                region: PinRegion::Sphere([0.2, 0.2, 0.2], 0.05),
                motion: turn(),
            },
        ];
        for shape in [RampShape::Linear, RampShape::Smooth] {
            let ramp = ClampRamp { length: 0.3, shape };
            let (c, clamps) = clamp_basis(&b, &specs, &ramp).unwrap();
            assert_eq!(clamps.len(), 2);
            // The ramps stay disjoint, so r + Σ b_j = 1 at every point.
            for p in &c.cubature {
                let k = c.columns;
                let rigid = b.cubature[0].weights[b.columns - 1];
                let sum = p.weights[k - 3] / rigid + p.weights[k - 2] + p.weights[k - 1];
                assert!((sum - 1.0).abs() < 1e-12, "{sum}");
            }
            // ∇(r W_i) and ∇b_j against central differences of the whole construction at
            // points moved off the grid (so no kink of the distance lies between).
            // The toy field and its gradient at x, as a one-vertex surface.
            let eval = |x: [Real; 3]| -> (Vec<Real>, Vec<[Real; 3]>) {
                let mut single = b.clone();
                single.surface.rest = vec![x];
                single.surface.weights =
                    vec![x[0] + 0.3 * x[1], x[1] * x[1] - 0.2 * x[2], (2.0 * x[2]).sin(), 0.5];
                single.surface.weight_gradients = vec![
                    [1.0, 0.3, 0.0],
                    [0.0, 2.0 * x[1], -0.2],
                    [0.0, 0.0, 2.0 * (2.0 * x[2]).cos()],
                    [0.0; 3],
                ];
                single.surface.faces.clear();
                single.contact_vertices.clear();
                let (o, _) = clamp_basis(&single, &specs, &ramp).unwrap();
                (o.surface.weights, o.surface.weight_gradients)
            };
            // Off the grid, so no kink of a distance lies between the samples.
            for x0 in [[-0.087, -0.087, -0.087], [0.013, 0.013, 0.013], [0.113, 0.013, 0.113]] {
                assert_gradients_match(eval, x0, 1e-5);
            }
        }
    }

    #[test]
    fn overlapping_pins_merge_when_they_agree_and_are_refused_when_not() {
        let b = toy_bake();
        let ramp = ClampRamp::default();
        let a = left("effects.pins[0]", Motion::Static);
        let overlap = boxed("effects.pins[1]", [-1.0; 3], [-0.05, 1.0, 0.0], Motion::Static);
        let (c, clamps) = clamp_basis(&b, &[a.clone(), overlap.clone()], &ramp).unwrap();
        assert_eq!(clamps.len(), 1);
        assert_eq!(clamps[0].name, "effects.pins[0] + effects.pins[1]");
        assert_eq!(c.columns, b.columns + 1);
        let moving = ClampSpec { motion: turn(), ..overlap };
        let e = clamp_basis(&b, &[a.clone(), moving], &ramp).unwrap_err();
        assert!(e.contains("effects.pins[0]") && e.contains("effects.pins[1]"), "{e}");
        assert!(e.contains("move differently"), "{e}");
        // A region that holds nothing is named.
        let far = boxed("effects.pins[2]", [5.0; 3], [6.0; 3], Motion::Static);
        let e = clamp_basis(&b, &[far], &ramp).unwrap_err();
        assert!(e.contains("effects.pins[2]") && e.contains("no cubature point"), "{e}");
        let bad = ClampSpec {
            name: "effects.pins[3]".into(),
            region: PinRegion::Vertices(vec![9999]),
            motion: Motion::Static,
        };
        assert!(clamp_basis(&b, &[bad], &ramp).unwrap_err().contains("9999"));
    }

    #[test]
    fn a_clamp_over_the_whole_body_leaves_only_its_handle() {
        let b = toy_bake();
        let all = boxed("effects.pins[0]", [-1.0; 3], [1.0; 3], turn());
        let (c, clamps) = clamp_basis(&b, &[all], &ClampRamp::default()).unwrap();
        assert_eq!(c.columns, 1);
        assert_eq!(clamps[0].column, 0);
        let s = Subspace::new(&c, 1000.0);
        let z = state(&s, &clamps, 0.7);
        assert!(clamps[0].max_error(&s, &z, 0.7) < 1e-12);
    }
}
