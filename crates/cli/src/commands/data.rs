//! `physskin data …`: datasets, the hard-case corpus and splat files.

use std::path::PathBuf;

use anyhow::Result;
use clap::Subcommand;
use physskin_lab::Expectation;
use physskin_lab::data::PrepareFlags;

/// The `physskin data` subcommands.
#[derive(Debug, Subcommand)]
pub enum DataKind {
    /// Random shapes of 13 families as OBJ files plus manifest.tsv (with train/val/test splits).
    Procedural {
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// Number of shapes.
        #[arg(long, default_value_t = 20)]
        count: usize,
        /// Random seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Sample every shape of a manifest once into a versioned cache (skips up-to-date files).
    Prepare {
        /// A manifest.tsv with `file` (relative to it) and `split` columns.
        #[arg(long)]
        manifest: PathBuf,
        /// Output directory for `<shape>.samples` and index.tsv.
        #[arg(long)]
        out: PathBuf,
        /// Area-weighted surface samples per shape.
        #[arg(long, default_value_t = 4096)]
        surface_points: usize,
        /// Interior grid cells along the longest side.
        #[arg(long, default_value_t = 32)]
        interior_resolution: usize,
        /// Labelled occupancy queries per shape (for encoder pre-training).
        #[arg(long, default_value_t = 4096)]
        occupancy_points: usize,
    },
    /// Describe a shape file: counts, components, watertightness, bounds, volume, inside test.
    Inspect {
        /// Any supported file (.obj, .ply, .stl, .xyz).
        file: PathBuf,
    },
    /// Writes the hard-case corpus (scenes, meshes, splats, manifest.tsv) that the stability
    /// suite runs; simulate any of them with `physskin simulate DIR/<case>.toml`.
    Hardcases {
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
    },
    /// Writes a 3D Gaussian Splatting PLY of flat Gaussians on a mesh's surface (a splat
    /// object to simulate without a capture rig).
    Splats {
        /// Mesh to cover (any supported format).
        #[arg(long, conflicts_with = "procedural")]
        mesh: Option<PathBuf>,
        /// Or a procedural family: box, sphere, capsule, torus, plate, blob, …
        #[arg(long)]
        procedural: Option<String>,
        /// Sizes of the procedural shape, m (as in a scene's `procedural.dims`).
        #[arg(long, value_delimiter = ',', default_value = "0.3,0.3,0.3")]
        dims: Vec<f64>,
        /// Number of Gaussians.
        #[arg(long, default_value_t = 3000)]
        count: usize,
        /// Output .ply.
        #[arg(long)]
        out: PathBuf,
        /// Random seed for the surface samples.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
}

/// Runs one data subcommand.
pub fn run(kind: DataKind) -> Result<()> {
    match kind {
        DataKind::Procedural { out, count, seed } => {
            let paths = physskin_geom::write_procedural_corpus(&out, count, seed)?;
            println!("wrote {} shapes and manifest.tsv to {}", paths.len(), out.display());
        }
        DataKind::Prepare {
            manifest,
            out,
            surface_points,
            interior_resolution,
            occupancy_points,
        } => {
            let flags = PrepareFlags { surface_points, interior_resolution, occupancy_points };
            prepare(&manifest, &out, flags)?
        }
        DataKind::Inspect { file } => print!("{}", physskin_geom::inspect(&file)?),
        DataKind::Hardcases { out } => hardcases(&out)?,
        DataKind::Splats { mesh, procedural, dims, count, out, seed } => {
            let mesh = match (mesh, procedural) {
                (Some(m), _) => physskin_geom::read_mesh(&m)?,
                (None, Some(kind)) => physskin_lab::data::procedural_mesh(&kind, &dims)?,
                (None, None) => anyhow::bail!("give --mesh FILE or --procedural KIND"),
            };
            let (splats, radius) = physskin_lab::data::splats_covering(&mesh, count, seed)?;
            splats.write(&out)?;
            println!("wrote {count} Gaussians (radius {radius:.4}) to {}", out.display());
        }
    }
    Ok(())
}

/// Prepares a corpus behind a progress bar and prints the summary.
fn prepare(manifest: &std::path::Path, out: &std::path::Path, flags: PrepareFlags) -> Result<()> {
    let bar =
        crate::progress::bar("{bar:40} {pos}/{len} shapes · {elapsed} elapsed · eta {eta} · {msg}");
    let report = physskin_lab::data::prepare(manifest, out, flags, &|done, total, name| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
        bar.set_message(name.to_string());
    })?;
    bar.finish_and_clear();
    let failed = report.failed();
    println!(
        "{} prepared, {} up to date, {} failed in {:.1} s (median {:.0} ms per prepared shape); index: {}",
        report.count("prepared"),
        report.count("up to date"),
        failed.len(),
        report.seconds,
        report.median_ms(),
        out.join("index.tsv").display()
    );
    for e in &failed {
        eprintln!("failed: {}", e.status);
    }
    let dropped = report.dropped_faces();
    if dropped > 0 {
        eprintln!(
            "warning: {dropped} degenerate (zero-area) faces were dropped; see the last column of index.tsv"
        );
    }
    Ok(())
}

/// Writes the hard-case corpus and lists it.
fn hardcases(out: &std::path::Path) -> Result<()> {
    let cases = physskin_lab::write_hard_cases(out)?;
    for c in &cases {
        let expect = match c.expectation {
            Expectation::Stable => "stable",
            Expectation::Refused(_) => "refused",
        };
        println!("{:<18} {:<10} {}", c.name, expect, c.description);
    }
    println!(
        "wrote {} cases and manifest.tsv to {} (scenes use {}; pass --model to simulate another)",
        cases.len(),
        out.display(),
        std::path::absolute(physskin_lab::MODEL_PLACEHOLDER)?.display()
    );
    Ok(())
}
