//! Newton's method over every free vertex, with a sparse Cholesky solve (faer) per
//! iteration and Armijo backtracking: the static equilibrium under gravity with pinned
//! vertices, and implicit Euler steps, min_x 1/(2h²) ‖x − x̂‖²_M + E(x) − Σ m_i g·x_i plus
//! the floor penalty, x̂ = x_n + h v_n: the same energies the subspace solver minimises,
//! over the full space.

use std::time::Instant;

use faer::prelude::Solve as _;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{Argsort, Pair, SparseColMat, SymbolicSparseColMat, Triplet};
use faer::{Mat, Side};
use physskin_geom::Vec3;
use physskin_sim::ElasticMaterial;

use crate::{FemBody, FemError};

/// A floor plane x_axis = `height` as a penalty on every vertex below it,
/// ½ k_i d², k_i = `stiffness` · m_i / h² (the runtime's mass-scaled contact law); or, when
/// the body has embedded contact points ([`FemBody::contact`]), on those points, each with
/// k = `stiffness` · M / (C h²) as the runtime's C contact points have.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FemFloor {
    /// Plane height along `axis`, m.
    pub height: f64,
    /// The up axis: 0 = x, 1 = y, 2 = z.
    pub axis: usize,
    /// Dimensionless stiffness (as the runtime's `effects.floor.stiffness`).
    pub stiffness: f64,
}

/// Energy terms besides elasticity: adds its gradient and Hessian triplets, returns energy.
type External<'a> = &'a dyn Fn(&[Vec3], &mut [f64], &mut Vec<(usize, usize, f64)>) -> f64;

/// Solver settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FemSettings {
    /// Time step, s (dynamics only).
    pub dt: f64,
    /// Newton iterations at most.
    pub newton_iterations: usize,
    /// Stop when the largest Newton step moves no vertex more than this fraction of the cell.
    pub tolerance: f64,
    /// Gravity, m/s².
    pub gravity: Vec3,
    /// The floor, if the scene has one.
    pub floor: Option<FemFloor>,
}

impl Default for FemSettings {
    fn default() -> Self {
        FemSettings {
            dt: 1.0 / 60.0,
            newton_iterations: 30,
            tolerance: 1e-7,
            gravity: Vec3::new(0.0, -9.81, 0.0),
            floor: None,
        }
    }
}

/// What a solve did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveReport {
    /// Newton iterations taken.
    pub iterations: usize,
    /// Whether the step tolerance was met.
    pub converged: bool,
    /// Largest vertex move of the last Newton step, m.
    pub last_step: f64,
    /// Wall time, ms.
    pub ms: f64,
}

/// Positions and velocities of every vertex.
#[derive(Debug, Clone, PartialEq)]
pub struct FemState {
    /// Positions, m.
    pub x: Vec<Vec3>,
    /// Velocities, m/s.
    pub v: Vec<Vec3>,
}

impl<M: ElasticMaterial> FemBody<M> {
    /// The rest state, at rest.
    pub fn rest_state(&self) -> FemState {
        FemState { x: self.mesh.vertices.clone(), v: vec![Vec3::zeros(); self.vertex_count()] }
    }

    /// Static equilibrium under gravity with the `pinned` vertices held where they are.
    pub fn static_solve(
        &self,
        pinned: &[bool],
        settings: &FemSettings,
    ) -> Result<(Vec<Vec3>, SolveReport), FemError> {
        let g = settings.gravity;
        let external = |x: &[Vec3], grad: &mut [f64], _: &mut Vec<(usize, usize, f64)>| {
            let mut e = self.add_loads(x, grad);
            for (i, p) in x.iter().enumerate() {
                e -= self.mass[i] * g.dot(p);
                for a in 0..3 {
                    grad[3 * i + a] -= self.mass[i] * g[a];
                }
            }
            e
        };
        self.minimize(self.mesh.vertices.clone(), pinned, settings, &external)
    }

    /// One implicit Euler step of `state`; `pinned` vertices move to `pin_targets` (or stay).
    pub fn step(
        &self,
        state: &mut FemState,
        pinned: &[bool],
        pin_targets: Option<&[Vec3]>,
        settings: &FemSettings,
    ) -> Result<SolveReport, FemError> {
        let h = settings.dt;
        let g = settings.gravity;
        let predicted: Vec<Vec3> = state.x.iter().zip(&state.v).map(|(x, v)| x + h * v).collect();
        let mut start = state.x.clone();
        if let Some(t) = pin_targets {
            for (i, p) in t.iter().enumerate().filter(|(i, _)| pinned[*i]) {
                start[i] = *p;
            }
        }
        let floor = settings.floor;
        let embedded = self.contact.as_deref().filter(|c| !c.is_empty());
        let start_x = &state.x;
        let external = |x: &[Vec3], grad: &mut [f64], hess: &mut Vec<(usize, usize, f64)>| {
            let mut e = self.add_loads(x, grad);
            if let Some(d) = &self.damping {
                // (x − x_n)ᵀ D (x − x_n) / 2h, D's pattern pushed whole every time.
                for &(r, c, v) in d {
                    let (dr, dc) = (
                        x[r / 3][r % 3] - start_x[r / 3][r % 3],
                        x[c / 3][c % 3] - start_x[c / 3][c % 3],
                    );
                    e += 0.5 * v * dr * dc / h;
                    grad[r] += v * dc / h;
                    hess.push((r, c, v / h));
                }
            }
            if let (Some(f), Some(points)) = (floor, embedded) {
                // The floor on the embedded surface points, each a share of the mass as the
                // subspace's contact points are; every entry always pushed (fixed pattern).
                let k = f.stiffness * self.total_mass() / points.len() as f64 / (h * h);
                for (t, b) in points {
                    let tet = &self.mesh.tets[*t];
                    let a = f.axis;
                    let y: f64 = (0..4).map(|v| b[v] * x[tet[v]][a]).sum();
                    let depth = (f.height - y).max(0.0);
                    e += 0.5 * k * depth * depth;
                    let kk = if depth > 0.0 { k } else { 0.0 };
                    for v in 0..4 {
                        grad[3 * tet[v] + a] -= k * depth * b[v];
                        for w in 0..4 {
                            hess.push((3 * tet[v] + a, 3 * tet[w] + a, kk * b[v] * b[w]));
                        }
                    }
                }
            }
            for (i, p) in x.iter().enumerate() {
                let m = self.mass[i];
                let d = p - predicted[i];
                e += 0.5 * m / (h * h) * d.norm_squared() - m * g.dot(p);
                for a in 0..3 {
                    grad[3 * i + a] += m / (h * h) * d[a] - m * g[a];
                    hess.push((3 * i + a, 3 * i + a, m / (h * h)));
                }
                if let Some(f) = floor.filter(|_| embedded.is_none()) {
                    // Always one entry, so the Hessian's pattern does not change with contact.
                    let depth = (f.height - p[f.axis]).max(0.0);
                    let k = f.stiffness * m / (h * h);
                    e += 0.5 * k * depth * depth;
                    grad[3 * i + f.axis] -= k * depth;
                    hess.push((3 * i + f.axis, 3 * i + f.axis, if depth > 0.0 { k } else { 0.0 }));
                }
            }
            e
        };
        let (x, report) = self.minimize(start, pinned, settings, &external)?;
        state.v = x.iter().zip(&state.x).map(|(a, b)| (a - b) / h).collect();
        state.x = x;
        Ok(report)
    }

    /// Kinetic + elastic + gravitational energy, and the point loads' potential, J.
    pub fn total_energy(&self, state: &FemState, gravity: &Vec3) -> f64 {
        let kinetic: f64 =
            state.v.iter().zip(&self.mass).map(|(v, m)| 0.5 * m * v.norm_squared()).sum();
        let potential: f64 = state.x.iter().zip(&self.mass).map(|(x, m)| -m * gravity.dot(x)).sum();
        let mut scratch = vec![0.0; 3 * state.x.len()];
        kinetic + potential + self.elastic_energy(&state.x) + self.add_loads(&state.x, &mut scratch)
    }

    /// The point loads' potential −Σ f · x_p at `x`, their gradient added to `grad`.
    fn add_loads(&self, x: &[Vec3], grad: &mut [f64]) -> f64 {
        let mut e = 0.0;
        for ((t, b), f) in &self.loads {
            let tet = &self.mesh.tets[*t];
            for v in 0..4 {
                e -= b[v] * f.dot(&x[tet[v]]);
                for a in 0..3 {
                    grad[3 * tet[v] + a] -= b[v] * f[a];
                }
            }
        }
        e
    }

    /// Newton on elastic + `external` energy over the free vertices, from `x`.
    fn minimize(
        &self,
        mut x: Vec<Vec3>,
        pinned: &[bool],
        settings: &FemSettings,
        external: External<'_>,
    ) -> Result<(Vec<Vec3>, SolveReport), FemError> {
        let t0 = Instant::now();
        let n = self.vertex_count();
        if pinned.len() != n {
            return Err(FemError::Mesh(format!("{} pin flags for {n} vertices", pinned.len())));
        }
        // Free DOF numbering.
        let mut free = vec![usize::MAX; 3 * n];
        let mut count = 0;
        for i in (0..n).filter(|&i| !pinned[i]) {
            for a in 0..3 {
                free[3 * i + a] = count;
                count += 1;
            }
        }
        let objective = |x: &[Vec3], hessian: bool| {
            let mut ev = self.evaluate(x, hessian);
            let mut hess = Vec::new();
            let e = external(x, &mut ev.gradient, &mut hess);
            ev.hessian.extend(hess);
            (ev.energy + e, ev.gradient, ev.hessian)
        };
        let (mut energy, _, _) = objective(&x, false);
        let mut report =
            SolveReport { iterations: 0, converged: count == 0, last_step: 0.0, ms: 0.0 };
        for it in 0..settings.newton_iterations {
            if count == 0 {
                break;
            }
            let (_, grad, hess) = objective(&x, true);
            let triplets: Vec<Triplet<usize, usize, f64>> = hess
                .iter()
                .filter(|(r, c, _)| free[*r] != usize::MAX && free[*c] != usize::MAX)
                .map(|&(r, c, v)| Triplet::new(free[r], free[c], v))
                .collect();
            let mut rhs = Mat::<f64>::zeros(count, 1);
            for (d, &f) in free.iter().enumerate().filter(|(_, f)| **f != usize::MAX) {
                rhs[(f, 0)] = -grad[d];
            }
            let step = match self.pattern.solve(pinned, count, &triplets, &rhs) {
                Some(step) => step,
                None => solve_spd(count, &triplets, &rhs)?,
            };
            // Armijo backtracking on the total energy.
            let slope: f64 = (0..count).map(|f| -rhs[(f, 0)] * step[(f, 0)]).sum();
            let mut alpha = 1.0;
            let mut accepted = None;
            for _ in 0..30 {
                let mut trial = x.clone();
                for (d, &f) in free.iter().enumerate().filter(|(_, f)| **f != usize::MAX) {
                    trial[d / 3][d % 3] += alpha * step[(f, 0)];
                }
                let (e, _, _) = objective(&trial, false);
                if e.is_finite()
                    && e <= energy + 1e-4 * alpha * slope.min(0.0) + 1e-12 * energy.abs()
                {
                    accepted = Some((trial, e));
                    break;
                }
                alpha *= 0.5;
            }
            let Some((trial, e)) = accepted else {
                report.iterations = it + 1;
                break;
            };
            let moved = (0..count).map(|f| step[(f, 0)].abs()).fold(0.0, f64::max) * alpha;
            x = trial;
            energy = e;
            report.iterations = it + 1;
            report.last_step = moved;
            if moved <= settings.tolerance * self.mesh.cell {
                report.converged = true;
                break;
            }
        }
        if !x.iter().all(|p| p.iter().all(|v| v.is_finite())) {
            return Err(FemError::Diverged("non-finite positions".into()));
        }
        report.ms = t0.elapsed().as_secs_f64() * 1e3;
        Ok((x, report))
    }
}

/// The Hessian's sparsity pattern and symbolic Cholesky, kept between Newton iterations and
/// steps (the pattern depends only on the mesh, the pinned set and which terms are present).
#[derive(Default)]
pub(crate) struct PatternCache(std::sync::Mutex<Option<Pattern>>);

struct Pattern {
    key: (Vec<bool>, usize),
    symbolic: SymbolicSparseColMat<usize>,
    argsort: Argsort<usize>,
    llt: SymbolicLlt<usize>,
}

impl Clone for PatternCache {
    fn clone(&self) -> Self {
        PatternCache::default()
    }
}

impl std::fmt::Debug for PatternCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("PatternCache")
    }
}

impl PatternCache {
    /// Solves with the cached structure; `None` if it cannot (then the caller solves from
    /// scratch, with a diagonal shift if need be).
    fn solve(
        &self,
        pinned: &[bool],
        n: usize,
        triplets: &[Triplet<usize, usize, f64>],
        rhs: &Mat<f64>,
    ) -> Option<Mat<f64>> {
        let mut guard = self.0.lock().ok()?;
        let key = (pinned.to_vec(), triplets.len());
        if guard.as_ref().is_none_or(|p| p.key != key) {
            let pairs: Vec<Pair<usize, usize>> =
                triplets.iter().map(|t| Pair::new(t.row, t.col)).collect();
            let (symbolic, argsort) =
                SymbolicSparseColMat::try_new_from_indices(n, n, &pairs).ok()?;
            let llt = SymbolicLlt::try_new(symbolic.as_ref(), Side::Lower).ok()?;
            *guard = Some(Pattern { key, symbolic, argsort, llt });
        }
        let p = guard.as_ref()?;
        let values: Vec<f64> = triplets.iter().map(|t| t.val).collect();
        let h = SparseColMat::new_from_argsort(p.symbolic.clone(), &p.argsort, &values).ok()?;
        let llt = Llt::try_new_with_symbolic(p.llt.clone(), h.as_ref(), Side::Lower).ok()?;
        Some(llt.solve(rhs))
    }
}

/// Solves H d = rhs for symmetric positive (semi-)definite H given as triplets, adding a
/// growing diagonal shift if the factorisation fails (a singular, unpinned direction).
fn solve_spd(
    n: usize,
    triplets: &[Triplet<usize, usize, f64>],
    rhs: &Mat<f64>,
) -> Result<Mat<f64>, FemError> {
    let scale = triplets.iter().filter(|t| t.row == t.col).map(|t| t.val.abs()).fold(0.0, f64::max);
    for shift in [0.0, 1e-10, 1e-8, 1e-6] {
        let mut t = triplets.to_vec();
        if shift > 0.0 {
            t.extend((0..n).map(|i| Triplet::new(i, i, shift * scale)));
        }
        let h = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &t)
            .map_err(|e| FemError::Solver(format!("assembling the Hessian: {e:?}")))?;
        if let Ok(llt) = h.sp_cholesky(Side::Lower) {
            return Ok(llt.solve(rhs));
        }
    }
    Err(FemError::Solver("the Hessian is not positive definite even with a diagonal shift".into()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{FemMaterial, TetMesh};
    use physskin_sim::Material;

    /// A cantilever of length 1 m and square section `thickness`, clamped at x = 0.
    fn cantilever<M: ElasticMaterial>(
        cells_through: usize,
        material: M,
    ) -> (FemBody<M>, Vec<bool>) {
        let (l, t) = (1.0, 0.1);
        let inside = |p: &Vec3| p.x > 0.0 && p.x < l && p.y.abs() < t / 2.0 && p.z.abs() < t / 2.0;
        let cell = t / cells_through as f64;
        let mesh = TetMesh::voxelize(
            &inside,
            Vec3::new(0.0, -t / 2.0, -t / 2.0),
            Vec3::new(l, t / 2.0, t / 2.0),
            cell,
        )
        .unwrap();
        let body = FemBody::new(mesh, material, 1000.0).unwrap();
        let pinned = body.mesh.vertices.iter().map(|p| p.x < 1e-9).collect();
        (body, pinned)
    }

    fn tip_sag<M: ElasticMaterial>(body: &FemBody<M>, x: &[Vec3]) -> f64 {
        let tip: Vec<usize> =
            (0..x.len()).filter(|&i| body.mesh.vertices[i].x > 1.0 - 1e-9).collect();
        tip.iter().map(|&i| body.mesh.vertices[i].y - x[i].y).sum::<f64>() / tip.len() as f64
    }

    #[test]
    fn static_sag_of_a_linear_cantilever_converges_to_euler_bernoulli() {
        // ν = 0 so the clamp adds no Poisson stiffening; E such that the sag is small.
        let m = Material { youngs_modulus: 1e8, poisson_ratio: 0.0, density: 1000.0 };
        let w = 1000.0 * 9.81 * 0.1 * 0.1; // N/m
        let i = 0.1f64.powi(4) / 12.0;
        let beam_theory = w / (8.0 * m.youngs_modulus * i);
        let settings = FemSettings { newton_iterations: 3, ..Default::default() };
        let mut errors = Vec::new();
        for cells in [2, 4, 8] {
            let (body, pinned) = cantilever(cells, FemMaterial::linear(&m));
            let (x, report) = body.static_solve(&pinned, &settings).unwrap();
            assert!(report.converged, "{report:?}");
            errors.push((tip_sag(&body, &x) - beam_theory) / beam_theory);
        }
        eprintln!("sag errors vs Euler–Bernoulli at 2/4/8 cells through: {errors:?}");
        // Linear tets are stiff in bending; the error falls with resolution.
        assert!(errors.windows(2).all(|e| e[1].abs() < e[0].abs()), "{errors:?}");
        assert!(errors[2].abs() < 0.05, "sag error at 8 cells through: {errors:?}");
    }

    #[test]
    fn with_embedded_contact_the_true_surface_rests_on_the_floor() {
        // A ball of radius 0.2 m meshed by 0.06 m voxels: its staircase bottom lies up to
        // half a cell from the sphere. Contact on the sphere's own points (embedded in the
        // tets) lands the sphere, not the staircase, on the floor.
        let m = Material { youngs_modulus: 1e5, poisson_ratio: 0.3, density: 500.0 };
        let r = 0.2;
        let inside = |p: &Vec3| (p - Vec3::new(0.0, 0.3, 0.0)).norm() < r;
        let mesh =
            TetMesh::voxelize(&inside, Vec3::new(-0.2, 0.1, -0.2), Vec3::new(0.2, 0.5, 0.2), 0.06)
                .unwrap();
        let surface: Vec<Vec3> = (0..200)
            .map(|i| {
                let t = std::f64::consts::PI * (i as f64 + 0.5) / 200.0;
                let a = 2.399963 * i as f64;
                Vec3::new(r * t.sin() * a.cos(), 0.3 - r * t.cos(), r * t.sin() * a.sin())
            })
            .collect();
        let located = mesh.locate(&surface);
        let mut body = FemBody::new(mesh, FemMaterial::neohookean(&m), m.density).unwrap();
        body.contact = Some(located.clone());
        let settings = FemSettings {
            dt: 1.0 / 30.0,
            newton_iterations: 10,
            tolerance: 1e-5,
            floor: Some(FemFloor { height: 0.0, axis: 1, stiffness: 3e3 }),
            ..Default::default()
        };
        let pinned = vec![false; body.vertex_count()];
        let mut s = body.rest_state();
        for _ in 0..45 {
            body.step(&mut s, &pinned, None, &settings).unwrap();
        }
        let points = body.mesh.interpolate(&s.x, &located);
        let lowest = points.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
        assert!(lowest.abs() < 0.01 * r, "the sphere's lowest point rests at {lowest} m");
    }

    #[test]
    fn a_dropped_block_falls_lands_and_conserves_energy_before_impact() {
        let m = Material { youngs_modulus: 1e5, poisson_ratio: 0.3, density: 500.0 };
        let inside = |p: &Vec3| p.norm_squared() < 0.04;
        let mesh =
            TetMesh::voxelize(&inside, Vec3::new(-0.2, 0.1, -0.2), Vec3::new(0.2, 0.5, 0.2), 0.05)
                .unwrap();
        let mesh = TetMesh {
            vertices: mesh.vertices.iter().map(|p| p + Vec3::new(0.0, 0.2, 0.0)).collect(),
            ..mesh
        };
        let body = FemBody::new(mesh, FemMaterial::neohookean(&m), m.density).unwrap();
        let settings = FemSettings {
            dt: 1.0 / 120.0,
            floor: Some(FemFloor { height: 0.0, axis: 1, stiffness: 3e3 }),
            ..Default::default()
        };
        let pinned = vec![false; body.vertex_count()];
        let mut s = body.rest_state();
        let e0 = body.total_energy(&s, &settings.gravity);
        let lowest0 = s.x.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
        for _ in 0..10 {
            body.step(&mut s, &pinned, None, &settings).unwrap();
        }
        // Free fall for 1/12 s: y drops by g t²/2 (implicit Euler: a little more damping).
        let lowest = s.x.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
        let fall = 0.5 * 9.81 * (10.0f64 / 120.0).powi(2);
        assert!(((lowest0 - lowest) - fall).abs() < 0.15 * fall, "{} vs {fall}", lowest0 - lowest);
        assert!(body.total_energy(&s, &settings.gravity) <= e0 + 1e-9);
        for _ in 0..110 {
            body.step(&mut s, &pinned, None, &settings).unwrap();
        }
        let lowest = s.x.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
        assert!(lowest > -0.01 * 0.4 && lowest < 0.05, "resting at {lowest}");
    }

    /// A free ball, no gravity: (body, its free flags).
    fn free_ball() -> (FemBody, Vec<bool>) {
        let m = Material { youngs_modulus: 1e5, poisson_ratio: 0.3, density: 500.0 };
        let inside = |p: &Vec3| p.norm_squared() < 0.04;
        let mesh = TetMesh::voxelize(&inside, Vec3::repeat(-0.2), Vec3::repeat(0.2), 0.05).unwrap();
        let body = FemBody::new(mesh, FemMaterial::neohookean(&m), m.density).unwrap();
        let free = vec![false; body.vertex_count()];
        (body, free)
    }

    fn momentum(body: &FemBody, s: &FemState) -> Vec3 {
        s.v.iter().zip(&body.mass).map(|(v, m)| v * *m).sum()
    }

    #[test]
    fn a_point_load_changes_momentum_by_its_impulse() {
        let (mut body, free) = free_ball();
        let at = body.mesh.locate(&[Vec3::new(0.1, 0.05, 0.0)]);
        let force = Vec3::new(3.0, -1.0, 2.0);
        body.loads = vec![(at[0], force)];
        let settings = FemSettings { dt: 0.01, gravity: Vec3::zeros(), ..Default::default() };
        let mut s = body.rest_state();
        for _ in 0..5 {
            body.step(&mut s, &free, None, &settings).unwrap();
        }
        // Σ m v = F t (the elastic forces are internal).
        let p = momentum(&body, &s);
        assert!((p - force * 0.05).norm() < 1e-6 * force.norm(), "{p:?} vs {:?}", force * 0.05);
    }

    #[test]
    fn mass_damping_slows_a_free_body_by_one_over_one_plus_alpha_dt_per_step() {
        let (mut body, free) = free_ball();
        let (alpha, dt) = (5.0, 0.01);
        body.set_rayleigh_damping(alpha, 0.02);
        let settings = FemSettings { dt, gravity: Vec3::zeros(), ..Default::default() };
        let mut s = body.rest_state();
        s.v = vec![Vec3::new(0.0, 1.0, 0.0); body.vertex_count()];
        let p0 = momentum(&body, &s);
        for _ in 0..4 {
            body.step(&mut s, &free, None, &settings).unwrap();
        }
        // β K₀ does not touch a rigid translation; α M gives M (v − v₀)/h = −α M v.
        let expected = p0 / (1.0 + alpha * dt).powi(4);
        let p = momentum(&body, &s);
        assert!((p - expected).norm() < 1e-6 * p0.norm(), "{p:?} vs {expected:?}");
    }
}
