//! `physskin bench sim`: median ms per simulation step on synthetic bakes, by output vertex
//! count, handles m, the hybrid basis's polynomial degree, cubature points, Newton mode and
//! each effect turned on alone (`clamp`: a pin built into the basis; `pins`: the penalty
//! spring), with the per-phase breakdown (assembly, Cholesky, line search, skinning the
//! output vertices).
//!
//! The skinning field is synthetic (m smooth sinusoids with analytic gradients, plus the
//! rigid column) so the table measures the simulator alone, independent of any training;
//! the shape is a torus tessellated to the requested vertex count, sampled by the same
//! interior grid and farthest-point cubature as a real bake.

use std::path::Path;
use std::time::Instant;

use anyhow::Result;
use physskin_geom::{
    BakedObject, Cubature, CubaturePoint, SurfaceBinding, TriMesh, Vec3, farthest_point_indices,
    sample_interior,
};
use physskin_sim::{
    Body, ClampRamp, ClampSpec, ContactLaw, Effect, Floor, Force, ForceKind, Gravity, Material,
    Motion, NewtonMode, Obstacle, ObstacleShape, Obstacles, Pin, PinRegion, RayleighDamping,
    Simulation, SolverParams, Subspace, clamp_basis, with_polynomial_columns,
    with_spectral_columns,
};
use rand::{Rng, SeedableRng};
use serde::Serialize;

use super::stats;

/// What to run.
#[derive(Debug, Clone)]
pub struct SimBenchOptions {
    /// Timed steps per row (after 3 warm-up steps).
    pub steps: usize,
    /// Also write the rows as JSON here.
    pub json: Option<std::path::PathBuf>,
}

/// One configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Case {
    vertices: usize,
    handles: usize,
    /// Polynomial degree of the hybrid basis (0 = the m columns + rigid only).
    degree: usize,
    /// Spectral columns beside them (`physskin_sim::with_spectral_columns`).
    spectral: usize,
    cubature: usize,
    fast: bool,
    effects: &'static str,
}

/// One measured row (the JSON schema).
#[derive(Debug, Clone, Serialize)]
struct Row {
    vertices: usize,
    handles: usize,
    degree: usize,
    /// Spectral columns asked for.
    spectral: usize,
    /// Columns K of the basis (m + polynomials + spectral + rigid, + clamp handles).
    columns: usize,
    cubature: usize,
    mode: &'static str,
    effects: &'static str,
    bodies: usize,
    /// Timings and counters, as top-level JSON keys.
    #[serde(flatten)]
    timings: StepTimings,
}

/// A torus of about `n` vertices (major radius 0.3 m, minor 0.12 m).
pub(super) fn torus(n: usize) -> TriMesh {
    let nu = ((n as f64 * 2.5).sqrt().round() as usize).max(8);
    let nv = (n / nu).max(4);
    let (big, small) = (0.3, 0.12);
    let mut vertices = Vec::with_capacity(nu * nv);
    for i in 0..nu {
        let u = i as f64 / nu as f64 * std::f64::consts::TAU;
        for j in 0..nv {
            let v = j as f64 / nv as f64 * std::f64::consts::TAU;
            let r = big + small * v.cos();
            vertices.push(Vec3::new(r * u.cos(), small * v.sin(), r * u.sin()));
        }
    }
    let id = |i: usize, j: usize| ((i % nu) * nv + j % nv) as u32;
    let mut faces = Vec::with_capacity(2 * nu * nv);
    for i in 0..nu {
        for j in 0..nv {
            faces.push([id(i, j), id(i, j + 1), id(i + 1, j)]);
            faces.push([id(i + 1, j), id(i, j + 1), id(i + 1, j + 1)]);
        }
    }
    TriMesh { vertices, faces }
}

/// The synthetic bake of a torus of about `vertices` vertices (the main table's body).
pub(super) fn synthetic_torus_bake(
    vertices: usize,
    m: usize,
    cubature: usize,
) -> Result<BakedObject> {
    synthetic_bake(&torus(vertices), m, cubature, 7)
}

/// A synthetic bake: m sinusoidal columns W_i = sin(k_i·x + φ_i) / 2 and the rigid column.
/// The output vertices are the mesh's.
fn synthetic_bake(mesh: &TriMesh, m: usize, cubature: usize, seed: u64) -> Result<BakedObject> {
    let contact = farthest_point_indices(&mesh.vertices, 800);
    synthetic_bake_with(mesh, &mesh.vertices, &mesh.faces, &contact, m, cubature, seed)
}

/// [`synthetic_bake`] whose output points (`vertices`, `faces`) need not be the mesh that
/// bounds the interior (the box drop deforms every lattice vertex, as the FEM peers do).
pub(super) fn synthetic_bake_with(
    mesh: &TriMesh,
    vertices: &[Vec3],
    faces: &[[u32; 3]],
    contact: &[usize],
    m: usize,
    cubature: usize,
    seed: u64,
) -> Result<BakedObject> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let waves: Vec<(Vec3, f64)> = (0..m)
        .map(|_| {
            let dir = Vec3::from_fn(|_, _| rng.random_range(-1.0..1.0)).normalize();
            (dir * rng.random_range(1.5..4.5), rng.random_range(0.0..std::f64::consts::TAU))
        })
        .collect();
    let field = |x: &Vec3| -> (Vec<f64>, Vec<[f64; 3]>) {
        let mut w = Vec::with_capacity(m + 1);
        let mut g = Vec::with_capacity(m + 1);
        for (k, phase) in &waves {
            let a = k.dot(x) + phase;
            w.push(0.5 * a.sin());
            let d = k * (0.5 * a.cos());
            g.push([d.x, d.y, d.z]);
        }
        w.push(1.0);
        g.push([0.0; 3]);
        (w, g)
    };
    let interior = sample_interior(mesh, 48, Path::new("bench torus"))?;
    let rule = Cubature::farthest_point(&interior, cubature);
    let cubature = rule
        .points
        .iter()
        .zip(&rule.volumes)
        .map(|(p, v)| {
            let (weights, weight_gradients) = field(p);
            CubaturePoint { rest: [p.x, p.y, p.z], volume: *v, weights, weight_gradients }
        })
        .collect();
    let surface = SurfaceBinding {
        rest: vertices.iter().map(|v| [v.x, v.y, v.z]).collect(),
        faces: faces.to_vec(),
        weights: vertices.iter().flat_map(|v| field(v).0).collect(),
        weight_gradients: Vec::new(),
    };
    let contact_vertices = contact.iter().map(|&i| i as u32).collect();
    Ok(BakedObject { columns: m + 1, cubature, surface, contact_vertices })
}

pub(super) fn body(baked: &BakedObject, lift: f64, seed: u64) -> Body {
    let mat = Material { youngs_modulus: 1e5, poisson_ratio: 0.4, density: 1000.0 };
    let mut b = Body::new("torus", Subspace::new(baked, mat.density), mat.stable_neohookean());
    // A small deformation and a downward throw, so Newton has work in every row.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let (n4, rigid) = (b.space.block(), b.space.columns - 1);
    for r in 0..3 {
        for a in 0..4 * rigid {
            b.z[r * n4 + a] = rng.random_range(-0.01..0.01);
        }
    }
    b.z[n4 + 4 * rigid + 3] = lift;
    b.set_velocity([0.4, -1.0, 0.0], [0.0, 0.5, 0.0], [0.0; 3]);
    b
}

pub(super) fn effects_for(name: &str, b: &Body) -> Vec<Box<dyn Effect>> {
    let g = || Box::new(Gravity { acceleration: [0.0, -9.81, 0.0] }) as Box<dyn Effect>;
    let floor = || {
        Box::new(Floor::new(0.0, 1, ContactLaw { friction: 0.5, ..Default::default() }))
            as Box<dyn Effect>
    };
    match name {
        "gravity" => vec![g()],
        "floor" => vec![floor()],
        "gravity+floor" => vec![g(), floor()],
        "pins" => {
            let region = PinRegion::Box([-1.0, -1.0, -1.0], [-0.25, 1.0, 1.0]);
            match Pin::new("pin", &b.space, &region, Motion::Static, 1e4) {
                Ok(p) => vec![Box::new(p)],
                Err(_) => Vec::new(),
            }
        }
        "obstacles" => {
            let law = ContactLaw { friction: 0.3, ..Default::default() };
            // A slab whose top is the floor plane and a ball poking up under the ring.
            let list = [
                (ObstacleShape::Sphere(0.08), [0.3, -0.03, 0.0]),
                (ObstacleShape::Box([0.6, 0.05, 0.6]), [0.0, -0.05, 0.0]),
            ]
            .iter()
            .filter_map(|(s, p)| Obstacle::new("o", s, *p, [0.0; 3], Motion::Static, law).ok())
            .collect();
            vec![Box::new(Obstacles::new(list))]
        }
        "damping" => {
            let k0 = b.elastic(&b.z.map(|_| 0.0), false, true).2.unwrap_or_default();
            vec![Box::new(RayleighDamping::new(&b.space, &k0, 0.5, 0.002))]
        }
        "forces" => vec![Box::new(Force::new(ForceKind::Wind([3.0, 0.0, 0.0], 1.0), &b.space))],
        _ => Vec::new(), // "none" and "contact" (contact is set on the bodies)
    }
}

/// A torus held by a clamp in the basis over its left quarter (x ≤ −0.25 m), hanging under
/// gravity: the free coordinates start slightly deformed and moving.
fn clamped_body(baked: &BakedObject) -> Result<Body> {
    let spec = ClampSpec {
        name: "clamp".into(),
        region: PinRegion::Box([-1.0, -1.0, -1.0], [-0.25, 1.0, 1.0]),
        motion: Motion::Static,
    };
    let (clamped, clamps) =
        clamp_basis(baked, &[spec], &ClampRamp::default()).map_err(anyhow::Error::msg)?;
    let mat = Material { youngs_modulus: 1e5, poisson_ratio: 0.4, density: 1000.0 };
    let mut b = Body::new("torus", Subspace::new(&clamped, mat.density), mat.stable_neohookean())
        .with_clamps(clamps);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let n4 = b.space.block();
    for r in 0..3 {
        for a in 0..n4 - 4 {
            b.z[r * n4 + a] = rng.random_range(-0.01..0.01);
        }
    }
    b.set_velocity([0.0, -1.0, 0.0], [0.0; 3], [0.0; 3]);
    Ok(b)
}

fn run_case(case: &Case, steps: usize) -> Result<Row> {
    let mesh = torus(case.vertices);
    let baked = synthetic_bake(&mesh, case.handles, case.cubature, 7)?;
    let baked = with_polynomial_columns(&baked, case.degree);
    let baked = with_spectral_columns(&baked, case.spectral);
    let mut bodies =
        vec![if case.effects == "clamp" { clamped_body(&baked)? } else { body(&baked, 0.14, 1) }];
    if case.effects == "contact" {
        // A second torus 0.7 m along x, both thrown at each other.
        let mut other = body(&baked, 0.14, 2);
        let (n4, rigid) = (other.space.block(), other.space.columns - 1);
        other.z[4 * rigid + 3] = 0.7;
        other.set_velocity([-1.5, 0.0, 0.0], [0.0; 3], [0.0; 3]);
        bodies[0].set_velocity([1.5, 0.0, 0.0], [0.0; 3], [0.0; 3]);
        let _ = n4;
        bodies.push(other);
        for b in &mut bodies {
            b.enable_contact(ContactLaw::default(), 0.6);
        }
    }
    for b in &mut bodies {
        b.effects = effects_for(case.effects, b);
        if case.effects == "clamp" {
            b.effects.push(Box::new(Gravity { acceleration: [0.0, -9.81, 0.0] }));
        }
    }
    let params = SolverParams {
        mode: if case.fast { NewtonMode::Fast { refresh_every: 0 } } else { NewtonMode::Full },
        ..SolverParams::default()
    };
    let mut sim = Simulation::new(bodies, params);
    let mut positions = Vec::new();
    let t = time_steps(&mut sim, 3, steps, &mut positions, |_| {});
    Ok(Row {
        vertices: mesh.vertices.len(),
        handles: case.handles,
        degree: case.degree,
        spectral: case.spectral,
        columns: sim.bodies[0].space.columns,
        cubature: baked.cubature.len(),
        mode: if case.fast { "fast" } else { "full" },
        effects: case.effects,
        bodies: sim.bodies.len(),
        timings: t,
    })
}

/// What [`time_steps`] measured: wall time per step including skinning (median, min, max),
/// the median of each phase (summed over bodies), and per-step means of the counters
/// (iterations and substeps averaged over bodies).
#[derive(Debug, Clone, Serialize)]
pub(super) struct StepTimings {
    pub median_ms: f64,
    pub min_ms: f64,
    pub max_ms: f64,
    pub assemble_ms: f64,
    pub solve_ms: f64,
    pub line_search_ms: f64,
    pub skinning_ms: f64,
    pub newton_iterations: f64,
    pub substeps: f64,
    pub contact_queries_per_step: f64,
}

/// Runs `warmup` untimed then `steps` timed steps of `sim`, each followed by skinning every
/// body into `positions`; `each` sees every body's positions after every step (warm-up
/// included).
pub(super) fn time_steps(
    sim: &mut Simulation,
    warmup: usize,
    steps: usize,
    positions: &mut Vec<[f64; 3]>,
    mut each: impl FnMut(&[[f64; 3]]),
) -> StepTimings {
    let (mut total, mut assemble, mut solve, mut line, mut skin) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut its, mut queries, mut substeps) = (0.0, 0.0, 0.0);
    for step in 0..warmup + steps {
        let t = Instant::now();
        let r = sim.step();
        let ts = Instant::now();
        for b in &sim.bodies {
            b.space.surface_positions(&b.z, positions);
            each(positions);
        }
        let end = Instant::now();
        if step < warmup {
            continue;
        }
        let bodies = sim.bodies.len() as f64;
        total.push((end - t).as_secs_f64() * 1e3);
        skin.push((end - ts).as_secs_f64() * 1e3);
        assemble.push(r.bodies.iter().map(|b| b.assemble_ms).sum());
        solve.push(r.bodies.iter().map(|b| b.solve_ms).sum());
        line.push(r.bodies.iter().map(|b| b.line_search_ms).sum());
        its += r.bodies.iter().map(|b| b.iterations as f64).sum::<f64>() / bodies;
        queries += r.bodies.iter().map(|b| b.contact_queries as f64).sum::<f64>();
        substeps += r.bodies.iter().map(|b| b.substeps as f64).sum::<f64>() / bodies;
    }
    let (median_ms, min_ms, max_ms) = stats(total);
    let n = steps as f64;
    StepTimings {
        median_ms,
        min_ms,
        max_ms,
        assemble_ms: stats(assemble).0,
        solve_ms: stats(solve).0,
        line_search_ms: stats(line).0,
        skinning_ms: stats(skin).0,
        newton_iterations: its / n,
        substeps: substeps / n,
        contact_queries_per_step: queries / n,
    }
}

/// Runs every row and prints one table (and JSON on request).
pub fn sim(opts: &SimBenchOptions) -> Result<()> {
    anyhow::ensure!(opts.steps >= 1, "--steps must be at least 1");
    let base = Case {
        vertices: 10_000,
        handles: 8,
        degree: 0,
        spectral: 0,
        cubature: 500,
        fast: false,
        effects: "gravity+floor",
    };
    let mut cases = Vec::new();
    // The performance targets' setting first: m = 16, 1000 cubature points, both modes;
    // then the hybrid basis at the same cubature (m = 8 + degree 2 has K = 18, as m = 16
    // has K = 17).
    for fast in [false, true] {
        for v in [10_000, 127_000] {
            cases.push(Case { vertices: v, handles: 16, cubature: 1000, fast, ..base });
        }
    }
    for (m, degree, spectral) in
        [(8, 1, 0), (8, 2, 0), (8, 3, 0), (16, 2, 0), (8, 2, 8), (16, 2, 8)]
    {
        for fast in [false, true] {
            cases.push(Case { handles: m, degree, spectral, cubature: 1000, fast, ..base });
        }
    }
    for v in [10_000, 50_000, 127_000] {
        cases.push(Case { vertices: v, ..base });
    }
    for m in [16, 32] {
        cases.push(Case { handles: m, ..base });
    }
    for p in [1000, 2000] {
        cases.push(Case { cubature: p, ..base });
    }
    for m in [8, 32] {
        cases.push(Case { handles: m, fast: true, ..base });
    }
    for e in
        ["none", "gravity", "floor", "pins", "clamp", "obstacles", "contact", "damping", "forces"]
    {
        cases.push(Case { effects: e, ..base });
    }
    println!(
        "| vertices | m | degree | spectral | K | cubature | mode | effects | bodies | median ms (min–max) | assemble | solve | line search | skinning | Newton it | substeps | contact queries/step |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut rows = Vec::new();
    for c in &cases {
        let r = run_case(c, opts.steps)?;
        println!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.2} ({:.2}–{:.2}) | {:.2} | {:.2} | {:.2} | {:.2} | {:.1} | {:.2} | {:.0} |",
            r.vertices,
            r.handles,
            r.degree,
            r.spectral,
            r.columns,
            r.cubature,
            r.mode,
            r.effects,
            r.bodies,
            r.timings.median_ms,
            r.timings.min_ms,
            r.timings.max_ms,
            r.timings.assemble_ms,
            r.timings.solve_ms,
            r.timings.line_search_ms,
            r.timings.skinning_ms,
            r.timings.newton_iterations,
            r.timings.substeps,
            r.timings.contact_queries_per_step
        );
        rows.push(r);
    }
    if let Some(path) = &opts.json {
        super::write_json(path, &rows)?;
    }
    Ok(())
}
