//! The prepared-sample cache: per shape, everything training and pre-training sample from
//! (surface + normals, sharp edges, interior + volumes, labelled occupancy queries) in a
//! versioned binary file, so a corpus is sampled once. A file is up to date when its
//! version, source-content hash and sampling-config hash all match; stale or damaged
//! files are rebuilt.
//!
//! Layout (little-endian): `b"PHYSSAMP"`, u32 version, u64 source hash, u64 config hash,
//! 4 × f64 normalisation (centre, scale), then five sections, each a u32 count followed by
//! f32 records — surface (x y z nx ny nz), sharp (x y z nx ny nz), interior (x y z v),
//! occupancy (x y z label) — and a trailing CRC-32 of everything before it.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::{
    GeomError, Normalization, SamplingConfig, ShapeSamples, SurfaceSamples, Vec3,
    read_mesh_with_report, winding_numbers,
};

/// Version of the prepared-sample format.
pub const PREPARED_VERSION: u32 = 1;
const MAGIC: &[u8; 8] = b"PHYSSAMP";

/// What to prepare per shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrepareConfig {
    /// Surface, sharp-edge and interior sampling.
    pub sampling: SamplingConfig,
    /// Occupancy queries for encoder pre-training: half near the surface (Gaussian offset,
    /// σ = `near_surface_std`; even indices), half uniform in [-1.05, 1.05]³ (odd
    /// indices), labelled by the inside test.
    pub occupancy_points: usize,
    /// σ of the near-surface offsets, normalised units.
    pub near_surface_std: f64,
}

impl Default for PrepareConfig {
    fn default() -> Self {
        PrepareConfig {
            sampling: SamplingConfig::default(),
            occupancy_points: 4096,
            near_surface_std: 0.02,
        }
    }
}

impl PrepareConfig {
    fn hash(&self) -> u64 {
        let s = &self.sampling;
        let text = format!(
            "{} {} {} {} {} {}",
            s.surface_points,
            s.interior_resolution,
            s.sharp_edge_points,
            s.sharp_angle_deg,
            self.occupancy_points,
            self.near_surface_std
        );
        fnv1a(text.as_bytes())
    }
}

/// One shape's prepared samples (normalised frame).
#[derive(Debug, Clone)]
pub struct PreparedShape {
    /// Surface, sharp and interior samples.
    pub samples: ShapeSamples,
    /// Occupancy query points.
    pub occupancy_points: Vec<Vec3>,
    /// Inside (true) / outside labels of the queries.
    pub occupancy_labels: Vec<bool>,
}

impl PreparedShape {
    /// Whether occupancy query `i` was drawn uniformly in the box (the volume IoU's
    /// points) rather than near the surface.
    pub fn is_uniform_query(i: usize) -> bool {
        i % 2 == 1
    }
}

/// 64-bit FNV-1a, the content hash of source files (stable across platforms and runs).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes
        .iter()
        .fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3))
}

/// Samples a mesh file for the cache; `seed` fixes every random draw.
pub fn prepare_shape(
    path: &Path,
    config: &PrepareConfig,
    seed: u64,
) -> Result<(PreparedShape, usize), GeomError> {
    let (mesh, report) = read_mesh_with_report(path)?;
    let samples = ShapeSamples::from_mesh(&mesh, &config.sampling, seed, path)?;
    let unit = mesh.map_vertices(|v| samples.normalization.to_unit(v));
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0cc0_0a11);
    let normal = rand_distr_normal(config.near_surface_std);
    let mut queries = Vec::with_capacity(config.occupancy_points);
    for i in 0..config.occupancy_points {
        if i % 2 == 0 {
            let p = samples.surface.points[rng.random_range(0..samples.surface.points.len())];
            queries.push(p + Vec3::from_fn(|_, _| normal(&mut rng)));
        } else {
            queries.push(Vec3::from_fn(|_, _| rng.random_range(-1.05..1.05)));
        }
    }
    let labels = winding_numbers(&unit, &queries).into_iter().map(|w| w.abs() > 0.5).collect();
    Ok((
        PreparedShape { samples, occupancy_points: queries, occupancy_labels: labels },
        report.degenerate_faces_dropped,
    ))
}

/// A Box–Muller normal sampler with standard deviation `std`.
fn rand_distr_normal(std: f64) -> impl Fn(&mut ChaCha8Rng) -> f64 {
    move |rng| {
        let (u, v): (f64, f64) = (rng.random::<f64>().max(1e-300), rng.random());
        std * (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

/// Serialises a prepared shape with the hashes that make it up to date.
pub fn encode_prepared(shape: &PreparedShape, source_hash: u64, config_hash: u64) -> Vec<u8> {
    let s = &shape.samples;
    let mut out = Vec::new();
    out.extend(MAGIC);
    out.extend(PREPARED_VERSION.to_le_bytes());
    out.extend(source_hash.to_le_bytes());
    out.extend(config_hash.to_le_bytes());
    let n = &s.normalization;
    for v in [n.center[0], n.center[1], n.center[2], n.scale] {
        out.extend(v.to_le_bytes());
    }
    let put = |out: &mut Vec<u8>, rows: usize, vals: &mut dyn Iterator<Item = f64>| {
        out.extend((rows as u32).to_le_bytes());
        for v in vals {
            out.extend((v as f32).to_le_bytes());
        }
    };
    for surf in [&s.surface, &s.sharp] {
        put(
            &mut out,
            surf.points.len(),
            &mut surf
                .points
                .iter()
                .zip(&surf.normals)
                .flat_map(|(p, n)| [p.x, p.y, p.z, n.x, n.y, n.z]),
        );
    }
    put(
        &mut out,
        s.interior.points.len(),
        &mut s
            .interior
            .points
            .iter()
            .zip(&s.interior.volumes)
            .flat_map(|(p, v)| [p.x, p.y, p.z, *v]),
    );
    put(
        &mut out,
        shape.occupancy_points.len(),
        &mut shape
            .occupancy_points
            .iter()
            .zip(&shape.occupancy_labels)
            .flat_map(|(p, l)| [p.x, p.y, p.z, f64::from(u8::from(*l))]),
    );
    let crc = crc32fast::hash(&out);
    out.extend(crc.to_le_bytes());
    out
}

/// Parses a prepared file; returns the shape and its (source, config) hashes.
pub fn decode_prepared(bytes: &[u8], path: &Path) -> Result<(PreparedShape, u64, u64), GeomError> {
    let bad = |m: String| GeomError::invalid(path, m);
    if bytes.len() < 8 + 4 + 16 + 32 + 4 || &bytes[..8] != MAGIC {
        return Err(bad("not a physskin prepared-sample file".into()));
    }
    let body = bytes.len() - 4;
    let at =
        |i: usize| crate::io::bytes_at::<8>(bytes, i).ok_or_else(|| bad("truncated header".into()));
    let stored = u32::from_le_bytes(
        crate::io::bytes_at::<4>(bytes, body).ok_or_else(|| bad("truncated".into()))?,
    );
    if crc32fast::hash(&bytes[..body]) != stored {
        return Err(bad(
            "checksum mismatch: the file is damaged; delete it and prepare again".into()
        ));
    }
    let version = u32::from_le_bytes(
        crate::io::bytes_at::<4>(bytes, 8).ok_or_else(|| bad("truncated".into()))?,
    );
    if version != PREPARED_VERSION {
        return Err(bad(format!(
            "prepared-sample version {version}, this build reads {PREPARED_VERSION}; prepare again"
        )));
    }
    let u64_at = |i: usize| at(i).map(u64::from_le_bytes);
    let f64_at = |i: usize| at(i).map(f64::from_le_bytes);
    let (source_hash, config_hash) = (u64_at(12)?, u64_at(20)?);
    let normalization =
        Normalization { center: [f64_at(28)?, f64_at(36)?, f64_at(44)?], scale: f64_at(52)? };
    let mut at = 60;
    let mut section = |width: usize| -> Result<Vec<f32>, GeomError> {
        if at + 4 > body {
            return Err(bad("truncated section header".into()));
        }
        let rows = crate::io::bytes_at::<4>(bytes, at)
            .map(u32::from_le_bytes)
            .ok_or_else(|| bad("truncated section header".into()))? as usize;
        at += 4;
        let len = rows
            .checked_mul(width * 4)
            .filter(|&l| at + l <= body)
            .ok_or_else(|| bad("section larger than the file".into()))?;
        let v = bytes[at..at + len]
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        at += len;
        Ok(v)
    };
    let surf = |v: Vec<f32>| SurfaceSamples {
        points: v
            .chunks_exact(6)
            .map(|r| Vec3::new(r[0] as f64, r[1] as f64, r[2] as f64))
            .collect(),
        normals: v
            .chunks_exact(6)
            .map(|r| Vec3::new(r[3] as f64, r[4] as f64, r[5] as f64))
            .collect(),
    };
    let surface = surf(section(6)?);
    let sharp = surf(section(6)?);
    let interior_raw = section(4)?;
    let occ = section(4)?;
    let interior = crate::InteriorSamples {
        points: interior_raw
            .chunks_exact(4)
            .map(|r| Vec3::new(r[0] as f64, r[1] as f64, r[2] as f64))
            .collect(),
        volumes: interior_raw.chunks_exact(4).map(|r| r[3] as f64).collect(),
    };
    let shape = PreparedShape {
        samples: ShapeSamples { normalization, surface, sharp, interior },
        occupancy_points: occ
            .chunks_exact(4)
            .map(|r| Vec3::new(r[0] as f64, r[1] as f64, r[2] as f64))
            .collect(),
        occupancy_labels: occ.chunks_exact(4).map(|r| r[3] > 0.5).collect(),
    };
    Ok((shape, source_hash, config_hash))
}

/// One corpus entry's outcome.
#[derive(Debug, Clone)]
pub struct PreparedEntry {
    /// Source mesh.
    pub source: PathBuf,
    /// Split from the manifest (train / val / test).
    pub split: String,
    /// The cache file, when preparation succeeded.
    pub output: Option<PathBuf>,
    /// "prepared", "up to date" or the error.
    pub status: String,
    /// Sampling time, ms (0 when skipped).
    pub ms: f64,
    /// Degenerate faces dropped while reading.
    pub degenerate_faces: usize,
}

/// Prepares every shape listed in a manifest (`file` and `split` columns, tab-separated,
/// paths relative to the manifest) into `out`, in parallel, skipping up-to-date files, and
/// writes `out/index.tsv`. A shape that fails is recorded with its error and the rest go
/// on. `progress(done, total, name)` is called as shapes finish.
pub fn prepare_corpus(
    manifest: &Path,
    out: &Path,
    config: &PrepareConfig,
    progress: &(dyn Fn(usize, usize, &str) + Sync),
) -> Result<Vec<PreparedEntry>, GeomError> {
    let io = |p: &Path| {
        let p = p.to_path_buf();
        move |source| GeomError::Io { path: p, error: source }
    };
    let text = std::fs::read_to_string(manifest).map_err(io(manifest))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split('\t').collect();
    let col = |name: &str| header.iter().position(|h| *h == name);
    let file_col = col("file").ok_or_else(|| GeomError::Parse {
        path: manifest.to_path_buf(),
        line: 1,
        message: "the manifest header has no `file` column".into(),
    })?;
    let split_col = col("split");
    let base = manifest.parent().unwrap_or(Path::new("."));
    let rows: Vec<(PathBuf, String)> = lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split('\t').collect();
            let file = base.join(f.get(file_col).copied().unwrap_or(""));
            let split = split_col.and_then(|c| f.get(c)).copied().unwrap_or("train").to_string();
            (file, split)
        })
        .collect();
    std::fs::create_dir_all(out).map_err(io(out))?;
    let config_hash = config.hash();
    let done = AtomicUsize::new(0);
    let total = rows.len();
    let entries: Vec<PreparedEntry> = rows
        .par_iter()
        .enumerate()
        .map(|(i, (source, split))| {
            let stem = source
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| format!("shape{i}"));
            let target = out.join(format!("{stem}.samples"));
            let start = std::time::Instant::now();
            let result = (|| -> Result<(String, usize), GeomError> {
                let bytes = std::fs::read(source).map_err(io(source))?;
                let source_hash = fnv1a(&bytes);
                if let Ok(existing) = std::fs::read(&target)
                    && let Ok((_, s, c)) = decode_prepared(&existing, &target)
                    && s == source_hash
                    && c == config_hash
                {
                    return Ok(("up to date".into(), 0));
                }
                let (shape, dropped) = prepare_shape(source, config, source_hash)?;
                let tmp = target.with_extension("samples.tmp");
                std::fs::write(&tmp, encode_prepared(&shape, source_hash, config_hash))
                    .map_err(io(&tmp))?;
                std::fs::rename(&tmp, &target).map_err(io(&target))?;
                Ok(("prepared".into(), dropped))
            })();
            let n = done.fetch_add(1, Ordering::SeqCst) + 1;
            progress(n, total, &stem);
            let ms = start.elapsed().as_secs_f64() * 1e3;
            match result {
                Ok((status, dropped)) => PreparedEntry {
                    source: source.clone(),
                    split: split.clone(),
                    output: Some(target),
                    ms: if status == "prepared" { ms } else { 0.0 },
                    status,
                    degenerate_faces: dropped,
                },
                Err(e) => PreparedEntry {
                    source: source.clone(),
                    split: split.clone(),
                    output: None,
                    status: e.to_string().replace('\t', " "),
                    ms,
                    degenerate_faces: 0,
                },
            }
        })
        .collect();
    let mut index = String::from("source\tsplit\tsamples\tstatus\tms\tdegenerate_faces_dropped\n");
    for e in &entries {
        index.push_str(&format!(
            "{}\t{}\t{}\t{}\t{:.0}\t{}\n",
            e.source.display(),
            e.split,
            e.output.as_ref().map(|p| p.display().to_string()).unwrap_or_default(),
            e.status,
            e.ms,
            e.degenerate_faces
        ));
    }
    let ipath = out.join("index.tsv");
    std::fs::write(&ipath, index).map_err(io(&ipath))?;
    Ok(entries)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prepare_skip_and_refuse_damage() {
        let dir = std::env::temp_dir().join(format!("physskin-prep-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        crate::write_procedural_corpus(&dir.join("corpus"), 3, 4).unwrap();
        // A broken entry must not stop the others.
        std::fs::write(dir.join("corpus/broken.obj"), "v 0 0 0\nf 1 2 3\n").unwrap();
        let mut manifest = std::fs::read_to_string(dir.join("corpus/manifest.tsv")).unwrap();
        manifest.push_str("broken.obj\tbroken\ttrain\t\t\t0\n");
        std::fs::write(dir.join("corpus/manifest.tsv"), manifest).unwrap();
        let cfg = PrepareConfig { occupancy_points: 500, ..Default::default() };
        let out = dir.join("prepared");
        let first =
            prepare_corpus(&dir.join("corpus/manifest.tsv"), &out, &cfg, &|_, _, _| {}).unwrap();
        assert_eq!(first.iter().filter(|e| e.status == "prepared").count(), 3, "{first:?}");
        let broken = first.iter().find(|e| e.source.ends_with("broken.obj")).unwrap();
        assert!(broken.output.is_none() && broken.status.contains("broken.obj"), "{broken:?}");
        let second =
            prepare_corpus(&dir.join("corpus/manifest.tsv"), &out, &cfg, &|_, _, _| {}).unwrap();
        assert_eq!(second.iter().filter(|e| e.status == "up to date").count(), 3);
        // Round trip and labels: a good share of the queries are inside.
        let file = first[0].output.clone().unwrap();
        let bytes = std::fs::read(&file).unwrap();
        let (shape, _, _) = decode_prepared(&bytes, &file).unwrap();
        assert_eq!(shape.occupancy_points.len(), 500);
        let inside = shape.occupancy_labels.iter().filter(|&&l| l).count();
        assert!(inside > 50 && inside < 450, "{inside} of 500 inside");
        // Damage is detected, then repaired by the next run.
        let mut damaged = bytes.clone();
        damaged[100] ^= 1;
        std::fs::write(&file, &damaged).unwrap();
        assert!(decode_prepared(&damaged, &file).unwrap_err().to_string().contains("checksum"));
        let third =
            prepare_corpus(&dir.join("corpus/manifest.tsv"), &out, &cfg, &|_, _, _| {}).unwrap();
        assert_eq!(third.iter().filter(|e| e.status == "prepared").count(), 1);
        for n in 0..bytes.len().min(200) {
            assert!(decode_prepared(&bytes[..n], &file).is_err());
        }
    }
}
