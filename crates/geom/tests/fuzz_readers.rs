//! Bounded fuzzing of every reader: ≥ 10,000 mutated files per format (bit flips, byte
//! insertions and deletions, truncations, duplicated and swapped chunks, hostile numbers),
//! each parsed in memory. The property: no panic, and every error names the file.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use physskin_geom::io::{PlyData, PlyScalar, parse_shape, write_ply, write_stl};
use physskin_geom::{ProceduralKind, ProceduralShape, write_obj};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const PER_FORMAT: usize = 10_000;

fn seeds() -> Vec<(&'static str, Vec<u8>)> {
    let dir = std::env::temp_dir().join(format!("physskin-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mesh = ProceduralShape::new(ProceduralKind::Box, [1.0, 0.5, 0.25]).mesh();
    let small = physskin_geom::TriMesh {
        vertices: mesh.vertices[..30].to_vec(),
        faces: mesh.faces.iter().filter(|f| f.iter().all(|&k| k < 30)).copied().collect(),
    };
    let obj = dir.join("s.obj");
    write_obj(&obj, &small).unwrap();
    let stl = dir.join("s.stl");
    write_stl(&stl, &small).unwrap();
    let ply_mesh = PlyData {
        vertex_properties: ["x", "y", "z"]
            .iter()
            .map(|n| (n.to_string(), PlyScalar::F32))
            .collect(),
        vertex_values: small.vertices.iter().flat_map(|v| [v.x, v.y, v.z]).collect(),
        faces: small.faces.iter().map(|f| f.to_vec()).collect(),
    };
    let plyb = dir.join("s.ply");
    write_ply(&plyb, &ply_mesh).unwrap();
    let mut splat = PlyData {
        vertex_properties: [
            "x", "y", "z", "f_dc_0", "opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1",
            "rot_2", "rot_3",
        ]
        .iter()
        .map(|n| (n.to_string(), PlyScalar::F32))
        .collect(),
        vertex_values: vec![],
        faces: vec![],
    };
    splat.vertex_values = (0..12 * 20).map(|i| (i % 7) as f64 * 0.3 - 1.0).collect();
    let gs = dir.join("g.ply");
    write_ply(&gs, &splat).unwrap();
    let ascii_ply = b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 1 2\n4 0 1 2 3\n".to_vec();
    let ascii_stl = b"solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0 1 0\nvertex 0 0 1\nendloop\nendfacet\nendsolid t\n".to_vec();
    let xyz = (0..40)
        .map(|i| format!("{} {} {}\n", i as f64 * 0.1, (i * i) as f64 * 0.01, -(i as f64)))
        .collect::<String>()
        .into_bytes();
    vec![
        ("f.obj", std::fs::read(&obj).unwrap()),
        ("f.stl", std::fs::read(&stl).unwrap()),
        ("a.stl", ascii_stl),
        ("f.ply", std::fs::read(&plyb).unwrap()),
        ("a.ply", ascii_ply),
        ("g.ply", std::fs::read(&gs).unwrap()),
        ("f.xyz", xyz),
    ]
}

fn mutate(base: &[u8], rng: &mut impl Rng) -> Vec<u8> {
    let mut b = base.to_vec();
    for _ in 0..rng.random_range(1..6) {
        if b.is_empty() {
            b.push(rng.random());
            continue;
        }
        let at = rng.random_range(0..b.len());
        match rng.random_range(0..8) {
            0 => b[at] ^= 1 << rng.random_range(0..8),
            1 => b[at] = rng.random(),
            2 => b.truncate(at),
            3 => {
                b.remove(at);
            }
            4 => b.insert(
                at,
                *[b'-', b'9', b' ', b'\n', b'/', b'e', 0xff, 0]
                    .get(rng.random_range(0..8))
                    .unwrap(),
            ),
            5 => {
                let end = (at + rng.random_range(1..64)).min(b.len());
                let chunk = b[at..end].to_vec();
                let to = rng.random_range(0..=b.len());
                b.splice(to..to, chunk);
            }
            6 => {
                let hostile: &[&[u8]] =
                    &[b"nan", b"inf", b"-1", b"4294967295", b"1e308", b"99999999999", b"0"];
                let h = hostile[rng.random_range(0..hostile.len())];
                b.splice(at..at, h.iter().copied());
            }
            _ => {
                // Overwrite 4 bytes with an extreme little-endian integer (counts, indices).
                let v: u32 = *[0u32, 1, u32::MAX, 0x7fff_ffff, 1_000_000_000]
                    .get(rng.random_range(0..5))
                    .unwrap();
                for (k, byte) in v.to_le_bytes().iter().enumerate() {
                    if at + k < b.len() {
                        b[at + k] = *byte;
                    }
                }
            }
        }
    }
    b
}

#[test]
fn no_reader_panics_on_mutated_files() {
    let start = std::time::Instant::now();
    let mut rng = ChaCha8Rng::seed_from_u64(2026);
    for (name, base) in seeds() {
        assert!(parse_shape(&base, Path::new(name)).is_ok(), "the seed file {name} must parse");
        let (mut ok, mut err) = (0, 0);
        for _ in 0..PER_FORMAT {
            let m = mutate(&base, &mut rng);
            let r = catch_unwind(AssertUnwindSafe(|| parse_shape(&m, Path::new(name))));
            match r {
                Err(_) => {
                    let dump = std::env::temp_dir().join(format!("physskin-fuzz-crash-{name}"));
                    std::fs::write(&dump, &m).unwrap();
                    panic!(
                        "reader panicked on a mutated {name}; input saved to {}",
                        dump.display()
                    );
                }
                Ok(Ok(_)) => ok += 1,
                Ok(Err(e)) => {
                    assert!(e.to_string().contains(name), "error does not name the file: {e}");
                    err += 1;
                }
            }
        }
        println!("{name}: {ok} parsed, {err} refused");
    }
    assert!(start.elapsed().as_secs() < 60, "fuzzing took {:?}", start.elapsed());
}
