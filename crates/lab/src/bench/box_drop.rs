//! `physskin bench sim --scene box-drop`: the FEM/MPM peers' scene (`../shared/peers/`,
//! `common.py`) in the subspace: a 0.5 m elastic box (E = 1e5 Pa, ν = 0.4, ρ = 1000 kg/m³)
//! whose bottom starts 0.3 m above the floor y = 0, under gravity, one 1/60 s step per
//! frame. The output is every vertex of the peers' n³ lattice (10,648 at n = 22, 103,823 at
//! n = 47), written into one buffer each frame, so "vertices" means the same as theirs.
//!
//! The skinning field is the synthetic one of the main table (m sinusoids + rigid), so the
//! timing is the simulator's alone; `--model` measures a real bake instead.

use anyhow::Result;
use physskin_geom::{BakedObject, TriMesh, Vec3, farthest_point_indices};
use physskin_sim::{
    Body, ContactLaw, Effect, Floor, Gravity, Material, NewtonMode, Simulation, SolverParams,
    Subspace,
};
use serde::Serialize;

/// Side of the box, m (common.py `L`).
const SIDE: f64 = 0.5;
/// Gap between the box bottom and the floor at t = 0, m (common.py `DROP_HEIGHT`).
const DROP_HEIGHT: f64 = 0.3;
/// Warm-up frames before timing (as the peers).
const WARMUP: usize = 2;

/// What the box drop runs.
#[derive(Debug, Clone)]
pub struct BoxDropOptions {
    /// Timed frames per row.
    pub frames: usize,
    /// Lattice vertices per side (22 → 10,648 vertices, 47 → 103,823).
    pub lattice: Vec<usize>,
    /// Learned columns m.
    pub handles: usize,
    /// Cubature points.
    pub cubature: usize,
    /// Also write the rows as JSON here.
    pub json: Option<std::path::PathBuf>,
}

impl Default for BoxDropOptions {
    fn default() -> Self {
        BoxDropOptions {
            frames: 30,
            lattice: vec![22, 47],
            handles: 16,
            cubature: 1000,
            json: None,
        }
    }
}

/// One measured row (the JSON schema; `side_by_side.sh` reads it).
#[derive(Debug, Clone, Serialize)]
pub struct BoxDropRow {
    pub vertices: usize,
    pub handles: usize,
    pub cubature: usize,
    pub mode: &'static str,
    pub frames: usize,
    pub median_ms: f64,
    pub min_ms: f64,
    pub max_ms: f64,
    /// Median ms per frame of the Newton phases: gradients and Hessians (assemble), the
    /// Cholesky solve, the line search.
    pub assemble_ms: f64,
    pub solve_ms: f64,
    pub line_search_ms: f64,
    /// Median ms of writing every lattice vertex into the output buffer.
    pub skinning_ms: f64,
    pub newton_iterations: f64,
    /// Lowest vertex at the end, m (≈ 0 once the box rests on the floor).
    pub final_min_y: f64,
    /// Highest |x| of any vertex over the run, m: a finite, bounded result.
    pub max_abs_coordinate: f64,
}

/// The closed 12-triangle box that bounds the interior samples.
fn box_mesh() -> TriMesh {
    let (lo, hi) = ([0.0, DROP_HEIGHT, 0.0], [SIDE, DROP_HEIGHT + SIDE, SIDE]);
    let vertices = (0..8)
        .map(|b| {
            Vec3::new(
                if b & 1 == 0 { lo[0] } else { hi[0] },
                if b & 2 == 0 { lo[1] } else { hi[1] },
                if b & 4 == 0 { lo[2] } else { hi[2] },
            )
        })
        .collect();
    // Outward-facing quads as corner-bit indices, two triangles each.
    let quads =
        [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
    let faces = quads.iter().flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]).collect();
    TriMesh { vertices, faces }
}

/// The peers' n³ lattice (common.py `box_tets`), and the indices of its boundary vertices.
fn lattice(n: usize) -> (Vec<Vec3>, Vec<usize>) {
    let h = SIDE / (n - 1) as f64;
    let mut points = Vec::with_capacity(n * n * n);
    let mut boundary = Vec::new();
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                if [i, j, k].iter().any(|&c| c == 0 || c == n - 1) {
                    boundary.push(points.len());
                }
                points.push(Vec3::new(i as f64 * h, DROP_HEIGHT + j as f64 * h, k as f64 * h));
            }
        }
    }
    (points, boundary)
}

/// The synthetic bake of the box at lattice size `n`.
fn bake(n: usize, handles: usize, cubature: usize) -> Result<BakedObject> {
    let (points, boundary) = lattice(n);
    let candidates: Vec<Vec3> = boundary.iter().map(|&i| points[i]).collect();
    let contact: Vec<usize> =
        farthest_point_indices(&candidates, 800).into_iter().map(|i| boundary[i]).collect();
    super::sim::synthetic_bake_with(&box_mesh(), &points, &[], &contact, handles, cubature, 11)
}

fn run_row(baked: &BakedObject, fast: bool, frames: usize) -> BoxDropRow {
    let mat = Material { youngs_modulus: 1e5, poisson_ratio: 0.4, density: 1000.0 };
    let body = Body::new("box", Subspace::new(baked, mat.density), mat.stable_neohookean())
        .with_effect(Box::new(Gravity { acceleration: [0.0, -9.81, 0.0] }) as Box<dyn Effect>)
        .with_effect(Box::new(Floor::new(
            0.0,
            1,
            ContactLaw { friction: 0.5, ..Default::default() },
        )));
    let params = SolverParams {
        dt: 1.0 / 60.0,
        mode: if fast { NewtonMode::Fast { refresh_every: 0 } } else { NewtonMode::Full },
        ..SolverParams::default()
    };
    let mut sim = Simulation::new(vec![body], params);
    let mut positions = Vec::new();
    let mut max_abs: f64 = 0.0;
    let t = super::sim::time_steps(&mut sim, WARMUP, frames, &mut positions, |x| {
        max_abs = x.iter().flatten().fold(max_abs, |m, c| m.max(c.abs()));
    });
    BoxDropRow {
        vertices: positions.len(),
        handles: baked.columns - 1,
        cubature: baked.cubature.len(),
        mode: if fast { "fast" } else { "full" },
        frames,
        median_ms: t.median_ms,
        min_ms: t.min_ms,
        max_ms: t.max_ms,
        assemble_ms: t.assemble_ms,
        solve_ms: t.solve_ms,
        line_search_ms: t.line_search_ms,
        skinning_ms: t.skinning_ms,
        newton_iterations: t.newton_iterations,
        final_min_y: positions.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min),
        max_abs_coordinate: max_abs,
    }
}

/// Runs the box drop at every lattice size in both Newton modes; prints one table.
pub fn box_drop(opts: &BoxDropOptions) -> Result<Vec<BoxDropRow>> {
    anyhow::ensure!(opts.frames >= 1, "--steps must be at least 1");
    anyhow::ensure!(
        opts.lattice.iter().all(|&n| (2..=200).contains(&n)),
        "--lattice sizes must lie in 2..=200 vertices per side"
    );
    println!(
        "box drop (../shared/peers scene): 0.5 m box, E = 1e5 Pa, ν = 0.4, dropped 0.3 m; \
         1/60 s frames, median of {} after {WARMUP} warm-up",
        opts.frames
    );
    println!(
        "| vertices | m | cubature | mode | median ms/frame (min–max) | assemble | solve | line search | skinning | Newton it | final min y (m) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    let mut rows = Vec::new();
    for &n in &opts.lattice {
        let baked = bake(n, opts.handles, opts.cubature)?;
        for fast in [false, true] {
            let r = run_row(&baked, fast, opts.frames);
            anyhow::ensure!(
                r.max_abs_coordinate.is_finite() && r.max_abs_coordinate < 10.0,
                "box drop at {} vertices ({} mode) left the scene: |x| reached {:.3e} m",
                r.vertices,
                r.mode,
                r.max_abs_coordinate
            );
            println!(
                "| {} | {} | {} | {} | {:.2} ({:.2}–{:.2}) | {:.2} | {:.2} | {:.2} | {:.2} | {:.1} | {:.4} |",
                r.vertices,
                r.handles,
                r.cubature,
                r.mode,
                r.median_ms,
                r.min_ms,
                r.max_ms,
                r.assemble_ms,
                r.solve_ms,
                r.line_search_ms,
                r.skinning_ms,
                r.newton_iterations,
                r.final_min_y
            );
            rows.push(r);
        }
    }
    if let Some(path) = &opts.json {
        super::write_json(path, &rows)?;
    }
    Ok(rows)
}
