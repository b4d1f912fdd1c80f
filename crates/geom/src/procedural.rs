//! Procedural shapes for training corpora and tests: closed (or deliberately open),
//! outward-oriented meshes in metres, so a generated file can be simulated as is. Families
//! cover what real meshes throw at the pipeline: sharp and smooth, genus > 0, thin, hollow,
//! bent, multi-part, open.

use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::implicit::{mesh_implicit, sdf};
use crate::primitives::{bend, hollow, merge, revolve, subdivided_box, twist};
use crate::{GeomError, TriMesh, Vec3, write_obj};

/// The families of procedural shapes. `dims` and `params` per family are listed here.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProceduralKind {
    /// Box; `dims` = side lengths.
    Box,
    /// Ellipsoid; `dims` = radii along x, y, z.
    Sphere,
    /// Capsule along y; `dims` = [radius, cylinder length, unused].
    Capsule,
    /// Torus around y; `dims` = [major radius, minor radius, unused].
    Torus,
    /// Thin box, aspect up to 1:50; `dims` = side lengths with y the thin one.
    Plate,
    /// Superquadric; `dims` = semi-axes, `params` = [ε₁, ε₂] (1 = ellipsoid, → 0 boxy).
    Superquadric,
    /// Union and differences of random boxes, spheres and cylinders (from `seed`) within
    /// a box of `dims`.
    Csg,
    /// Capsule along y bent into an arc; `dims` = [radius, length, unused],
    /// `params` = [arc angle, rad].
    BentRod,
    /// Rectangular rod along y twisted end to end; `dims` = [width, length, depth],
    /// `params` = [twist angle, rad].
    TwistedRod,
    /// Hollow ellipsoid; `dims` = outer radii, `params` = [wall thickness / largest radius].
    Shell,
    /// Two or three primitives placed side by side or interpenetrating (from `seed`)
    /// within a box of `dims`.
    Assembly,
    /// An open mesh: a box or ellipsoid of `dims` with a patch of faces removed;
    /// `params` = [fraction of faces removed].
    OpenShell,
    /// Metaballs (from `seed`) within a box of `dims`.
    Blob,
}

impl ProceduralKind {
    /// All kinds, in a fixed order (the corpus cycles through them).
    pub const ALL: [ProceduralKind; 13] = [
        ProceduralKind::Box,
        ProceduralKind::Sphere,
        ProceduralKind::Capsule,
        ProceduralKind::Torus,
        ProceduralKind::Plate,
        ProceduralKind::Superquadric,
        ProceduralKind::Csg,
        ProceduralKind::BentRod,
        ProceduralKind::TwistedRod,
        ProceduralKind::Shell,
        ProceduralKind::Assembly,
        ProceduralKind::OpenShell,
        ProceduralKind::Blob,
    ];

    /// Lower-case name, as used in file names, manifests and scene files.
    pub fn name(self) -> &'static str {
        match self {
            ProceduralKind::Box => "box",
            ProceduralKind::Sphere => "sphere",
            ProceduralKind::Capsule => "capsule",
            ProceduralKind::Torus => "torus",
            ProceduralKind::Plate => "plate",
            ProceduralKind::Superquadric => "superquadric",
            ProceduralKind::Csg => "csg",
            ProceduralKind::BentRod => "bent_rod",
            ProceduralKind::TwistedRod => "twisted_rod",
            ProceduralKind::Shell => "shell",
            ProceduralKind::Assembly => "assembly",
            ProceduralKind::OpenShell => "open_shell",
            ProceduralKind::Blob => "blob",
        }
    }
}

/// One procedural shape: a family, its dimensions (metres), family parameters and a seed
/// for the families built from random parts.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProceduralShape {
    /// Which family.
    pub kind: ProceduralKind,
    /// Dimensions in metres, see [`ProceduralKind`].
    pub dims: [f64; 3],
    /// Family parameters, see [`ProceduralKind`] (defaults apply when missing).
    #[serde(default)]
    pub params: Vec<f64>,
    /// Seed of the random parts (CSG, assembly, open shell, blob).
    #[serde(default)]
    pub seed: u64,
}

/// Grid cells along the longest side for implicit families.
const IMPLICIT_RESOLUTION: usize = 40;

impl ProceduralShape {
    /// A shape of `kind` with `dims`, default parameters and seed 0.
    pub fn new(kind: ProceduralKind, dims: [f64; 3]) -> Self {
        ProceduralShape { kind, dims, params: Vec::new(), seed: 0 }
    }

    fn param(&self, i: usize, default: f64) -> f64 {
        self.params.get(i).copied().filter(|v| v.is_finite()).unwrap_or(default)
    }

    /// A random member of `kind` with sizes between about 0.2 m and 1 m.
    pub fn random(kind: ProceduralKind, rng: &mut impl Rng) -> Self {
        let mut u = |lo: f64, hi: f64| lo + (hi - lo) * rng.random::<f64>();
        let (dims, params) = match kind {
            ProceduralKind::Box => ([u(0.25, 0.8), u(0.25, 0.8), u(0.25, 0.8)], vec![]),
            ProceduralKind::Sphere => ([u(0.15, 0.4), u(0.15, 0.4), u(0.15, 0.4)], vec![]),
            ProceduralKind::Capsule => ([u(0.08, 0.2), u(0.2, 0.7), 0.0], vec![]),
            ProceduralKind::Torus => {
                let major = u(0.2, 0.4);
                ([major, major * u(0.25, 0.5), 0.0], vec![])
            }
            ProceduralKind::Plate => ([u(0.4, 1.0), u(0.02, 0.08), u(0.4, 1.0)], vec![]),
            ProceduralKind::Superquadric => {
                ([u(0.15, 0.4), u(0.15, 0.4), u(0.15, 0.4)], vec![u(0.3, 2.0), u(0.3, 2.0)])
            }
            ProceduralKind::Csg | ProceduralKind::Assembly | ProceduralKind::Blob => {
                ([u(0.4, 0.8), u(0.4, 0.8), u(0.4, 0.8)], vec![])
            }
            ProceduralKind::BentRod => ([u(0.04, 0.1), u(0.5, 1.0), 0.0], vec![u(0.5, 2.5)]),
            ProceduralKind::TwistedRod => {
                ([u(0.06, 0.15), u(0.5, 1.0), u(0.03, 0.08)], vec![u(1.0, 4.0)])
            }
            ProceduralKind::Shell => ([u(0.2, 0.4), u(0.2, 0.4), u(0.2, 0.4)], vec![u(0.02, 0.15)]),
            ProceduralKind::OpenShell => {
                ([u(0.3, 0.7), u(0.3, 0.7), u(0.3, 0.7)], vec![u(0.03, 0.15)])
            }
        };
        ProceduralShape { kind, dims, params, seed: rng.random() }
    }

    /// The triangle mesh of the shape, centred near the origin.
    pub fn mesh(&self) -> TriMesh {
        let [a, b, c] = self.dims;
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        let mut mesh = match self.kind {
            ProceduralKind::Box | ProceduralKind::Plate => subdivided_box(self.dims, 8),
            ProceduralKind::Sphere => ellipsoid(self.dims),
            ProceduralKind::Capsule => capsule(a, b),
            ProceduralKind::Torus => crate::primitives::torus_mesh(a, b, 32, 16),
            ProceduralKind::Superquadric => {
                let (e1, e2) =
                    (self.param(0, 1.0).clamp(0.1, 4.0), self.param(1, 1.0).clamp(0.1, 4.0));
                let f = move |p: &Vec3| {
                    let xy = ((p.x / a).abs().powf(2.0 / e2) + (p.y / b).abs().powf(2.0 / e2))
                        .powf(e2 / e1);
                    (xy + (p.z / c).abs().powf(2.0 / e1)).powf(e1 / 2.0) - 1.0
                };
                let h = Vec3::new(a, b, c);
                mesh_implicit(&f, -h, h, IMPLICIT_RESOLUTION)
            }
            ProceduralKind::Csg => csg(self.dims, &mut rng),
            ProceduralKind::BentRod => bend(&capsule(a, b), self.param(0, 1.5)),
            ProceduralKind::TwistedRod => {
                let rod = subdivided_box([a, b, c], 12);
                twist(&rod, self.param(0, 2.0))
            }
            ProceduralKind::Shell => {
                let t = self.param(0, 0.05).clamp(0.01, 0.5) * a.max(b).max(c);
                let inner = [a - t, b - t, c - t].map(|r| r.max(0.2 * t));
                hollow(&ellipsoid(self.dims), &ellipsoid(inner))
            }
            ProceduralKind::Assembly => assembly(self.dims, &mut rng),
            ProceduralKind::OpenShell => {
                let base = if rng.random::<bool>() {
                    subdivided_box(self.dims, 10)
                } else {
                    ellipsoid(self.dims.map(|d| 0.5 * d))
                };
                remove_patch(base, self.param(0, 0.08).clamp(0.0, 0.5), &mut rng)
            }
            ProceduralKind::Blob => blob(self.dims, &mut rng),
        };
        if mesh.signed_volume() < 0.0 {
            mesh.faces.iter_mut().for_each(|f| f.swap(1, 2));
        }
        mesh
    }
}

fn ellipsoid(radii: [f64; 3]) -> TriMesh {
    let profile: Vec<(f64, f64)> = (0..=16)
        .map(|i| {
            let t = -PI / 2.0 + PI * i as f64 / 16.0;
            (t.cos(), t.sin())
        })
        .collect();
    revolve(&profile, 32)
        .map_vertices(|v| Vec3::new(v.x * radii[0], v.y * radii[1], v.z * radii[2]))
}

fn capsule(r: f64, length: f64) -> TriMesh {
    let half = 0.5 * length;
    let mut profile = Vec::new();
    for i in 0..=8 {
        let t = -PI / 2.0 + PI / 2.0 * i as f64 / 8.0;
        profile.push((r * t.cos(), -half + r * t.sin()));
    }
    for i in 1..8 {
        profile.push((r, -half + length * i as f64 / 8.0));
    }
    for i in 0..=8 {
        let t = PI / 2.0 * i as f64 / 8.0;
        profile.push((r * t.cos(), half + r * t.sin()));
    }
    revolve(&profile, 24)
}

/// A random primitive's field inside `box_half`: (sdf, centre).
fn random_primitive(half: Vec3, rng: &mut impl Rng) -> Box<dyn Fn(&Vec3) -> f64> {
    let c = Vec3::from_fn(|i, _| rng.random_range(-0.4..0.4) * half[i]);
    let s = half.min();
    match rng.random_range(0..3) {
        0 => {
            let r = rng.random_range(0.35..0.6) * s;
            Box::new(move |p| sdf::sphere(p, &c, r))
        }
        1 => {
            let b = Vec3::from_fn(|i, _| rng.random_range(0.3..0.6) * half[i]);
            Box::new(move |p| sdf::cuboid(p, &c, &b))
        }
        _ => {
            let (r, h) = (rng.random_range(0.2..0.45) * s, rng.random_range(0.4..0.8) * half.y);
            Box::new(move |p| sdf::cylinder(p, &c, r, h))
        }
    }
}

fn csg(dims: [f64; 3], rng: &mut impl Rng) -> TriMesh {
    let half = Vec3::from(dims) * 0.5;
    let base: Vec<_> = (0..rng.random_range(2..4)).map(|_| random_primitive(half, rng)).collect();
    let cuts: Vec<_> =
        (0..rng.random_range(1..3)).map(|_| random_primitive(half * 0.6, rng)).collect();
    let f = move |p: &Vec3| {
        let union = base.iter().map(|g| g(p)).fold(f64::INFINITY, f64::min);
        cuts.iter().map(|g| -g(p)).fold(union, f64::max)
    };
    let mesh = mesh_implicit(&f, -half, half, IMPLICIT_RESOLUTION);
    if mesh.faces.is_empty() { subdivided_box(dims, 8) } else { mesh }
}

fn assembly(dims: [f64; 3], rng: &mut impl Rng) -> TriMesh {
    let n = rng.random_range(2..4);
    let parts: Vec<TriMesh> = (0..n)
        .map(|i| {
            let size = [dims[0] / n as f64, dims[1] * 0.6, dims[2] * 0.6]
                .map(|d| d * rng.random_range(0.7..1.0));
            let shape = match rng.random_range(0..3) {
                0 => subdivided_box(size, 6),
                1 => ellipsoid(size.map(|d| 0.5 * d)),
                _ => capsule(0.3 * size[0].min(size[2]), size[1]),
            };
            // Side by side along x; a negative gap makes parts interpenetrate.
            let x = (i as f64 + 0.5) / n as f64 * dims[0] - 0.5 * dims[0]
                + rng.random_range(-0.05..0.05) * dims[0];
            let y = rng.random_range(-0.15..0.15) * dims[1];
            shape.map_vertices(|v| v + Vec3::new(x, y, 0.0))
        })
        .collect();
    merge(&parts)
}

/// Removes the faces nearest to a random surface point, `fraction` of them.
fn remove_patch(mut mesh: TriMesh, fraction: f64, rng: &mut impl Rng) -> TriMesh {
    let seed = mesh.corners(rng.random_range(0..mesh.faces.len()))[0];
    let mut order: Vec<(f64, usize)> =
        (0..mesh.faces.len()).map(|f| ((mesh.corners(f)[0] - seed).norm(), f)).collect();
    order.sort_by(|x, y| x.0.total_cmp(&y.0));
    let remove: std::collections::HashSet<usize> =
        order.iter().take((fraction * mesh.faces.len() as f64) as usize).map(|x| x.1).collect();
    let mut f = 0;
    mesh.faces.retain(|_| {
        f += 1;
        !remove.contains(&(f - 1))
    });
    mesh
}

fn blob(dims: [f64; 3], rng: &mut impl Rng) -> TriMesh {
    let half = Vec3::from(dims) * 0.5;
    let balls: Vec<(Vec3, f64)> = (0..rng.random_range(3..7))
        .map(|_| {
            (
                Vec3::from_fn(|i, _| rng.random_range(-0.45..0.45) * half[i]),
                rng.random_range(0.25..0.45) * half.min(),
            )
        })
        .collect();
    // Metaball field Σ r²/d², surface at 1; f < 0 inside.
    let f = move |p: &Vec3| {
        1.0 - balls.iter().map(|(c, r)| r * r / ((p - c).norm_squared() + 1e-12)).sum::<f64>()
    };
    mesh_implicit(&f, -half * 1.2, half * 1.2, IMPLICIT_RESOLUTION)
}

/// Which split a corpus entry belongs to.
fn split_of(u: f64) -> &'static str {
    if u < 0.8 {
        "train"
    } else if u < 0.9 {
        "val"
    } else {
        "test"
    }
}

/// Writes `count` random shapes (families cycling, sizes and parts from `seed`) as OBJ files
/// into `out`, plus `manifest.tsv`: file, family, split (80/10/10, from the seed), dims,
/// params and seed of every shape. Returns the OBJ paths.
pub fn write_procedural_corpus(
    out: &Path,
    count: usize,
    seed: u64,
) -> Result<Vec<PathBuf>, GeomError> {
    std::fs::create_dir_all(out)
        .map_err(|source| GeomError::Io { path: out.to_path_buf(), error: source })?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut manifest = String::from("file\tfamily\tsplit\tdims\tparams\tseed\n");
    let mut paths = Vec::with_capacity(count);
    for i in 0..count {
        let kind = ProceduralKind::ALL[i % ProceduralKind::ALL.len()];
        let shape = ProceduralShape::random(kind, &mut rng);
        let split = split_of(rng.random());
        let name = format!("shape_{i:04}_{}.obj", kind.name());
        let path = out.join(&name);
        write_obj(&path, &shape.mesh())?;
        let list = |v: &[f64]| v.iter().map(|x| format!("{x:.6}")).collect::<Vec<_>>().join(",");
        manifest.push_str(&format!(
            "{name}\t{}\t{split}\t{}\t{}\t{}\n",
            kind.name(),
            list(&shape.dims),
            list(&shape.params),
            shape.seed
        ));
        paths.push(path);
    }
    let mpath = out.join("manifest.tsv");
    std::fs::write(&mpath, manifest)
        .map_err(|source| GeomError::Io { path: mpath, error: source })?;
    Ok(paths)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    #[test]
    fn every_closed_kind_is_closed_and_outward() {
        for kind in ProceduralKind::ALL {
            // Assemblies may interpenetrate and open shells have holes: not closed by design.
            if matches!(kind, ProceduralKind::OpenShell | ProceduralKind::Assembly) {
                continue;
            }
            let mut rng = ChaCha8Rng::seed_from_u64(1);
            let m = ProceduralShape::random(kind, &mut rng).mesh();
            assert!(m.signed_volume() > 0.0, "{kind:?}");
            // Closed: every edge is shared by exactly two faces, in opposite directions.
            let mut edges: HashMap<(u32, u32), i32> = HashMap::new();
            for f in &m.faces {
                for k in 0..3 {
                    *edges.entry((f[k], f[(k + 1) % 3])).or_default() += 1;
                }
            }
            for (&(a, b), &n) in &edges {
                assert_eq!(n, 1, "{kind:?}: edge {a}-{b} used {n} times");
                assert_eq!(edges.get(&(b, a)), Some(&1), "{kind:?}: edge {a}-{b} unmatched");
            }
        }
    }

    #[test]
    fn torus_volume_is_analytic() {
        let m = ProceduralShape::new(ProceduralKind::Torus, [0.3, 0.1, 0.0]).mesh();
        // A 16-gon cross-section on a 32-gon ring holds ~3.2 % less than the smooth torus.
        let exact = 2.0 * PI * PI * 0.3 * 0.01;
        let polygonal = exact * (8.0 * (PI / 8.0).sin() / PI) * (16.0 * (PI / 16.0).sin() / PI);
        assert!((m.signed_volume() - polygonal).abs() / polygonal < 0.01);
    }

    #[test]
    fn corpus_is_deterministic() {
        let base = std::env::temp_dir().join(format!("physskin-corpus-{}", std::process::id()));
        let a = write_procedural_corpus(&base.join("a"), 5, 9).unwrap();
        let b = write_procedural_corpus(&base.join("b"), 5, 9).unwrap();
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(std::fs::read(x).unwrap(), std::fs::read(y).unwrap());
        }
        let manifest = std::fs::read_to_string(base.join("a/manifest.tsv")).unwrap();
        assert_eq!(manifest.lines().count(), 6);
        assert!(manifest.lines().nth(1).unwrap().starts_with("shape_0000_box.obj\tbox\t"));
    }
}
