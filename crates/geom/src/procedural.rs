//! Procedural shapes for training corpora and tests, written as closed, outward-oriented OBJ
//! meshes. Dimensions are in metres so a generated file can be simulated as is.

use std::collections::HashMap;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::{GeomError, TriMesh, Vec3, write_obj};

/// The families of procedural shapes.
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
    /// Thin box; `dims` = side lengths with y the thin one.
    Plate,
}

impl ProceduralKind {
    /// All kinds, in a fixed order (the corpus cycles through them).
    pub const ALL: [ProceduralKind; 5] = [
        ProceduralKind::Box,
        ProceduralKind::Sphere,
        ProceduralKind::Capsule,
        ProceduralKind::Torus,
        ProceduralKind::Plate,
    ];

    /// Lower-case name, as used in file names and scene files.
    pub fn name(self) -> &'static str {
        match self {
            ProceduralKind::Box => "box",
            ProceduralKind::Sphere => "sphere",
            ProceduralKind::Capsule => "capsule",
            ProceduralKind::Torus => "torus",
            ProceduralKind::Plate => "plate",
        }
    }
}

/// One procedural shape: a kind and its dimensions (metres; meaning per [`ProceduralKind`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ProceduralShape {
    /// Which family.
    pub kind: ProceduralKind,
    /// Dimensions in metres, see [`ProceduralKind`].
    pub dims: [f64; 3],
}

impl ProceduralShape {
    /// A shape of `kind` with `dims`.
    pub fn new(kind: ProceduralKind, dims: [f64; 3]) -> Self {
        ProceduralShape { kind, dims }
    }

    /// A random member of `kind` with sizes between about 0.2 m and 1 m.
    pub fn random(kind: ProceduralKind, rng: &mut impl Rng) -> Self {
        let mut u = |lo: f64, hi: f64| lo + (hi - lo) * rng.random::<f64>();
        let dims = match kind {
            ProceduralKind::Box => [u(0.25, 0.8), u(0.25, 0.8), u(0.25, 0.8)],
            ProceduralKind::Sphere => [u(0.15, 0.4), u(0.15, 0.4), u(0.15, 0.4)],
            ProceduralKind::Capsule => [u(0.08, 0.2), u(0.2, 0.7), 0.0],
            ProceduralKind::Torus => {
                let major = u(0.2, 0.4);
                [major, major * u(0.25, 0.5), 0.0]
            }
            ProceduralKind::Plate => [u(0.4, 1.0), u(0.03, 0.08), u(0.4, 1.0)],
        };
        ProceduralShape { kind, dims }
    }

    /// The closed, outward-oriented triangle mesh of the shape, centred at the origin.
    pub fn mesh(&self) -> TriMesh {
        let [a, b, c] = self.dims;
        let mut mesh = match self.kind {
            ProceduralKind::Box | ProceduralKind::Plate => subdivided_box(self.dims, 8),
            ProceduralKind::Sphere => {
                let profile: Vec<(f64, f64)> = (0..=16)
                    .map(|i| {
                        let t = -PI / 2.0 + PI * i as f64 / 16.0;
                        (t.cos(), t.sin())
                    })
                    .collect();
                revolve(&profile, 32).map_vertices(|v| Vec3::new(v.x * a, v.y * b, v.z * c))
            }
            ProceduralKind::Capsule => {
                let (r, half) = (a, 0.5 * b);
                let mut profile = Vec::new();
                for i in 0..=8 {
                    let t = -PI / 2.0 + PI / 2.0 * i as f64 / 8.0;
                    profile.push((r * t.cos(), -half + r * t.sin()));
                }
                for i in 1..4 {
                    profile.push((r, -half + b * i as f64 / 4.0));
                }
                for i in 0..=8 {
                    let t = PI / 2.0 * i as f64 / 8.0;
                    profile.push((r * t.cos(), half + r * t.sin()));
                }
                revolve(&profile, 24)
            }
            ProceduralKind::Torus => torus(a, b, 32, 16),
        };
        if mesh.signed_volume() < 0.0 {
            for f in &mut mesh.faces {
                f.swap(1, 2);
            }
        }
        mesh
    }
}

/// Writes `count` random shapes (kinds cycling, sizes from `seed`) as OBJ files into `out`
/// plus `manifest.csv` (file, kind, dims). Returns the OBJ paths.
pub fn write_procedural_corpus(
    out: &Path,
    count: usize,
    seed: u64,
) -> Result<Vec<PathBuf>, GeomError> {
    std::fs::create_dir_all(out)
        .map_err(|source| GeomError::Io { path: out.to_path_buf(), source })?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut manifest = String::from("file,kind,dim0,dim1,dim2\n");
    let mut paths = Vec::with_capacity(count);
    for i in 0..count {
        let kind = ProceduralKind::ALL[i % ProceduralKind::ALL.len()];
        let shape = ProceduralShape::random(kind, &mut rng);
        let name = format!("shape_{i:04}_{}.obj", kind.name());
        let path = out.join(&name);
        write_obj(&path, &shape.mesh())?;
        let [d0, d1, d2] = shape.dims;
        manifest.push_str(&format!("{name},{},{d0:.6},{d1:.6},{d2:.6}\n", kind.name()));
        paths.push(path);
    }
    let mpath = out.join("manifest.csv");
    std::fs::write(&mpath, manifest).map_err(|source| GeomError::Io { path: mpath, source })?;
    Ok(paths)
}

/// A box with `n × n` quads per face and shared vertices (watertight).
fn subdivided_box(dims: [f64; 3], n: u32) -> TriMesh {
    let mut index: HashMap<[u32; 3], u32> = HashMap::new();
    let mut mesh = TriMesh { vertices: Vec::new(), faces: Vec::new() };
    let mut vid = |p: [u32; 3], mesh: &mut TriMesh| -> u32 {
        *index.entry(p).or_insert_with(|| {
            let v = Vec3::new(
                (p[0] as f64 / n as f64 - 0.5) * dims[0],
                (p[1] as f64 / n as f64 - 0.5) * dims[1],
                (p[2] as f64 / n as f64 - 0.5) * dims[2],
            );
            mesh.vertices.push(v);
            (mesh.vertices.len() - 1) as u32
        })
    };
    for axis in 0..3 {
        for side in [0, n] {
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            for i in 0..n {
                for j in 0..n {
                    let at = |di: u32, dj: u32| {
                        let mut p = [0u32; 3];
                        p[axis] = side;
                        p[u] = i + di;
                        p[v] = j + dj;
                        p
                    };
                    let q = [at(0, 0), at(1, 0), at(1, 1), at(0, 1)].map(|p| vid(p, &mut mesh));
                    // (u, v, axis) is right-handed, so CCW in (u, v) faces +axis.
                    if side == n {
                        mesh.faces.push([q[0], q[1], q[2]]);
                        mesh.faces.push([q[0], q[2], q[3]]);
                    } else {
                        mesh.faces.push([q[0], q[2], q[1]]);
                        mesh.faces.push([q[0], q[3], q[2]]);
                    }
                }
            }
        }
    }
    mesh
}

/// Surface of revolution about y of a profile `(radius, y)` running from the bottom pole to
/// the top pole (radius 0 at both ends).
fn revolve(profile: &[(f64, f64)], segments: u32) -> TriMesh {
    let rings = &profile[1..profile.len() - 1];
    let mut vertices = vec![Vec3::new(0.0, profile[0].1, 0.0)];
    for &(r, y) in rings {
        for s in 0..segments {
            let phi = 2.0 * PI * s as f64 / segments as f64;
            vertices.push(Vec3::new(r * phi.cos(), y, r * phi.sin()));
        }
    }
    vertices.push(Vec3::new(0.0, profile[profile.len() - 1].1, 0.0));
    let top = (vertices.len() - 1) as u32;
    let ring = |k: usize, s: u32| 1 + k as u32 * segments + s % segments;
    let mut faces = Vec::new();
    for s in 0..segments {
        faces.push([0, ring(0, s), ring(0, s + 1)]);
        faces.push([top, ring(rings.len() - 1, s + 1), ring(rings.len() - 1, s)]);
    }
    for k in 0..rings.len() - 1 {
        for s in 0..segments {
            let (a, b, c, d) = (ring(k, s), ring(k, s + 1), ring(k + 1, s + 1), ring(k + 1, s));
            faces.push([a, d, c]);
            faces.push([a, c, b]);
        }
    }
    TriMesh { vertices, faces }
}

fn torus(major: f64, minor: f64, nu: u32, nv: u32) -> TriMesh {
    let mut vertices = Vec::new();
    for i in 0..nu {
        let u = 2.0 * PI * i as f64 / nu as f64;
        for j in 0..nv {
            let v = 2.0 * PI * j as f64 / nv as f64;
            let rho = major + minor * v.cos();
            vertices.push(Vec3::new(rho * u.cos(), minor * v.sin(), rho * u.sin()));
        }
    }
    let id = |i: u32, j: u32| (i % nu) * nv + j % nv;
    let mut faces = Vec::new();
    for i in 0..nu {
        for j in 0..nv {
            faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    TriMesh { vertices, faces }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_is_closed_and_outward() {
        for kind in ProceduralKind::ALL {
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
        assert!(base.join("a/manifest.csv").exists());
    }
}
