//! STL, binary and ascii. Vertices are welded by exact position so the mesh has shared
//! vertices (edges, components and sharp-edge detection need them).

use std::collections::HashMap;
use std::path::Path;

use crate::{GeomError, TriMesh, Vec3};

/// Parses STL bytes (binary when the size matches the triangle count, else ascii).
pub fn parse_stl(bytes: &[u8], path: &Path) -> Result<TriMesh, GeomError> {
    if let Some(n) = super::bytes_at::<4>(bytes, 80) {
        let n = u32::from_le_bytes(n) as usize;
        if bytes.len() == 84 + n.saturating_mul(50) {
            if n > super::MAX_FACES {
                return Err(super::too_many_faces(path, n));
            }
            return Ok(binary(bytes, n));
        }
    }
    if bytes.trim_ascii_start().starts_with(b"solid") {
        return ascii(bytes, path);
    }
    if let Some(n) = super::bytes_at::<4>(bytes, 80) {
        let n = u32::from_le_bytes(n) as usize;
        return Err(GeomError::invalid(
            path,
            format!(
                "binary STL header declares {n} triangles ({} bytes) but the file has {} bytes (truncated?)",
                84 + n.saturating_mul(50),
                bytes.len()
            ),
        ));
    }
    Err(GeomError::invalid(path, "neither a binary STL (too short) nor an ascii STL (no `solid`)"))
}

fn binary(bytes: &[u8], n: usize) -> TriMesh {
    let mut w = Welder::default();
    for t in 0..n {
        let base = 84 + 50 * t + 12;
        let f = |k: usize| {
            // The caller checked the length against the triangle count.
            super::bytes_at::<4>(bytes, base + 4 * k)
                .map_or(f64::NAN, |b| f32::from_le_bytes(b) as f64)
        };
        let tri = [0, 1, 2].map(|c| w.vertex(Vec3::new(f(3 * c), f(3 * c + 1), f(3 * c + 2))));
        w.faces.push(tri);
    }
    w.finish()
}

fn ascii(bytes: &[u8], path: &Path) -> Result<TriMesh, GeomError> {
    let text = String::from_utf8_lossy(bytes);
    let mut w = Welder::default();
    let mut corners = Vec::with_capacity(3);
    for (i, line) in text.lines().enumerate() {
        let mut t = line.split_whitespace();
        match t.next() {
            Some("vertex") => {
                let mut c = [0.0; 3];
                for slot in &mut c {
                    let tok = t.next().unwrap_or("");
                    *slot = tok.parse().map_err(|_| GeomError::Parse {
                        path: path.to_path_buf(),
                        line: i + 1,
                        message: format!("vertex coordinate {tok:?} is not a number"),
                    })?;
                }
                corners.push(w.vertex(Vec3::new(c[0], c[1], c[2])));
            }
            Some("endloop") => {
                if corners.len() != 3 {
                    return Err(GeomError::Parse {
                        path: path.to_path_buf(),
                        line: i + 1,
                        message: format!("facet has {} vertices, expected 3", corners.len()),
                    });
                }
                w.faces.push([corners[0], corners[1], corners[2]]);
                corners.clear();
            }
            _ => {}
        }
    }
    Ok(w.finish())
}

#[derive(Default)]
struct Welder {
    index: HashMap<[u64; 3], u32>,
    vertices: Vec<Vec3>,
    faces: Vec<[u32; 3]>,
}

impl Welder {
    fn vertex(&mut self, v: Vec3) -> u32 {
        let key = [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()];
        let vertices = &mut self.vertices;
        *self.index.entry(key).or_insert_with(|| {
            vertices.push(v);
            (vertices.len() - 1) as u32
        })
    }

    fn finish(self) -> TriMesh {
        TriMesh { vertices: self.vertices, faces: self.faces }
    }
}

/// Writes a binary STL.
pub fn write_stl(path: &Path, mesh: &TriMesh) -> Result<(), GeomError> {
    let mut out = vec![0u8; 80];
    out[..22].copy_from_slice(b"physskin binary STL   ");
    out.extend((mesh.faces.len() as u32).to_le_bytes());
    for f in 0..mesh.faces.len() {
        let n = mesh.face_cross(f);
        let n = if n.norm() > 0.0 { n.normalize() } else { n };
        for v in std::iter::once(n).chain(mesh.corners(f)) {
            for c in [v.x, v.y, v.z] {
                out.extend((c as f32).to_le_bytes());
            }
        }
        out.extend([0u8, 0]);
    }
    std::fs::write(path, out)
        .map_err(|source| GeomError::Io { path: path.to_path_buf(), error: source })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ProceduralKind, ProceduralShape};

    #[test]
    fn binary_round_trip_welds_vertices() {
        let m = ProceduralShape::new(ProceduralKind::Box, [1.0, 0.5, 0.25]).mesh();
        let p = std::env::temp_dir().join(format!("physskin-stl-{}.stl", std::process::id()));
        write_stl(&p, &m).unwrap();
        let r = parse_stl(&std::fs::read(&p).unwrap(), &p).unwrap();
        assert_eq!(r.faces.len(), m.faces.len());
        assert_eq!(r.vertices.len(), m.vertices.len(), "welded back to shared vertices");
        assert!((r.signed_volume() - m.signed_volume()).abs() < 1e-6);
    }

    #[test]
    fn ascii_stl() {
        let s = b"solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n";
        let m = parse_stl(s, Path::new("t.stl")).unwrap();
        assert_eq!(m.faces, vec![[0, 1, 2]]);
        let e = parse_stl(b"solid t\nvertex 0 x 0\n", Path::new("u.stl")).unwrap_err().to_string();
        assert!(e.contains("u.stl:2"), "{e}");
    }
}
