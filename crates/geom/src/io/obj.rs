//! Wavefront OBJ: enough of the format for real-world files (polygons fan-triangulated,
//! `v/vt/vn` face syntax, negative indices, groups, materials and free-form data ignored).

use std::fmt::Write as _;
use std::path::Path;

use crate::{GeomError, TriMesh, Vec3};

/// Reads and validates an OBJ file. Errors name the file and, for syntax, the line.
pub fn read_obj(path: &Path) -> Result<TriMesh, GeomError> {
    let bytes = std::fs::read(path)
        .map_err(|source| GeomError::Io { path: path.to_path_buf(), error: source })?;
    let text = String::from_utf8_lossy(&bytes);
    let mesh = parse_obj(&text, path)?;
    mesh.validate(path)?;
    Ok(mesh)
}

/// Parses OBJ text; `path` is only used in error messages. Does not validate geometry.
pub fn parse_obj(text: &str, path: &Path) -> Result<TriMesh, GeomError> {
    let mut vertices = Vec::new();
    let mut faces = Vec::new();
    let err =
        |line: usize, message: String| GeomError::Parse { path: path.to_path_buf(), line, message };
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = raw.split('#').next().unwrap_or("").trim();
        let mut tokens = line.split_whitespace();
        match tokens.next() {
            Some("v") => {
                let mut c = [0.0f64; 3];
                for (k, slot) in c.iter_mut().enumerate() {
                    let t = tokens.next().ok_or_else(|| {
                        err(line_no, format!("vertex has {k} coordinates, needs 3"))
                    })?;
                    *slot = t.parse().map_err(|_| {
                        err(line_no, format!("vertex coordinate {t:?} is not a number"))
                    })?;
                }
                vertices.push(Vec3::new(c[0], c[1], c[2]));
            }
            Some("f") => {
                let mut poly = Vec::with_capacity(4);
                for t in tokens {
                    let idx = t.split('/').next().unwrap_or("");
                    let k: i64 = idx
                        .parse()
                        .map_err(|_| err(line_no, format!("face index {t:?} is not an integer")))?;
                    let n = vertices.len() as i64;
                    let resolved = if k > 0 { k - 1 } else { n + k };
                    if k == 0 || resolved < 0 || resolved >= n {
                        return Err(err(
                            line_no,
                            format!("face index {k} is out of range ({n} vertices defined so far)"),
                        ));
                    }
                    poly.push(resolved as u32);
                }
                if poly.len() < 3 {
                    return Err(err(
                        line_no,
                        format!("face has {} vertices, needs ≥ 3", poly.len()),
                    ));
                }
                for j in 1..poly.len() - 1 {
                    faces.push([poly[0], poly[j], poly[j + 1]]);
                }
                if faces.len() > super::MAX_FACES {
                    return Err(super::too_many_faces(path, faces.len()));
                }
            }
            _ => {}
        }
    }
    Ok(TriMesh { vertices, faces })
}

/// Writes a mesh as OBJ (vertices then faces, 1-based).
pub fn write_obj(path: &Path, mesh: &TriMesh) -> Result<(), GeomError> {
    write_obj_positions(path, mesh.vertices.iter().map(|v| [v.x, v.y, v.z]), &mesh.faces)
}

/// Writes positions + faces as OBJ without building a [`TriMesh`]; the frame writer's path.
pub fn write_obj_positions(
    path: &Path,
    positions: impl IntoIterator<Item = [f64; 3]>,
    faces: &[[u32; 3]],
) -> Result<(), GeomError> {
    let mut out = String::with_capacity(faces.len() * 40);
    for p in positions {
        let _ = writeln!(out, "v {:.7} {:.7} {:.7}", p[0], p[1], p[2]);
    }
    for f in faces {
        let _ = writeln!(out, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1);
    }
    std::fs::write(path, out)
        .map_err(|source| GeomError::Io { path: path.to_path_buf(), error: source })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quads_negative_indices_and_slashes() {
        let text = "# cube face\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\ng top\nf -4/1/1 -3/2/1 -2/3/1 -1/4/1\n";
        let m = parse_obj(text, Path::new("t.obj")).unwrap();
        assert_eq!(m.faces, vec![[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn errors_name_file_and_line() {
        let e = parse_obj("v 0 0 0\nf 1 2 3\n", Path::new("bad.obj")).unwrap_err().to_string();
        assert!(e.starts_with("bad.obj:2:"), "{e}");
        let e = parse_obj("v 0 zero 0\n", Path::new("bad.obj")).unwrap_err().to_string();
        assert!(e.contains("bad.obj:1:") && e.contains("zero"), "{e}");
    }

    #[test]
    fn write_then_read_round_trips() {
        let dir = std::env::temp_dir().join(format!("physskin-obj-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let m = crate::ProceduralShape::new(crate::ProceduralKind::Sphere, [0.5, 0.5, 0.5]).mesh();
        let p = dir.join("s.obj");
        write_obj(&p, &m).unwrap();
        let r = read_obj(&p).unwrap();
        assert_eq!(r.faces, m.faces);
        assert!((r.vertices[7] - m.vertices[7]).norm() < 1e-6);
    }
}
