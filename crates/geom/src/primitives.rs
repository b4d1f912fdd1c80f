//! Mesh builders for the procedural families: subdivided boxes, surfaces of revolution,
//! tori, and the vertex maps that bend and twist rods.

use std::collections::HashMap;
use std::f64::consts::PI;

use crate::{TriMesh, Vec3};

/// A box with `n × n` quads per face and shared vertices (watertight).
pub(crate) fn subdivided_box(dims: [f64; 3], n: u32) -> TriMesh {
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
pub(crate) fn revolve(profile: &[(f64, f64)], segments: u32) -> TriMesh {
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

/// A torus with `nu × nv` quads (also used by tests that need large meshes).
pub(crate) fn torus_mesh(major: f64, minor: f64, nu: u32, nv: u32) -> TriMesh {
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

/// Bends a rod lying along y into an arc of total angle `angle` (radians) in the x-y plane.
pub(crate) fn bend(mesh: &TriMesh, angle: f64) -> TriMesh {
    let (lo, hi) = mesh.bounds();
    let length = hi.y - lo.y;
    if angle.abs() < 1e-9 || length <= 0.0 {
        return mesh.clone();
    }
    let radius = length / angle;
    mesh.map_vertices(|v| {
        let theta = (v.y - lo.y) / length * angle - 0.5 * angle;
        let r = radius - v.x;
        Vec3::new(radius - r * theta.cos(), r * theta.sin(), v.z)
    })
}

/// Twists a rod lying along y by `angle` radians from end to end.
pub(crate) fn twist(mesh: &TriMesh, angle: f64) -> TriMesh {
    let (lo, hi) = mesh.bounds();
    let length = (hi.y - lo.y).max(1e-12);
    mesh.map_vertices(|v| {
        let t = ((v.y - lo.y) / length - 0.5) * angle;
        let (s, c) = t.sin_cos();
        Vec3::new(c * v.x - s * v.z, v.y, s * v.x + c * v.z)
    })
}

/// Concatenates meshes (parts may touch or overlap: the winding-number inside test
/// handles the union).
pub(crate) fn merge(parts: &[TriMesh]) -> TriMesh {
    let mut out = TriMesh { vertices: Vec::new(), faces: Vec::new() };
    for p in parts {
        let base = out.vertices.len() as u32;
        out.vertices.extend(&p.vertices);
        out.faces.extend(p.faces.iter().map(|f| f.map(|k| k + base)));
    }
    out
}

/// A closed shell: `outer` plus `inner` with its faces flipped (the wall is the inside).
pub(crate) fn hollow(outer: &TriMesh, inner: &TriMesh) -> TriMesh {
    let mut flipped = inner.clone();
    flipped.faces.iter_mut().for_each(|f| f.swap(1, 2));
    merge(&[outer.clone(), flipped])
}
