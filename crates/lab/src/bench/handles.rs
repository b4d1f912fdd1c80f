//! `physskin bench sim --scene handles`: the step cost at each handle count m with real
//! bakes, one nested export at each of its prefixes k (a scene's `handles = k`) beside the
//! exports trained for that m alone. The torus, cubature, effects (gravity + floor) and
//! throw are those of the main table, so a row differs from its neighbour only by the
//! basis. A nested prefix costs what an m = k model costs when its K (columns) matches;
//! the physics differs between models, so the Newton iterations a step takes differ too,
//! and "ms / Newton it" compares the cost of the same work.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use physskin_runtime::{BakeSettings, BakeShape, LoadedModel, bake};
use physskin_sim::{NewtonMode, Simulation, SolverParams, with_polynomial_columns};
use serde::Serialize;

use super::sim::{StepTimings, body, effects_for, time_steps, torus};
use crate::backend::{self, Backend};

/// What to run.
#[derive(Debug, Clone)]
pub struct HandleBenchOptions {
    /// A nested export (trained with `train.nested_handles`): every prefix and its m_max.
    pub nested: PathBuf,
    /// Exports trained for one m each, timed beside the nested prefixes.
    pub separate: Vec<PathBuf>,
    /// Torus vertices.
    pub vertices: usize,
    /// Cubature points.
    pub cubature: usize,
    /// Polynomial degrees of the hybrid basis to time (0 = learned columns alone).
    pub degrees: Vec<usize>,
    /// Timed steps per row (after 3 warm-up steps).
    pub steps: usize,
    /// Inference backend of the bakes.
    pub backend: Backend,
    /// Also write the rows as JSON here.
    pub json: Option<PathBuf>,
}

/// One measured row (the JSON schema).
#[derive(Debug, Clone, Serialize)]
struct Row {
    /// Learned columns the bake kept.
    handles: usize,
    /// "nested" (a prefix of the nested export) or "separate" (trained for this m).
    kind: &'static str,
    model: String,
    degree: usize,
    /// Columns K of the basis (m + polynomials + rigid).
    columns: usize,
    mode: &'static str,
    #[serde(flatten)]
    timings: StepTimings,
}

fn load(path: &Path, device: &burn::prelude::Device) -> Result<LoadedModel> {
    LoadedModel::load(path, device).with_context(|| {
        format!("{}: an exported model is needed (physskin export)", path.display())
    })
}

/// Bakes `mesh` with `model` keeping `handles` columns, then times both Newton modes at
/// each degree.
fn time_model(
    model: &LoadedModel,
    handles: usize,
    (kind, name): (&'static str, &str),
    mesh: &physskin_geom::TriMesh,
    opts: &HandleBenchOptions,
) -> Result<Vec<Row>> {
    let settings = BakeSettings {
        cubature_points: opts.cubature,
        handles: Some(handles),
        ..BakeSettings::default()
    };
    let baked = bake(model, BakeShape::Mesh(mesh), "torus", Path::new("bench torus"), &settings)
        .with_context(|| format!("baking the bench torus with {name}"))?
        .object;
    let mut rows = Vec::new();
    for &degree in &opts.degrees {
        let hybrid = with_polynomial_columns(&baked, degree);
        for fast in [false, true] {
            let mut b = body(&hybrid, 0.14, 1);
            b.effects = effects_for("gravity+floor", &b);
            let mode = if fast { NewtonMode::Fast { refresh_every: 0 } } else { NewtonMode::Full };
            let mut sim =
                Simulation::new(vec![b], SolverParams { mode, ..SolverParams::default() });
            let timings = time_steps(&mut sim, 3, opts.steps, &mut Vec::new(), |_| {});
            rows.push(Row {
                handles,
                kind,
                model: name.to_string(),
                degree,
                columns: sim.bodies[0].space.columns,
                mode: if fast { "fast" } else { "full" },
                timings,
            });
        }
    }
    Ok(rows)
}

/// Times every prefix of the nested export and every separate export; prints one table
/// ordered by m.
pub fn handles_bench(opts: &HandleBenchOptions) -> Result<()> {
    anyhow::ensure!(opts.steps >= 1, "--steps must be at least 1");
    anyhow::ensure!(!opts.degrees.is_empty(), "--degrees needs at least one degree");
    let device = backend::device(opts.backend)?;
    let nested = load(&opts.nested, &device)?;
    anyhow::ensure!(
        nested.header.is_nested(),
        "{}: not a nested model (it was trained without train.nested_handles); \
         --nested takes one that was",
        opts.nested.display()
    );
    let m_max = nested.header.model.handles();
    let mut prefixes = nested.header.nested_handles.clone();
    prefixes.push(m_max);
    let name = opts.nested.display().to_string();
    let mesh = torus(opts.vertices);
    let mut rows = Vec::new();
    for &k in &prefixes {
        rows.extend(time_model(&nested, k, ("nested", &name), &mesh, opts)?);
    }
    for path in &opts.separate {
        let model = load(path, &device)?;
        let m = model.header.model.handles();
        let name = path.display().to_string();
        rows.extend(time_model(&model, m, ("separate", &name), &mesh, opts)?);
    }
    rows.sort_by_key(|r| (r.handles, r.degree, r.mode, r.kind));
    println!(
        "step cost by handle count: a {}-vertex torus, {} cubature points, gravity + floor, \
         median of {} steps after 3",
        opts.vertices, opts.cubature, opts.steps
    );
    println!(
        "| m | model | degree | K | mode | median ms (min–max) | assemble | solve | line search | skinning | Newton it | ms / Newton it |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in &rows {
        let t = &r.timings;
        println!(
            "| {} | {} ({}) | {} | {} | {} | {:.2} ({:.2}–{:.2}) | {:.2} | {:.2} | {:.2} | {:.2} | {:.1} | {:.2} |",
            r.handles,
            r.kind,
            r.model,
            r.degree,
            r.columns,
            r.mode,
            t.median_ms,
            t.min_ms,
            t.max_ms,
            t.assemble_ms,
            t.solve_ms,
            t.line_search_ms,
            t.skinning_ms,
            t.newton_iterations,
            t.median_ms / t.newton_iterations.max(1.0)
        );
    }
    if let Some(path) = &opts.json {
        super::write_json(path, &rows)?;
    }
    Ok(())
}
