//! Solver tests: derivatives against finite differences, kinematics, contacts, momentum,
//! pins, damping, determinism, substeps and fast Newton.

use super::*;
use crate::ContactLaw;
use nalgebra::{DMatrix, DVector};

mod unit {
    use super::*;
    use crate::test_fixture::{clamped_toy, gravity, toy_body as body};
    use crate::{
        Floor, Force, ForceKind, Motion, Obstacle, ObstacleShape, Obstacles, Pin, PinRegion,
        RayleighDamping,
    };
    use rand::{Rng, SeedableRng};

    /// The elastic gradient and Hessian summed point by point, B_pᵀ G_p B_p with the 9 × 12K
    /// map B_p written out: the second method for the GEMM assembly of [`Body::elastic`].
    fn elastic_point_by_point(b: &Body, z: &DVector<Real>) -> (DVector<Real>, DMatrix<Real>) {
        let s = &b.space;
        let (n4, dim) = (s.block(), s.dim());
        let (mut g, mut h) = (DVector::zeros(dim), DMatrix::zeros(dim, dim));
        for p in 0..s.rest.len() {
            let f = s.deformation_gradient(p, z);
            let ap = s.a_p(p);
            // ∂F[r][c] / ∂z[r' * 4K + a] = δ_rr' A_p[a, c].
            let bp = DMatrix::from_fn(9, dim, |rc, j| {
                let (r, c, rj, a) = (rc / 3, rc % 3, j / n4, j % n4);
                if r == rj { ap[c * n4 + a] } else { 0.0 }
            });
            let pk = b.material.stress(&f);
            let pv = DVector::from_fn(9, |rc, _| pk[rc / 3][rc % 3]);
            let hp = crate::project_spd(&b.material.hessian(&f));
            let hm = DMatrix::from_fn(9, 9, |i, j| hp[i][j]);
            g += bp.transpose() * pv * s.volumes[p];
            h += bp.transpose() * hm * &bp * s.volumes[p];
        }
        (g, h)
    }

    #[test]
    fn gemm_assembly_equals_the_point_by_point_sum() {
        let b = body();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        for scale in [0.0, 1e-3, 0.2] {
            let z = DVector::from_fn(b.space.dim(), |_, _| rng.random_range(-scale..=scale));
            let (_, g, h) = b.elastic(&z, true, true);
            let (g, h) = (g.unwrap(), h.unwrap());
            let (gr, hr) = elastic_point_by_point(&b, &z);
            assert!((&g - &gr).amax() <= 1e-12 * gr.amax().max(1e-300), "gradient at {scale}");
            // The Hessian's GEMM runs in f32 (the gradient in f64).
            let err = (&h - &hr).amax() / hr.amax();
            assert!(err <= 1e-6, "Hessian at {scale}: relative error {err:e}");
            assert!(h == h.transpose(), "the Hessian is not exactly symmetric");
        }
    }

    #[test]
    fn elastic_gradient_and_hessian_match_finite_differences() {
        let b = body();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        // A 3 % uniform stretch (through the rigid column) plus a small random z: there the
        // stable Neo-Hookean per-point Hessians are positive definite, so the SPD projection
        // leaves them unchanged (at rest they are only semi-definite).
        let mut z = DVector::from_fn(b.space.dim(), |_, _| rng.random_range(-1e-3..1e-3));
        let (n4, rigid) = (b.space.block(), b.space.columns - 1);
        let w = b.space.q[4 * rigid + 3];
        for r in 0..3 {
            z[r * n4 + 4 * rigid + r] += 0.03 / w;
        }
        let (_, g, h) = b.elastic(&z, true, true);
        let (g, h) = (g.unwrap(), h.unwrap());
        let eps = 1e-7;
        let (gs, hs) = (g.amax(), h.amax());
        for i in 0..b.space.dim() {
            let (mut zp, mut zm) = (z.clone(), z.clone());
            zp[i] += eps;
            zm[i] -= eps;
            let d = (b.elastic(&zp, false, false).0 - b.elastic(&zm, false, false).0) / (2.0 * eps);
            assert!((d - g[i]).abs() < 1e-5 * gs, "grad[{i}] {} vs fd {d}", g[i]);
            let dg = (b.elastic(&zp, true, false).1.unwrap()
                - b.elastic(&zm, true, false).1.unwrap())
                / (2.0 * eps);
            for j in 0..b.space.dim() {
                assert!(
                    (dg[j] - h[(j, i)]).abs() < 1e-4 * hs,
                    "H[{j},{i}] {} vs fd {}",
                    h[(j, i)],
                    dg[j]
                );
            }
        }
    }

    #[test]
    fn free_fall_matches_implicit_euler_kinematics() {
        let g = 9.81;
        let mut sim = Simulation::new(
            vec![body().with_effect(gravity())],
            SolverParams { dt: 0.01, ..Default::default() },
        );
        let y0 = sim.bodies[0].surface_min(1);
        for _ in 0..20 {
            let r = sim.step();
            assert_ne!(r.bodies[0].status, StepStatus::MaxIterations);
        }
        // Implicit Euler: v_n = n g h, y_n = y0 - g h² n(n+1)/2.
        let drop = y0 - sim.bodies[0].surface_min(1);
        let expect = g * 0.01 * 0.01 * 20.0 * 21.0 / 2.0;
        assert!((drop - expect).abs() < 1e-4 * expect, "fell {drop}, expected {expect}");
        // Pure translation: no elastic energy.
        assert!(sim.bodies[0].elastic(&sim.bodies[0].z, false, false).0 < 1e-9);
    }

    fn floor_scene(mode: NewtonMode, friction: Real) -> (Simulation, Real) {
        let mut b = body();
        b.set_velocity([1.0, -2.0, 0.0], [0.0, 0.0, 3.0], [0.0; 3]);
        let floor_h = b.surface_min(1) - 0.05;
        let law = ContactLaw { friction, ..ContactLaw::default() };
        let b = b.with_effect(gravity()).with_effect(Box::new(Floor::new(floor_h, 1, law)));
        let params =
            SolverParams { mode, dt: 1.0 / 30.0, max_newton_iterations: 20, ..Default::default() };
        (Simulation::new(vec![b], params), floor_h)
    }

    #[test]
    fn resting_on_the_floor_stays_above_it_in_both_modes() {
        for mode in [NewtonMode::Full, NewtonMode::Fast { refresh_every: 0 }] {
            let (mut sim, floor_h) = floor_scene(mode, 0.5);
            let size = sim.bodies[0].space.size;
            for _ in 0..90 {
                let r = sim.step();
                assert!(
                    !matches!(r.bodies[0].status, StepStatus::RolledBack(_)),
                    "{mode:?}: {:?}",
                    r.bodies[0].status
                );
                assert_eq!(r.bodies[0].contact_queries, 0, "a floor is not a contact query");
                let low = sim.bodies[0].surface_min(1);
                assert!(
                    low > floor_h - 0.01 * size,
                    "{mode:?}: surface min {low} below floor {floor_h}"
                );
            }
            let b = &sim.bodies[0];
            assert!(b.kinetic() < 1e-2 * b.space.total_mass, "{mode:?}: still moving");
        }
    }

    #[test]
    fn friction_stops_sliding_and_frictionless_keeps_it() {
        let slide = |friction: Real| {
            let (mut sim, _) = floor_scene(NewtonMode::Full, friction);
            sim.bodies[0].set_linear_velocity([2.0, 0.0, 0.0]);
            for _ in 0..30 {
                sim.step();
            }
            sim.bodies[0].space.momentum(&sim.bodies[0].zdot).x / sim.bodies[0].space.total_mass
        };
        let (free, rough) = (slide(0.0), slide(0.8));
        assert!(free > 1.5, "frictionless slide slowed to {free} m/s");
        assert!(rough < 0.5 * free, "friction 0.8 left {rough} m/s vs {free}");
    }

    #[test]
    fn zero_gravity_conserves_linear_momentum() {
        let mut b = body();
        b.set_velocity([0.3, -0.2, 0.5], [1.0, 2.0, -0.5], [0.05, 0.0, 0.0]);
        // Start deformed so elastic forces act.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        b.z = DVector::from_fn(b.space.dim(), |_, _| rng.random_range(-0.05..0.05));
        let mut sim = Simulation::new(
            vec![b],
            SolverParams { tolerance: 1e-10, max_newton_iterations: 30, ..Default::default() },
        );
        let p0 = sim.bodies[0].space.momentum(&sim.bodies[0].zdot);
        for _ in 0..60 {
            sim.step();
        }
        let p1 = sim.bodies[0].space.momentum(&sim.bodies[0].zdot);
        assert!((p1 - p0).norm() < 1e-6 * p0.norm(), "momentum {p0} → {p1}");
    }

    #[test]
    fn a_pinned_region_stays_pinned_and_a_keyframed_pin_moves_it() {
        for motion in
            [Motion::Static, Motion::Velocity { linear: [0.0, 0.2, 0.0], angular: [0.0, 0.0, 0.5] }]
        {
            let b = body();
            let region = PinRegion::Box([-1.0; 3], [-0.15, 1.0, 1.0]);
            let pin = Pin::new("left", &b.space, &region, motion.clone(), 1e4).unwrap();
            let mut sim = Simulation::new(
                vec![b.with_effect(gravity()).with_effect(Box::new(pin.clone()))],
                SolverParams { dt: 1.0 / 30.0, ..Default::default() },
            );
            for _ in 0..60 {
                sim.step();
            }
            let b = &sim.bodies[0];
            let err = pin.max_error(&b.space, &b.z, sim.time);
            assert!(err < 1e-3 * b.space.size, "{motion:?}: pinned points drifted {err} m");
            // The free end sags under gravity (or the whole body moved up with the pin).
            assert!(b.elastic(&b.z, false, false).0 > 0.0);
        }
    }

    /// The toy body (ν = 0.4, ρ = 1000) with its left end (x < −0.15) clamped to `motion`.
    fn clamped_left(motion: Motion, youngs_modulus: Real) -> Body {
        let region = PinRegion::Box([-1.0; 3], [-0.15, 1.0, 1.0]);
        clamped_toy("left", region, motion, youngs_modulus)
    }

    #[test]
    fn a_clamped_region_follows_its_motion_exactly_in_full_and_fast_newton() {
        let keys = Motion::Keyframes(vec![
            crate::Keyframe { time: 0.0, translation: [0.0; 3], rotation: [0.0; 3] },
            crate::Keyframe { time: 1.0, translation: [0.0, 0.3, 0.1], rotation: [0.0, 0.0, 1.2] },
        ]);
        for motion in [Motion::Static, keys] {
            for mode in [NewtonMode::Full, NewtonMode::Fast { refresh_every: 0 }] {
                let clamped = clamped_left(motion.clone(), 1e5);
                assert_eq!(clamped.fixed_dofs().len(), 12);
                assert_eq!(clamped.clamps_move(), !motion.is_static());
                let params = SolverParams { dt: 1.0 / 30.0, mode, ..Default::default() };
                let mut sim = Simulation::new(vec![clamped.with_effect(gravity())], params);
                let mut rolled = 0;
                for _ in 0..45 {
                    let r = sim.step();
                    rolled += r
                        .bodies
                        .iter()
                        .filter(|b| matches!(b.status, StepStatus::RolledBack(_)))
                        .count();
                    let b = &sim.bodies[0];
                    let err = b.clamps()[0].max_error(&b.space, &b.z, sim.time);
                    assert!(err < 1e-12 * b.space.size.max(1.0), "{motion:?} {mode:?}: {err} m");
                }
                assert_eq!(rolled, 0, "{motion:?} {mode:?}");
                // The free end sags under gravity: elastic energy, and no NaN.
                let b = &sim.bodies[0];
                assert!(b.elastic(&b.z, false, false).0 > 0.0);
                assert!(b.z.iter().all(|v| v.is_finite()));
            }
        }
    }

    /// A clamp turned 90° in half a second: the rest Hessian is a poor model there, and
    /// fast mode with the default budget of 8 iterations stalls more and falls behind full
    /// Newton unless it refreshes its factor after a step that ran out of iterations.
    #[test]
    fn fast_newton_tracks_full_newton_on_a_clamped_body_turned_far_from_rest() {
        let keys = Motion::Keyframes(vec![
            crate::Keyframe { time: 0.0, translation: [0.0; 3], rotation: [0.0; 3] },
            crate::Keyframe { time: 0.5, translation: [0.0; 3], rotation: [90.0, 0.0, 0.0] },
        ]);
        let run = |mode: NewtonMode| {
            let clamped = clamped_left(keys.clone(), 1e4).with_effect(gravity());
            let params = SolverParams { dt: 1.0 / 60.0, mode, ..Default::default() };
            let mut sim = Simulation::new(vec![clamped], params);
            let (mut path, mut stalled) = (Vec::new(), 0);
            for _ in 0..60 {
                let r = sim.step();
                assert!(!matches!(r.bodies[0].status, StepStatus::RolledBack(_)), "{mode:?}");
                stalled += usize::from(r.bodies[0].status == StepStatus::MaxIterations);
                let mut x = Vec::new();
                sim.bodies[0].space.surface_positions(&sim.bodies[0].z, &mut x);
                path.push(x);
            }
            (path, stalled)
        };
        let (full, _) = run(NewtonMode::Full);
        let (fast, stalled) = run(NewtonMode::Fast { refresh_every: 0 });
        // Gap relative to full Newton's motion since its first frame.
        let first = &full[0];
        let (mut num, mut den) = (0.0, 0.0);
        for (a, b) in full.iter().zip(&fast) {
            for ((p, q), x0) in a.iter().zip(b).zip(first) {
                num += (0..3).map(|d| (p[d] - q[d]).powi(2)).sum::<Real>();
                den += (0..3).map(|d| (p[d] - x0[d]).powi(2)).sum::<Real>();
            }
        }
        let gap = (num / den.max(1e-30)).sqrt();
        // Measured: 13 of 60 steps stalled and 0.14 % with the refresh; 24 and 0.36 % without.
        assert!(stalled <= 18, "{stalled} of 60 fast steps ran out of iterations");
        assert!(gap < 0.0025, "fast Newton is {:.3} % from full Newton", 100.0 * gap);
    }

    #[test]
    fn a_body_clamped_everywhere_moves_rigidly_with_its_clamp() {
        let motion = Motion::Velocity { linear: [0.1, 0.0, 0.0], angular: [0.0, 0.4, 0.0] };
        let b = clamped_toy("all", PinRegion::Box([-1.0; 3], [1.0; 3]), motion, 1e5);
        let mut sim = Simulation::new(vec![b.with_effect(gravity())], SolverParams::default());
        for _ in 0..30 {
            let r = sim.step();
            assert!(
                !matches!(r.bodies[0].status, StepStatus::RolledBack(_)),
                "{:?}",
                r.bodies[0].status
            );
        }
        let b = &sim.bodies[0];
        assert!(b.clamps()[0].max_error(&b.space, &b.z, sim.time) < 1e-12);
        assert!(b.elastic(&b.z, false, false).0.abs() < 1e-12);
    }

    #[test]
    fn nothing_passes_through_a_kinematic_obstacle() {
        let mut b = body();
        b.set_linear_velocity([0.0, -3.0, 0.0]);
        let top = b.surface_min(1);
        let law = ContactLaw { friction: 0.3, ..ContactLaw::default() };
        let slab = Obstacle::new(
            "slab",
            &ObstacleShape::Box([1.0, 0.05, 1.0]),
            [0.0, top - 0.1, 0.0],
            [0.0, 0.0, 0.1],
            Motion::Velocity { linear: [0.0, 0.2, 0.0], angular: [0.0; 3] },
            law,
        )
        .unwrap();
        let mut sim = Simulation::new(
            vec![
                b.with_effect(gravity()).with_effect(Box::new(Obstacles::new(vec![slab.clone()]))),
            ],
            SolverParams { dt: 1.0 / 30.0, max_newton_iterations: 20, ..Default::default() },
        );
        let mut queries = 0;
        for _ in 0..60 {
            let r = sim.step();
            queries += r.bodies[0].contact_queries;
            let b = &sim.bodies[0];
            let pose = slab.pose(sim.time);
            let worst = b
                .contact_positions()
                .iter()
                .filter_map(|x| slab.signed_distance(&pose, x))
                .map(|(d, _)| d)
                .fold(Real::INFINITY, Real::min);
            assert!(worst > -0.01 * b.space.size, "penetrates the slab by {}", -worst);
        }
        assert!(queries > 0);
    }

    #[test]
    fn two_bodies_collide_and_separate() {
        let mut a = body();
        let mut b = body();
        // Shift b by 0.6 m along x: translate through the rigid column.
        let w = b.space.q[4 * (b.space.columns - 1) + 3];
        b.z[4 * (b.space.columns - 1) + 3] = 0.6 / w;
        a.set_linear_velocity([1.5, 0.0, 0.0]);
        b.set_linear_velocity([-1.5, 0.0, 0.0]);
        let law = ContactLaw::default();
        a.enable_contact(law, 0.6);
        b.enable_contact(law, 0.6);
        let mut sim = Simulation::new(
            vec![a, b],
            SolverParams { dt: 1.0 / 60.0, max_newton_iterations: 20, ..Default::default() },
        );
        let mut queries = 0;
        for _ in 0..40 {
            let r = sim.step();
            queries += r.bodies.iter().map(|b| b.contact_queries).sum::<usize>();
        }
        let va =
            sim.bodies[0].space.momentum(&sim.bodies[0].zdot).x / sim.bodies[0].space.total_mass;
        let vb =
            sim.bodies[1].space.momentum(&sim.bodies[1].zdot).x / sim.bodies[1].space.total_mass;
        assert!(queries > 0);
        assert!(va < 0.0 && vb > 0.0, "they bounced: va {va}, vb {vb}");
    }

    #[test]
    fn damping_removes_energy_and_forces_push() {
        let mut b = body();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
        b.z = DVector::from_fn(b.space.dim(), |_, _| rng.random_range(-0.05..0.05));
        let k0 = b.elastic(&DVector::zeros(b.space.dim()), false, true).2.unwrap();
        let damping = RayleighDamping::new(&b.space, &k0, 2.0, 0.01);
        let push = Force::new(ForceKind::Constant([0.0, 0.0, 10.0]), &b.space);
        let mass = b.space.total_mass;
        let mut sim = Simulation::new(
            vec![b.with_effect(Box::new(damping)).with_effect(Box::new(push))],
            SolverParams::default(),
        );
        let e0 = sim.bodies[0].elastic(&sim.bodies[0].z, false, false).0;
        for _ in 0..60 {
            sim.step();
        }
        let b = &sim.bodies[0];
        assert!(b.elastic(&b.z, false, false).0 < 0.2 * e0, "vibration not damped");
        // F = 10 N for 1 s against mass damping α = 2/s: v → F/(αM)(1 − e^{−αt}).
        let vz = b.space.momentum(&b.zdot).z / mass;
        let expect = 10.0 / (2.0 * mass) * (1.0 - (-2.0f64).exp());
        assert!((vz - expect).abs() < 0.05 * expect, "vz {vz}, expected ≈ {expect}");
    }

    #[test]
    fn two_identical_runs_are_bit_identical() {
        let run = || {
            let (mut sim, _) = floor_scene(NewtonMode::Full, 0.5);
            for _ in 0..30 {
                sim.step();
            }
            sim.bodies[0].z.clone()
        };
        let (a, b) = (run(), run());
        assert!(a.iter().zip(b.iter()).all(|(x, y)| x.to_bits() == y.to_bits()));
    }
}

mod substeps {
    use super::*;
    use crate::test_fixture::{gravity, toy_body};

    #[test]
    fn forced_substeps_match_a_smaller_time_step() {
        let mk = || toy_body().with_effect(gravity());
        // substep_residual < 0 forces every solve to split, down to dt/4.
        let forced = SolverParams {
            dt: 0.04,
            substep_residual: -1.0,
            max_substep_depth: 2,
            max_newton_iterations: 1,
            ..Default::default()
        };
        let mut a = Simulation::new(vec![mk()], forced);
        let mut b = Simulation::new(vec![mk()], SolverParams { dt: 0.01, ..Default::default() });
        for _ in 0..5 {
            let r = a.step();
            assert_eq!(r.bodies[0].substeps, 4, "{:?}", r.bodies[0]);
        }
        for _ in 0..20 {
            b.step();
        }
        let (ya, yb) = (a.bodies[0].surface_min(1), b.bodies[0].surface_min(1));
        assert!((ya - yb).abs() < 1e-6, "substepped {ya} vs dt/4 {yb}");
    }
}

mod fast {
    use super::*;
    use crate::test_fixture::{gravity, toy_body};
    use crate::{Motion, Pin, PinRegion};

    #[test]
    fn fast_newton_reaches_the_same_states_as_full_newton() {
        let run = |mode: NewtonMode| {
            let b = toy_body();
            let region = PinRegion::Box([-1.0; 3], [-0.15, 1.0, 1.0]);
            let pin = Pin::new("left", &b.space, &region, Motion::Static, 1e4).unwrap();
            let b = b.with_effect(gravity()).with_effect(Box::new(pin));
            let params = SolverParams {
                mode,
                tolerance: 1e-9,
                max_newton_iterations: 60,
                ..Default::default()
            };
            let mut sim = Simulation::new(vec![b], params);
            let mut its = 0;
            for _ in 0..20 {
                let r = sim.step();
                assert_eq!(r.bodies[0].substeps, 1, "{mode:?}: {:?}", r.bodies[0]);
                its += r.bodies[0].iterations;
            }
            let mut x = Vec::new();
            sim.bodies[0].space.surface_positions(&sim.bodies[0].z, &mut x);
            (x, its)
        };
        let (full, full_its) = run(NewtonMode::Full);
        let (fast, fast_its) = run(NewtonMode::Fast { refresh_every: 0 });
        let worst = full
            .iter()
            .zip(&fast)
            .map(|(a, b)| (0..3).map(|d| (a[d] - b[d]).abs()).fold(0.0, Real::max))
            .fold(0.0, Real::max);
        assert!(
            worst < 1e-6,
            "fast and full differ by {worst} m ({full_its} vs {fast_its} iterations)"
        );
        assert!(fast_its >= full_its, "fast mode trades iterations for cheaper ones");
    }
}
