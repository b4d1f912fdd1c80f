//! Physical fidelity of the subspace against full-space FEM and beam theory, with no
//! network in the loop: a clamped 0.8 × 0.1 × 0.1 m beam (E = 1e7 Pa, ν = 0.3, ρ = 1000)
//! sags under gravity, and a free beam vibrates. The basis is the rigid column with the
//! hybrid basis's monomials, the clamp is built into it (`clamp_basis`) or a penalty spring.
//! The FEM reference clamps exactly the same box (its grid conforms to the box's face).
//! The spectral columns (the shape's Laplacian eigenfunctions beside the monomials) are
//! checked the same way: a free ball against the analytic torsional mode, the free beam
//! against FEM and Euler–Bernoulli, and two disjoint boxes that must move apart.

use physskin_fem::{FemBody, FemMaterial, FemSettings, TetMesh, extrapolate};
use physskin_geom::{
    BakedObject, Cubature, CubaturePoint, ProceduralKind, ProceduralShape, SurfaceBinding, TriMesh,
    sample_interior,
};
use physskin_sim::{
    Body, ClampRamp, ClampSpec, Gravity, Material, Motion, Pin, PinRegion, RayleighDamping,
    Simulation, SolverParams, Subspace, clamp_basis, rayleigh_ritz, with_polynomial_columns,
    with_spectral_columns,
};

const BEAM: Material = Material { youngs_modulus: 1e7, poisson_ratio: 0.3, density: 1000.0 };
/// The accuracy study's clamp: the left 8 % of the beam.
const CLAMP_X: f64 = -0.4 + 0.064;

fn beam() -> TriMesh {
    ProceduralShape::new(ProceduralKind::Box, [0.8, 0.1, 0.1]).mesh()
}

/// A bake with only the rigid column on the study's sampling (64 cells along the beam,
/// 1000 cubature points), then the monomials up to `degree`.
fn polynomial_bake(mesh: &TriMesh, degree: usize) -> BakedObject {
    polynomial_bake_at(mesh, degree, 64, 1000)
}

fn polynomial_bake_at(
    mesh: &TriMesh,
    degree: usize,
    resolution: usize,
    points: usize,
) -> BakedObject {
    let interior = sample_interior(mesh, resolution, std::path::Path::new("beam")).unwrap();
    let rule = Cubature::farthest_point(&interior, points);
    let w = 0.03;
    let cubature = rule
        .points
        .iter()
        .zip(&rule.volumes)
        .map(|(p, v)| CubaturePoint {
            rest: [p.x, p.y, p.z],
            volume: *v,
            weights: vec![w],
            weight_gradients: vec![[0.0; 3]],
        })
        .collect();
    let n = mesh.vertices.len();
    let baked = BakedObject {
        columns: 1,
        cubature,
        surface: SurfaceBinding {
            rest: mesh.vertices.iter().map(|v| [v.x, v.y, v.z]).collect(),
            faces: mesh.faces.clone(),
            weights: vec![w; n],
            weight_gradients: Vec::new(),
        },
        contact_vertices: Vec::new(),
    };
    with_polynomial_columns(&baked, degree)
}

fn clamp_region() -> PinRegion {
    PinRegion::Box([-1.0; 3], [CLAMP_X, 1.0, 1.0])
}

/// Mean downward displacement of the vertices at the free end, m.
fn tip_sag(rest: &[[f64; 3]], x: &[[f64; 3]]) -> f64 {
    let tip: Vec<usize> = (0..rest.len()).filter(|&i| rest[i][0] > 0.4 - 1e-9).collect();
    tip.iter().map(|&i| rest[i][1] - x[i][1]).sum::<f64>() / tip.len() as f64
}

/// The static sag of a body, as the accuracy study settles it: 4 s of strongly damped
/// motion (α = 20/s) at dt = 1/60 s (a spring pin's stiffness scales with 1/dt²).
fn settle(body: Body) -> f64 {
    let gravity = Box::new(Gravity { acceleration: [0.0, -9.81, 0.0] });
    let k0 = body.elastic(&body.z.map(|_| 0.0), false, true).2.unwrap();
    let damping = Box::new(RayleighDamping::new(&body.space, &k0, 20.0, 0.0));
    let params = SolverParams { max_newton_iterations: 20, tolerance: 1e-7, ..Default::default() };
    let mut sim = Simulation::new(vec![body.with_effect(gravity).with_effect(damping)], params);
    for _ in 0..240 {
        sim.step();
    }
    let b = &sim.bodies[0];
    let mut x = Vec::new();
    b.space.surface_positions(&b.z, &mut x);
    tip_sag(&b.space.surface_rest, &x)
}

fn fem_static_sag(cells: usize) -> f64 {
    let tets = TetMesh::from_mesh_through_conforming(&beam(), cells, &[(0, CLAMP_X)]).unwrap();
    let body = FemBody::new(tets, FemMaterial::neohookean(&BEAM), BEAM.density).unwrap();
    let pinned: Vec<bool> = body.mesh.vertices.iter().map(|v| v.x <= CLAMP_X + 1e-9).collect();
    let (x, report) = body.static_solve(&pinned, &FemSettings::default()).unwrap();
    assert!(report.converged, "{report:?}");
    let rest: Vec<[f64; 3]> = body.mesh.vertices.iter().map(|v| [v.x, v.y, v.z]).collect();
    let x: Vec<[f64; 3]> = x.iter().map(|v| [v.x, v.y, v.z]).collect();
    tip_sag(&rest, &x)
}

#[test]
fn a_clamp_in_the_basis_bends_like_fem_where_a_penalty_pin_locks() {
    let mesh = beam();
    // Euler–Bernoulli for the free length 0.736 m: w L⁴ / 8EI = 43.2 mm (+ ~0.8 mm shear).
    let (l, i, w): (f64, f64, f64) =
        (0.8 - 0.064, 0.1f64.powi(4) / 12.0, BEAM.density * 9.81 * 0.01);
    let euler_bernoulli = w * l.powi(4) / (8.0 * BEAM.youngs_modulus * i);
    let (fem4, fem6) = (fem_static_sag(4), fem_static_sag(6));
    // Linear tets are stiff in bending and converge as h² (see physskin_fem::extrapolate).
    let fem = extrapolate(&[fem6], &[fem4], 1.5)[0];
    eprintln!(
        "FEM sag 4 / 6 cells / extrapolated: {:.2} / {:.2} / {:.2} mm; Euler–Bernoulli {:.2} mm",
        1e3 * fem4,
        1e3 * fem6,
        1e3 * fem,
        1e3 * euler_bernoulli
    );
    assert!(fem4 < fem6 && fem6 < fem, "{fem4} {fem6} {fem}");
    assert!((fem / euler_bernoulli - 1.0).abs() < 0.05, "FEM {fem} vs EB {euler_bernoulli}");
    let mut sags = Vec::new();
    for degree in [1, 2, 3] {
        let baked = polynomial_bake(&mesh, degree);
        let spec =
            ClampSpec { name: "clamp".into(), region: clamp_region(), motion: Motion::Static };
        let (clamped, clamps) = clamp_basis(&baked, &[spec], &ClampRamp::default()).unwrap();
        let body =
            Body::new("beam", Subspace::new(&clamped, BEAM.density), BEAM.stable_neohookean())
                .with_clamps(clamps);
        let clamp = settle(body);
        let space = Subspace::new(&baked, BEAM.density);
        let pin = Pin::new("spring", &space, &clamp_region(), Motion::Static, 1e5).unwrap();
        let body = Body::new("beam", space, BEAM.stable_neohookean()).with_effect(Box::new(pin));
        let spring = settle(body);
        eprintln!(
            "degree {degree}: clamp {:.2} mm, penalty spring {:.2} mm",
            1e3 * clamp,
            1e3 * spring
        );
        sags.push((clamp, spring));
    }
    for (degree, (clamp, spring)) in [1, 2, 3].into_iter().zip(&sags) {
        // A richer basis is a larger Ritz space: never stiffer.
        assert!(*clamp > 0.0 && *clamp < fem * 1.02, "degree {degree}: {clamp}");
        // The penalty locks: well short of the clamp in the same basis.
        assert!(*spring < 0.8 * clamp, "degree {degree}: spring {spring} vs clamp {clamp}");
    }
    assert!(sags[0].0 < sags[1].0 && sags[1].0 < sags[2].0, "{sags:?}");
    assert!(sags[1].0 > 0.85 * fem, "degree 2 sags {} against FEM's {fem}", sags[1].0);
    assert!(sags[2].0 > 0.92 * fem, "degree 3 sags {} against FEM's {fem}", sags[2].0);
}

#[test]
fn the_free_beams_frequencies_match_fem_and_euler_bernoulli() {
    // A slenderer beam, 1.2 m × 5 cm × 5 cm, free.
    let mesh = ProceduralShape::new(ProceduralKind::Box, [1.2, 0.05, 0.05]).mesh();
    let beta = [4.7300f64, 7.8532];
    let (i, a) = (0.05f64.powi(4) / 12.0, 0.05 * 0.05);
    let eb: Vec<f64> = beta
        .iter()
        .map(|b| {
            b * b / (2.0 * std::f64::consts::PI * 1.44)
                * (BEAM.youngs_modulus * i / (BEAM.density * a)).sqrt()
        })
        .collect();
    let fem_at = |cells: usize| {
        let tets = TetMesh::from_mesh_through(&mesh, cells).unwrap();
        let body = FemBody::new(tets, FemMaterial::neohookean(&BEAM), BEAM.density).unwrap();
        body.modes(&vec![false; body.vertex_count()], 4).unwrap()
    };
    let fem = extrapolate(fem_at(6).elastic(), fem_at(4).elastic(), 1.5);
    let mut previous = f64::INFINITY;
    for degree in [1, 2, 3] {
        let baked = polynomial_bake(&mesh, degree);
        let body = Body::new("beam", Subspace::new(&baked, BEAM.density), BEAM.stable_neohookean());
        let f = rayleigh_ritz(&body).unwrap().elastic(6, 4);
        eprintln!("degree {degree}: {f:?} Hz; FEM (extrapolated) {fem:?}; Euler–Bernoulli {eb:?}");
        // Rayleigh–Ritz gives upper bounds, lower with every degree.
        assert!(f[0] >= fem[0] * 0.99 && f[0] < previous, "degree {degree}: {f:?}");
        previous = f[0];
        if degree >= 3 {
            assert!(f[0] / fem[0] < 1.15, "degree {degree}: f1 {} vs FEM {}", f[0], fem[0]);
        }
    }
    assert!((fem[0] / eb[0] - 1.0).abs() < 0.03, "FEM {} vs Euler–Bernoulli {}", fem[0], eb[0]);
}

/// The shipped model in the shipped cantilever scene, set to E = 1e7 Pa and let to settle,
/// against FEM's static sag of the same beam with the same clamp (extrapolated from 4 and 6
/// cells through): within 15 %, where the penalty pin of before sagged a tenth of it.
#[test]
fn the_shipped_model_clamped_in_the_shipped_scene_sags_like_fem() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut scene =
        physskin_runtime::Scene::from_file(&root.join("configs/scenes/cantilever.toml")).unwrap();
    let o = &mut scene.objects[0];
    o.model = root.join("runs/pretrained/model.psk");
    o.youngs_modulus = 1e7;
    // Settle: strong mass damping, 4 s (the accuracy study's static protocol).
    scene.damping =
        Some(physskin_runtime::DampingScene { mass: 20.0, stiffness: 0.0, object: None });
    let device = burn::prelude::Device::flex();
    let setup = physskin_runtime::build(&scene, &device).unwrap();
    let mut sim = Simulation::new(setup.bodies, scene.solver);
    for _ in 0..240 {
        sim.step();
    }
    let b = &sim.bodies[0];
    let mut x = Vec::new();
    b.space.surface_positions(&b.z, &mut x);
    let rest = &b.space.surface_rest;
    let xmax = rest.iter().map(|p| p[0]).fold(f64::NEG_INFINITY, f64::max);
    let tip: Vec<usize> = (0..rest.len()).filter(|&i| rest[i][0] > xmax - 1e-9).collect();
    let sag = tip.iter().map(|&i| rest[i][1] - x[i][1]).sum::<f64>() / tip.len() as f64;
    // FEM on the same placed mesh, clamped on the same box (the left 8 % of the bounds).
    let mesh = TriMesh {
        vertices: rest.iter().map(|p| (*p).into()).collect(),
        faces: b.space.surface_faces.clone(),
    };
    let (lo, hi) = mesh.bounds();
    let clamp_x = lo.x + 0.08 * (hi.x - lo.x);
    let fem_at = |cells: usize| {
        let tets = TetMesh::from_mesh_through_conforming(&mesh, cells, &[(0, clamp_x)]).unwrap();
        let body = FemBody::new(tets, FemMaterial::neohookean(&BEAM), BEAM.density).unwrap();
        let pinned: Vec<bool> = body.mesh.vertices.iter().map(|v| v.x <= clamp_x + 1e-9).collect();
        let (xf, _) = body.static_solve(&pinned, &FemSettings::default()).unwrap();
        let tip: Vec<usize> =
            (0..xf.len()).filter(|&i| body.mesh.vertices[i].x > hi.x - 1e-6).collect();
        tip.iter().map(|&i| body.mesh.vertices[i].y - xf[i].y).sum::<f64>() / tip.len() as f64
    };
    let fem = extrapolate(&[fem_at(6)], &[fem_at(4)], 1.5)[0];
    eprintln!("shipped model, clamped: tip sag {:.2} mm; FEM {:.2} mm", 1e3 * sag, 1e3 * fem);
    assert!((sag / fem - 1.0).abs() < 0.15, "sag {sag} vs FEM {fem}");
}

/// The lowest frequencies (after `rigid` rigid ones) of a basis, Hz.
fn free_frequencies(baked: &BakedObject, rigid: usize, count: usize) -> Vec<f64> {
    let body = Body::new("free", Subspace::new(baked, BEAM.density), BEAM.stable_neohookean());
    rayleigh_ritz(&body).unwrap().elastic(rigid, count)
}

#[test]
fn spectral_columns_ring_a_free_ball_at_its_analytic_frequency() {
    // A free ball's lowest mode is the torsional ₀T₂: ω a / c_s = 2.501 (Lamb), whatever ν.
    let a = 0.25;
    let mesh = ProceduralShape::new(ProceduralKind::Sphere, [a; 3]).mesh();
    let cs = (BEAM.youngs_modulus / (2.0 * (1.0 + BEAM.poisson_ratio)) / BEAM.density).sqrt();
    let analytic = 2.501 * cs / (2.0 * std::f64::consts::PI * a);
    let poly = polynomial_bake_at(&mesh, 2, 48, 1000);
    let f_poly = free_frequencies(&poly, 6, 1)[0];
    let f_spec = free_frequencies(&with_spectral_columns(&poly, 8), 6, 1)[0];
    eprintln!(
        "ball: degree 2 {f_poly:.3} Hz, + 8 spectral {f_spec:.3} Hz, analytic {analytic:.3} Hz"
    );
    // A Ritz space stays above the continuum (up to the cubature's error) and gets closer.
    assert!(f_spec < f_poly, "{f_spec} vs {f_poly}");
    assert!((f_spec / analytic - 1.0).abs() < 0.01, "{f_spec} Hz vs {analytic} Hz");
}

#[test]
fn spectral_columns_lower_the_free_beam_towards_fem() {
    let mesh = ProceduralShape::new(ProceduralKind::Box, [1.2, 0.05, 0.05]).mesh();
    let fem_at = |cells: usize| {
        let tets = TetMesh::from_mesh_through(&mesh, cells).unwrap();
        let body = FemBody::new(tets, FemMaterial::neohookean(&BEAM), BEAM.density).unwrap();
        body.modes(&vec![false; body.vertex_count()], 4).unwrap()
    };
    let fem = extrapolate(fem_at(6).elastic(), fem_at(4).elastic(), 1.5);
    let quadratic = polynomial_bake(&mesh, 2);
    let alone = free_frequencies(&quadratic, 6, 4);
    let f = free_frequencies(&with_spectral_columns(&quadratic, 8), 6, 4);
    eprintln!("free beam: degree 2 + 8 spectral {f:?} Hz; degree 2 {alone:?}; FEM {fem:?}");
    // The fields are cosines along the beam, whose derivatives (the cross-sections'
    // rotation) they do not span, so alone they lock in bending; beside the monomials they
    // can only lower the Ritz bound, and it stays above FEM.
    for m in 0..4 {
        assert!(f[m] >= 0.99 * fem[m] && f[m] <= alone[m], "mode {m}: {} vs FEM {}", f[m], fem[m]);
    }
    assert!(f[2] < 0.9 * alone[2], "the second bending pair: {} vs {}", f[2], alone[2]);
}

#[test]
fn spectral_columns_let_disjoint_parts_move_apart() {
    // Two 0.2 m cubes 0.1 m apart, baked as one object: 12 rigid modes, not 6.
    let cube = |x: f64| {
        let mut m = ProceduralShape::new(ProceduralKind::Box, [0.2; 3]).mesh();
        m.vertices.iter_mut().for_each(|v| v.x += x);
        m
    };
    let (a, b) = (cube(-0.15), cube(0.15));
    let n = a.vertices.len() as u32;
    let mesh = TriMesh {
        vertices: a.vertices.iter().chain(&b.vertices).copied().collect(),
        faces: a.faces.iter().copied().chain(b.faces.iter().map(|f| f.map(|i| i + n))).collect(),
    };
    let poly = polynomial_bake_at(&mesh, 2, 48, 1000);
    let spectral = with_spectral_columns(&poly, 4);
    let (fp, fs) = (free_frequencies(&poly, 0, 13), free_frequencies(&spectral, 0, 13));
    eprintln!("two cubes: degree 2 {fp:.3?}; + 4 spectral {fs:.3?}");
    // The 12 lowest are rigid (≈ 0) with the fields; without them the 7th is elastic.
    let elastic = fs[12];
    assert!(fs[11] < 2e-3 * elastic, "{fs:?}");
    assert!(fp[6] > 0.1 * elastic, "{fp:?}");
}
