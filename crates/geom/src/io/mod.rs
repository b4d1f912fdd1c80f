//! Readers and writers. [`read_shape`] picks the format by content (PLY and binary STL
//! have signatures) and then by extension, and returns a mesh, a point cloud or a splat
//! scene; every reader validates what it returns.
//!
//! Why our own readers (checked Dec 2026): `ply-rs` is unmaintained since 2020 (and pulled
//! a CVE through linked-hash-map); its maintained fork `ply-rs-bw` 3.0 and `serde-ply` 0.2
//! are fine crates, as are `tobj` and `stl_io`, but none gives all of what the pipeline
//! needs from files in the wild: one error type that names the file and the line (ascii) or
//! byte offset (binary), declared counts checked against the bytes actually present before
//! anything is allocated (a hostile header cannot make us allocate without bound), and
//! 3DGS properties kept with their declared types so a scene round-trips byte for byte.
//! The formats are small; the fuzz test in `tests/fuzz_readers.rs` holds the readers to it.

mod obj;
pub mod paths;
mod ply;
mod stl;
mod xyz;

use std::path::Path;

pub use obj::{parse_obj, read_obj, write_obj, write_obj_positions};
pub use ply::{PlyData, PlyScalar, parse_ply, write_ply};
pub use stl::{parse_stl, write_stl};
pub use xyz::{parse_xyz, write_xyz};

use crate::{GaussianSplats, GeomError, PointCloud, TriMesh};

/// Files larger than this are refused (about 10M faces of binary STL).
pub const MAX_FILE_BYTES: u64 = 512 << 20;
/// Meshes with more triangles than this are refused; decimate them first.
pub const MAX_FACES: usize = 10_000_000;

/// `N` bytes of `b` from `at`, or `None` past the end, so a reader never panics on short data.
pub(crate) fn bytes_at<const N: usize>(b: &[u8], at: usize) -> Option<[u8; N]> {
    b.get(at..at.checked_add(N)?)?.try_into().ok()
}

pub(crate) fn too_many_faces(path: &Path, n: usize) -> GeomError {
    GeomError::invalid(
        path,
        format!("{n} triangles exceed the limit of {MAX_FACES}; decimate the mesh first"),
    )
}

/// What a shape file holds.
#[derive(Debug, Clone)]
pub enum Shape {
    /// A triangle mesh (polygons triangulated).
    Mesh(TriMesh),
    /// Points, with normals when the file has them.
    Points(PointCloud),
    /// A 3D Gaussian Splatting scene.
    Splats(GaussianSplats),
}

impl Shape {
    /// "mesh", "point cloud" or "Gaussian splats".
    pub fn kind(&self) -> &'static str {
        match self {
            Shape::Mesh(_) => "mesh",
            Shape::Points(_) => "point cloud",
            Shape::Splats(_) => "Gaussian splats",
        }
    }
}

/// Reads any supported file: OBJ, PLY (mesh, point cloud or 3DGS), STL, XYZ.
pub fn read_shape(path: &Path) -> Result<Shape, GeomError> {
    let meta = std::fs::metadata(path)
        .map_err(|source| GeomError::Io { path: path.to_path_buf(), error: source })?;
    if meta.len() > MAX_FILE_BYTES {
        return Err(GeomError::invalid(
            path,
            format!(
                "{} bytes exceeds the {} MiB limit; decimate the mesh first",
                meta.len(),
                MAX_FILE_BYTES >> 20
            ),
        ));
    }
    let bytes = std::fs::read(path)
        .map_err(|source| GeomError::Io { path: path.to_path_buf(), error: source })?;
    parse_shape(&bytes, path)
}

/// Parses shape bytes; `path` gives the extension hint and names the file in errors.
pub fn parse_shape(bytes: &[u8], path: &Path) -> Result<Shape, GeomError> {
    if bytes.iter().all(u8::is_ascii_whitespace) {
        return Err(GeomError::invalid(path, "the file is empty"));
    }
    let ext =
        path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    let shape = if bytes.starts_with(b"ply") {
        let data = parse_ply(bytes, path)?;
        if GaussianSplats::is_splat(&data) {
            Shape::Splats(GaussianSplats::from_ply(data, path)?)
        } else {
            let points = data.vectors(["x", "y", "z"]).ok_or_else(|| {
                GeomError::invalid(path, "the PLY vertices have no x, y, z properties")
            })?;
            if data.faces.is_empty() {
                Shape::Points(PointCloud { normals: data.vectors(["nx", "ny", "nz"]), points })
            } else {
                let mut faces = Vec::with_capacity(data.faces.len());
                if data.faces.len() > MAX_FACES {
                    return Err(too_many_faces(path, data.faces.len()));
                }
                for (i, f) in data.faces.iter().enumerate() {
                    if f.len() < 3 {
                        return Err(GeomError::invalid(
                            path,
                            format!("face {} has {} vertices, needs ≥ 3", i + 1, f.len()),
                        ));
                    }
                    for j in 1..f.len() - 1 {
                        faces.push([f[0], f[j], f[j + 1]]);
                    }
                }
                Shape::Mesh(TriMesh { vertices: points, faces })
            }
        }
    } else if ext == "stl" || bytes.starts_with(b"solid") || looks_like_binary_stl(bytes) {
        Shape::Mesh(parse_stl(bytes, path)?)
    } else if ext == "obj" {
        Shape::Mesh(parse_obj(&String::from_utf8_lossy(bytes), path)?)
    } else if ext == "xyz" || ext == "txt" || ext == "pts" {
        Shape::Points(parse_xyz(&String::from_utf8_lossy(bytes), path)?)
    } else {
        return Err(GeomError::invalid(
            path,
            format!(
                "unknown format (extension {ext:?}); physskin reads .obj, .ply (mesh, point cloud, 3D Gaussian splats), .stl and .xyz"
            ),
        ));
    };
    match &shape {
        Shape::Mesh(m) => m.validate(path)?,
        Shape::Points(p) => p.validate(path)?,
        Shape::Splats(s) => s.validate(path)?,
    }
    Ok(shape)
}

fn looks_like_binary_stl(bytes: &[u8]) -> bool {
    bytes_at::<4>(bytes, 80)
        .is_some_and(|n| bytes.len() as u64 == 84 + 50 * u64::from(u32::from_le_bytes(n)))
}

/// Reads a file that must be a triangle mesh (any format), with degenerate faces dropped;
/// names what it found otherwise.
pub fn read_mesh(path: &Path) -> Result<TriMesh, GeomError> {
    read_mesh_with_report(path).map(|(m, _)| m)
}

/// What reading a mesh had to repair.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MeshReport {
    /// Zero-area or repeated-index faces dropped.
    pub degenerate_faces_dropped: usize,
}

/// [`read_mesh`], also returning what was repaired so the caller can warn.
pub fn read_mesh_with_report(path: &Path) -> Result<(TriMesh, MeshReport), GeomError> {
    match read_shape(path)? {
        Shape::Mesh(mut m) => {
            let dropped = m.remove_degenerate_faces();
            m.validate(path)?;
            Ok((m, MeshReport { degenerate_faces_dropped: dropped }))
        }
        other => Err(GeomError::invalid(
            path,
            format!("holds a {}, but a triangle mesh is needed here", other.kind()),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ProceduralKind, ProceduralShape, Vec3};

    fn tmp(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("physskin-io-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d.join(name)
    }

    /// A synthetic 3DGS scene with the full property layout (degree-3 SH: 45 f_rest).
    pub(crate) fn splat_scene(n: usize) -> PlyData {
        let mut props: Vec<(String, PlyScalar)> =
            ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"]
                .iter()
                .map(|s| (s.to_string(), PlyScalar::F32))
                .collect();
        props.extend((0..45).map(|i| (format!("f_rest_{i}"), PlyScalar::F32)));
        props.extend(
            ["opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]
                .iter()
                .map(|s| (s.to_string(), PlyScalar::F32)),
        );
        let p = props.len();
        let values =
            (0..n * p).map(|i| (((i * 7919) % 1000) as f32 / 250.0 - 2.0) as f64).collect();
        PlyData { vertex_properties: props, vertex_values: values, faces: vec![] }
    }

    #[test]
    fn splats_round_trip_byte_for_byte() {
        let data = splat_scene(50);
        let a = tmp("a.ply");
        write_ply(&a, &data).unwrap();
        let Shape::Splats(s) = read_shape(&a).unwrap() else { panic!("not read as splats") };
        assert_eq!(s.data, data);
        assert_eq!(s.len(), 50);
        let b = tmp("b.ply");
        s.write(&b).unwrap();
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        // Derived quantities are sane: unit rotation, positive scales, SPD covariance.
        let cov = s.covariance(3);
        assert!(cov.symmetric_eigen().eigenvalues.iter().all(|&l| l > 0.0));
        assert!(
            (s.rotation(3).norm() - 1.0).abs() < 1e-12 && s.opacity(3) > 0.0 && s.opacity(3) < 1.0
        );
    }

    #[test]
    fn every_writer_reader_pair_round_trips() {
        let m = ProceduralShape::new(ProceduralKind::Torus, [0.3, 0.1, 0.0]).mesh();
        let o = tmp("t.obj");
        write_obj(&o, &m).unwrap();
        let s = tmp("t.stl");
        write_stl(&s, &m).unwrap();
        let p = tmp("t.ply");
        let ply = PlyData {
            vertex_properties: ["x", "y", "z"]
                .iter()
                .map(|n| (n.to_string(), PlyScalar::F64))
                .collect(),
            vertex_values: m.vertices.iter().flat_map(|v| [v.x, v.y, v.z]).collect(),
            faces: m.faces.iter().map(|f| f.to_vec()).collect(),
        };
        write_ply(&p, &ply).unwrap();
        for path in [&o, &s, &p] {
            let r = read_mesh(path).unwrap();
            assert_eq!(r.faces.len(), m.faces.len(), "{path:?}");
            assert!((r.signed_volume() - m.signed_volume()).abs() < 1e-6, "{path:?}");
        }
        let cloud = PointCloud {
            points: m.vertices.clone(),
            normals: Some(vec![Vec3::new(0.0, 1.0, 0.0); m.vertices.len()]),
        };
        let x = tmp("t.xyz");
        write_xyz(&x, &cloud).unwrap();
        let Shape::Points(c) = read_shape(&x).unwrap() else { panic!() };
        assert_eq!(c, cloud);
        let pc = tmp("c.ply");
        write_ply(&pc, &PlyData { faces: vec![], ..ply }).unwrap();
        assert_eq!(read_shape(&pc).unwrap().kind(), "point cloud");
    }

    #[test]
    fn unknown_and_empty_files_are_named() {
        let u = tmp("thing.fbx");
        std::fs::write(&u, b"Kaydara FBX Binary").unwrap();
        let e = read_shape(&u).unwrap_err().to_string();
        assert!(e.contains("thing.fbx") && e.contains("unknown format"), "{e}");
        let z = tmp("empty.obj");
        std::fs::write(&z, b"\n\n").unwrap();
        assert!(read_shape(&z).unwrap_err().to_string().contains("empty"));
        let missing = read_shape(&tmp("missing.obj")).unwrap_err().to_string();
        assert!(missing.contains("missing.obj"), "{missing}");
    }
}
