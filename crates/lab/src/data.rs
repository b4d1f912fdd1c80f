//! The data commands' work: shapes named on the command line, splat files covering a mesh,
//! and a corpus prepared with the flags' sampling settings.

use std::path::Path;

use anyhow::{Context, Result, ensure};
use physskin_geom::{GaussianSplats, PrepareConfig, PreparedEntry, SamplingConfig, TriMesh};

/// A procedural family by name (`box`, `sphere`, `torus`, …) at `dims` metres.
pub fn procedural_mesh(kind: &str, dims: &[f64]) -> Result<TriMesh> {
    let all = physskin_geom::ProceduralKind::ALL;
    let k = all.iter().find(|k| k.name() == kind).with_context(|| {
        let names: Vec<&str> = all.iter().map(|k| k.name()).collect();
        format!("--procedural {kind:?} is not one of {names:?}")
    })?;
    ensure!(
        dims.len() == 3 && dims.iter().all(|d| d.is_finite() && *d >= 0.0),
        "--dims {dims:?}: three sizes in metres"
    );
    Ok(physskin_geom::ProceduralShape::new(*k, [dims[0], dims[1], dims[2]]).mesh())
}

/// Splat radius as a fraction of the mean spacing √(area / count): flat discs this wide
/// overlap their neighbours enough to close the surface without smearing it.
const SPLAT_RADIUS_OF_SPACING: f64 = 0.6;

/// `count` flat Gaussians on `mesh`'s surface (seeded), and their radius in metres.
pub fn splats_covering(mesh: &TriMesh, count: usize, seed: u64) -> Result<(GaussianSplats, f64)> {
    ensure!(count >= 4, "--count {count}: at least 4 Gaussians");
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed);
    let s = physskin_geom::sample_surface(mesh, count, &mut rng);
    let area: f64 = mesh
        .faces
        .iter()
        .map(|f| {
            let [a, b, c] = f.map(|i| mesh.vertices[i as usize]);
            0.5 * (b - a).cross(&(c - a)).norm()
        })
        .sum();
    let radius = (area / count as f64).sqrt() * SPLAT_RADIUS_OF_SPACING;
    Ok((GaussianSplats::from_surface(&s.points, &s.normals, radius), radius))
}

/// The sampling settings `physskin data prepare` exposes as flags.
#[derive(Debug, Clone, Copy)]
pub struct PrepareFlags {
    /// Area-weighted surface samples per shape.
    pub surface_points: usize,
    /// Interior grid cells along the longest side.
    pub interior_resolution: usize,
    /// Labelled occupancy queries per shape.
    pub occupancy_points: usize,
}

/// What a corpus preparation did, for the summary line.
#[derive(Debug, Clone)]
pub struct PrepareReport {
    /// Every shape's outcome, as in index.tsv.
    pub entries: Vec<PreparedEntry>,
    /// Wall time, s.
    pub seconds: f64,
}

impl PrepareReport {
    /// Shapes whose status is `status` ("prepared", "up to date").
    pub fn count(&self, status: &str) -> usize {
        self.entries.iter().filter(|e| e.status == status).count()
    }

    /// The shapes that failed (their status is the error).
    pub fn failed(&self) -> Vec<&PreparedEntry> {
        self.entries.iter().filter(|e| e.output.is_none()).collect()
    }

    /// Median sampling time of the shapes prepared this time, ms (0 with none).
    pub fn median_ms(&self) -> f64 {
        let mut times: Vec<f64> =
            self.entries.iter().filter(|e| e.status == "prepared").map(|e| e.ms).collect();
        times.sort_by(f64::total_cmp);
        times.get(times.len() / 2).copied().unwrap_or(0.0)
    }

    /// Degenerate (zero-area) faces dropped while reading, over all shapes.
    pub fn dropped_faces(&self) -> usize {
        self.entries.iter().map(|e| e.degenerate_faces).sum()
    }
}

/// Prepares every shape of `manifest` into `out` with `flags`; `progress(done, total, name)`
/// as shapes finish.
pub fn prepare(
    manifest: &Path,
    out: &Path,
    flags: PrepareFlags,
    progress: &(dyn Fn(usize, usize, &str) + Sync),
) -> Result<PrepareReport> {
    ensure!(
        flags.surface_points > 0 && flags.interior_resolution >= 4,
        "--surface-points must be ≥ 1 and --interior-resolution ≥ 4"
    );
    let config = PrepareConfig {
        sampling: SamplingConfig {
            surface_points: flags.surface_points,
            interior_resolution: flags.interior_resolution,
            ..Default::default()
        },
        occupancy_points: flags.occupancy_points,
        ..Default::default()
    };
    let start = std::time::Instant::now();
    let entries = physskin_geom::prepare_corpus(manifest, out, &config, progress)?;
    Ok(PrepareReport { entries, seconds: start.elapsed().as_secs_f64() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splats_cover_a_box_with_the_stated_radius() {
        let mesh = procedural_mesh("box", &[0.2, 0.2, 0.2]).unwrap();
        let (splats, radius) = splats_covering(&mesh, 600, 3).unwrap();
        // area 0.24 m², spacing 0.02 m.
        assert!((radius - 0.6 * (0.24f64 / 600.0).sqrt()).abs() < 1e-9, "{radius}");
        assert_eq!(splats.len(), 600);
    }

    #[test]
    fn bad_shape_flags_are_refused_by_name() {
        let e = procedural_mesh("cube", &[0.1, 0.1, 0.1]).unwrap_err().to_string();
        assert!(e.contains("--procedural \"cube\""), "{e}");
        let e = procedural_mesh("box", &[0.1, f64::NAN, 0.1]).unwrap_err().to_string();
        assert!(e.contains("--dims"), "{e}");
        let mesh = procedural_mesh("box", &[0.1, 0.1, 0.1]).unwrap();
        let e = splats_covering(&mesh, 3, 0).unwrap_err().to_string();
        assert!(e.contains("--count 3"), "{e}");
    }
}
