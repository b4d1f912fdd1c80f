//! `physskin bench bake`: the one network pass that turns an unseen mesh into a simulable
//! object (W and ∇W at the cubature points, W at every vertex), on a torus tessellated to
//! the requested vertex count: median total and inference time.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use physskin_runtime::{BakeSettings, BakeShape, LoadedModel, bake};

use crate::backend::{self, Backend};

use super::stats;

/// What to bake.
#[derive(Debug, Clone)]
pub struct BakeBenchOptions {
    /// An exported model (`physskin export`).
    pub model: PathBuf,
    /// Vertex counts.
    pub vertices: Vec<usize>,
    /// Cubature points.
    pub cubature: usize,
    /// Spectral columns of the basis.
    pub spectral: usize,
    /// Inference backend.
    pub backend: Backend,
    /// Timed bakes (after one warm-up).
    pub runs: usize,
}

/// Bakes each size `runs` times; prints one table.
pub fn bake_bench(opts: &BakeBenchOptions) -> Result<()> {
    anyhow::ensure!(opts.runs >= 1, "--runs must be at least 1");
    let device = backend::device(opts.backend)?;
    let model = LoadedModel::load(&opts.model, &device).with_context(|| {
        format!(
            "{}: an exported model is needed (run the demo, or physskin export)",
            opts.model.display()
        )
    })?;
    let most = physskin_runtime::MAX_SPECTRAL_COLUMNS;
    anyhow::ensure!(opts.spectral <= most, "--spectral {} must lie in 0..={most}", opts.spectral);
    let settings = BakeSettings {
        cubature_points: opts.cubature,
        spectral_columns: opts.spectral,
        ..BakeSettings::default()
    };
    println!(
        "bake: {} ({} handles), {} cubature points, {:?}; median of {}",
        opts.model.display(),
        model.header.model.decoder.handles,
        opts.cubature,
        opts.backend,
        opts.runs
    );
    println!(
        "| vertices | query points | total ms (min–max) | of which network ms | basis ms ({} spectral columns) |",
        settings.spectral_columns
    );
    println!("|---|---|---|---|---|");
    for &n in &opts.vertices {
        let mesh = super::sim::torus(n);
        let (mut total, mut net, mut basis, mut queries) = (Vec::new(), Vec::new(), Vec::new(), 0);
        for run in 0..=opts.runs {
            let b =
                bake(&model, BakeShape::Mesh(&mesh), "torus", Path::new("bench torus"), &settings)?;
            // The bake's columns into the object's basis (polynomials, spectral columns).
            let t = std::time::Instant::now();
            physskin_runtime::basis(&b.object, &settings, &[]).map_err(anyhow::Error::msg)?;
            let basis_ms = t.elapsed().as_secs_f64() * 1e3;
            if run > 0 {
                basis.push(basis_ms);
                total.push(b.total_ms);
                net.push(b.inference_ms);
                queries = b.query_points;
            }
        }
        let (m, lo, hi) = stats(total);
        println!(
            "| {} | {queries} | {m:.0} ({lo:.0}–{hi:.0}) | {:.0} | {:.0} |",
            mesh.vertices.len(),
            stats(net).0,
            stats(basis).0
        );
    }
    Ok(())
}
