//! `physskin bench kernels`: each hot kernel of a simulation step timed alone, on the
//! synthetic torus bake of the main table — elastic energy (what a line-search trial
//! costs), gradient, SPD-projected Hessian assembly, the Cholesky solve, the floor's
//! contact terms with every contact point active, and skinning the output vertices.
//! `--json` keeps a run; `--baseline` prints each kernel's ratio to a kept run, so a
//! regression shows as a number above 1.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use physskin_sim::nalgebra::{DMatrix, DVector};
use physskin_sim::{
    Body, ContactLaw, Effect, EffectTerms, Factor, Floor, Material, StepContext, Subspace,
};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use super::stats;

/// What to time.
#[derive(Debug, Clone)]
pub struct KernelOptions {
    /// Learned columns m.
    pub handles: usize,
    /// Cubature points.
    pub cubature: usize,
    /// Output vertices.
    pub vertices: usize,
    /// Timed repetitions per kernel (after 3 warm-up calls).
    pub runs: usize,
    /// Write the rows here.
    pub json: Option<PathBuf>,
    /// Compare with the rows of an earlier `--json`.
    pub baseline: Option<PathBuf>,
}

/// One kernel's timing (the JSON schema).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct KernelRow {
    pub kernel: String,
    pub handles: usize,
    pub cubature: usize,
    pub vertices: usize,
    pub median_ms: f64,
    pub min_ms: f64,
    pub max_ms: f64,
}

fn time(runs: usize, mut f: impl FnMut()) -> (f64, f64, f64) {
    for _ in 0..3 {
        f();
    }
    let mut t = Vec::with_capacity(runs);
    for _ in 0..runs {
        let s = Instant::now();
        f();
        t.push(s.elapsed().as_secs_f64() * 1e3);
    }
    stats(t)
}

/// Times every kernel; prints one table and the ratios to `--baseline`.
pub fn kernels(opts: &KernelOptions) -> Result<Vec<KernelRow>> {
    anyhow::ensure!(opts.runs >= 1, "--runs must be at least 1");
    let baked = super::sim::synthetic_torus_bake(opts.vertices, opts.handles, opts.cubature)?;
    let mat = Material { youngs_modulus: 1e5, poisson_ratio: 0.4, density: 1000.0 };
    let body = Body::new("torus", Subspace::new(&baked, mat.density), mat.stable_neohookean());
    let s = &body.space;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    // A deformed state (some points compressed, so the SPD projection has work).
    let z = DVector::from_fn(s.dim(), |_, _| rng.random_range(-0.05..0.05));
    let (_, _, h) = body.elastic(&z, false, true);
    let mut a = h.context("the Hessian was requested")? * (1.0 / 3600.0);
    s.add_mass(&mut a, 1.0);
    let g = DVector::from_fn(s.dim(), |_, _| rng.random_range(-1.0..1.0));
    // Every contact point 1 cm below a floor.
    let lowest = (0..s.contact_rest.len())
        .map(|c| s.contact_position(c, &z)[1])
        .fold(f64::INFINITY, f64::max);
    let floor = Floor::new(lowest + 0.01, 1, ContactLaw { friction: 0.0, ..Default::default() });
    let zero = DVector::zeros(s.dim());
    let ctx = StepContext { space: s, z_start: &z, zdot_start: &zero, dt: 1.0 / 60.0, time: 0.0 };
    let mut positions = Vec::new();
    let mut rows = Vec::new();
    let mut row = |kernel: &str, (median_ms, min_ms, max_ms): (f64, f64, f64)| {
        rows.push(KernelRow {
            kernel: kernel.to_string(),
            handles: opts.handles,
            cubature: baked.cubature.len(),
            vertices: s.surface_rest.len(),
            median_ms,
            min_ms,
            max_ms,
        })
    };
    let runs = opts.runs;
    row(
        "elastic energy",
        time(runs, || drop(std::hint::black_box(body.elastic(&z, false, false)))),
    );
    row(
        "elastic gradient",
        time(runs, || drop(std::hint::black_box(body.elastic(&z, true, false)))),
    );
    row(
        "elastic Hessian (exact)",
        time(runs, || drop(std::hint::black_box(body.elastic_terms(&z, true, true)))),
    );
    let clamped = body.spd_projection(&z).0;
    row(
        &format!("SPD projection ({clamped} of {} points)", s.rest.len()),
        time(runs, || drop(std::hint::black_box(body.spd_projection(&z)))),
    );
    row(
        "Cholesky factor + solve",
        time(runs, || drop(std::hint::black_box(Factor::new(&a, 0.0).map(|c| c.solve(&g))))),
    );
    row(
        "floor energy (all contacts)",
        time(runs, || {
            // A fresh clone each call: the floor remembers the positions of the last z it
            // mapped, and a step's new iterate never hits that memo.
            std::hint::black_box(floor.clone().evaluate(&ctx, &z, &mut EffectTerms::none()));
        }),
    );
    row(
        "floor gradient + Hessian (all contacts)",
        time(runs, || {
            let (mut fg, mut fh) = (DVector::zeros(s.dim()), DMatrix::zeros(s.dim(), s.dim()));
            let mut terms = EffectTerms::new(Some(&mut fg), Some(&mut fh));
            std::hint::black_box(floor.clone().evaluate(&ctx, &z, &mut terms));
            terms.flush();
        }),
    );
    row("skinning", time(runs, || s.surface_positions(&z, &mut positions)));
    println!(
        "kernels: m = {}, {} cubature points, {} vertices (dofs {}), median of {runs}",
        opts.handles,
        baked.cubature.len(),
        s.surface_rest.len(),
        s.dim()
    );
    print_table(&rows, opts.baseline.as_deref())?;
    if let Some(p) = &opts.json {
        super::write_json(p, &rows)?;
    }
    Ok(rows)
}

/// The rows as a Markdown table, with each row's ratio to the same kernel and sizes in an
/// earlier `--json` file.
fn print_table(rows: &[KernelRow], baseline: Option<&std::path::Path>) -> Result<()> {
    let baseline: Option<Vec<KernelRow>> = match baseline {
        Some(p) => Some(
            serde_json::from_str(
                &std::fs::read_to_string(p).with_context(|| format!("{}", p.display()))?,
            )
            .with_context(|| format!("{}: not a `bench kernels --json` file", p.display()))?,
        ),
        None => None,
    };
    let ratio_head = if baseline.is_some() { " | ÷ baseline |" } else { " |" };
    println!("| kernel | median ms (min–max){ratio_head}");
    println!("|---|---|{}", if baseline.is_some() { "---|" } else { "" });
    for r in rows {
        let ratio = baseline.as_ref().and_then(|b| {
            b.iter()
                .find(|o| {
                    o.kernel == r.kernel
                        && o.handles == r.handles
                        && o.cubature == r.cubature
                        && o.vertices == r.vertices
                })
                .map(|o| r.median_ms / o.median_ms)
        });
        let ratio = match (&baseline, ratio) {
            (None, _) => String::new(),
            (Some(_), Some(x)) => format!(" {x:.2} |"),
            (Some(_), None) => " – |".to_string(),
        };
        println!("| {} | {:.3} ({:.3}–{:.3}) |{ratio}", r.kernel, r.median_ms, r.min_ms, r.max_ms);
    }
    Ok(())
}
