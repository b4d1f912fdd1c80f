//! The set-up the crate's tests share: the toy bake, its material and body, gravity, a
//! clamped toy body, one step's state and context for the effect tests, and the check of
//! a column map's gradients against central differences.

use nalgebra::{DMatrix, DVector};
use physskin_geom::{BakedObject, CubaturePoint, SurfaceBinding};
use rand::{Rng, SeedableRng};

use crate::effect::{EffectTerms, StepContext};
use crate::{Body, ClampRamp, ClampSpec, Effect, Gravity, Material, Motion, PinRegion, Real};
use crate::{Subspace, clamp_basis};

/// A small synthetic bake: K = 3 smooth columns (+ rigid) on a grid in a 0.4 m cube.
pub fn toy_bake() -> BakedObject {
    let k = 4;
    let field = |x: &[f64; 3]| -> (Vec<f64>, Vec<[f64; 3]>) {
        // The rigid (constant) column comes last, as in a real bake.
        let w = vec![x[0] + 0.3 * x[1], x[1] * x[1] - 0.2 * x[2], (2.0 * x[2]).sin(), 0.5];
        let g = vec![
            [1.0, 0.3, 0.0],
            [0.0, 2.0 * x[1], -0.2],
            [0.0, 0.0, 2.0 * (2.0 * x[2]).cos()],
            [0.0; 3],
        ];
        (w, g)
    };
    let mut cubature = Vec::new();
    for i in 0..5 {
        for j in 0..5 {
            for l in 0..5 {
                let x = [0.1 * i as f64 - 0.2, 0.1 * j as f64 - 0.2, 0.1 * l as f64 - 0.2];
                let (w, g) = field(&x);
                cubature.push(CubaturePoint {
                    rest: x,
                    volume: 0.001,
                    weights: w,
                    weight_gradients: g,
                });
            }
        }
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let rest: Vec<[f64; 3]> =
        (0..40).map(|_| std::array::from_fn(|_| rng.random_range(-0.2..0.2))).collect();
    let weights = rest.iter().flat_map(|x| field(x).0).collect();
    BakedObject {
        columns: k,
        cubature,
        surface: SurfaceBinding {
            rest,
            faces: vec![[0, 1, 2]],
            weights,
            weight_gradients: Vec::new(),
        },
        contact_vertices: (0..40).collect(),
    }
}

/// The toy material: Young's modulus `youngs_modulus` (Pa), ν = 0.4, ρ = 1000 kg/m³.
pub fn toy_material(youngs_modulus: Real) -> Material {
    Material { youngs_modulus, poisson_ratio: 0.4, density: 1000.0 }
}

/// A stable Neo-Hookean body named "toy" on `baked` with [`toy_material`].
pub fn body_of(baked: &BakedObject, youngs_modulus: Real) -> Body {
    let mat = toy_material(youngs_modulus);
    Body::new("toy", Subspace::new(baked, mat.density), mat.stable_neohookean())
}

/// The toy body at E = 1e5 Pa, at rest, with no effects.
pub fn toy_body() -> Body {
    body_of(&toy_bake(), 1e5)
}

/// Earth gravity along −y.
pub fn gravity() -> Box<dyn Effect> {
    Box::new(Gravity { acceleration: [0.0, -9.81, 0.0] })
}

/// The toy body with `region` clamped (built into the basis) to `motion`.
pub fn clamped_toy(name: &str, region: PinRegion, motion: Motion, youngs_modulus: Real) -> Body {
    let spec = ClampSpec { name: name.into(), region, motion };
    let (baked, clamps) = clamp_basis(&toy_bake(), &[spec], &ClampRamp::default()).unwrap();
    body_of(&baked, youngs_modulus).with_clamps(clamps)
}

/// The time step of [`ToyStep::ctx`], s.
pub const TOY_DT: Real = 0.01;

/// One step of the toy body as an effect sees it: its subspace, the z to evaluate at and
/// the step's start state (z_n, ż_n).
pub struct ToyStep {
    /// The toy bake's subspace (ρ = 1000 kg/m³).
    pub space: Subspace,
    /// Where the effect is evaluated.
    pub z: DVector<Real>,
    /// z at the start of the step.
    pub z0: DVector<Real>,
    /// ż at the start of the step.
    pub v0: DVector<Real>,
}

impl ToyStep {
    /// A random z (seeded) and a start state a little different from it.
    pub fn random(seed: u64) -> ToyStep {
        let space = Subspace::new(&toy_bake(), 1000.0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let z = DVector::from_fn(space.dim(), |_, _| rng.random_range(-0.1..0.1));
        let z0 = &z + DVector::from_fn(space.dim(), |_, _| rng.random_range(-0.02..0.02));
        let v0 = DVector::from_fn(space.dim(), |_, _| rng.random_range(-0.5..0.5));
        ToyStep { space, z, z0, v0 }
    }

    /// Everything at rest: z, z_n and ż_n zero.
    pub fn at_rest() -> ToyStep {
        let space = Subspace::new(&toy_bake(), 1000.0);
        let zero = DVector::zeros(space.dim());
        ToyStep { space, z: zero.clone(), z0: zero.clone(), v0: zero }
    }

    /// The context of a step of [`TOY_DT`] ending at `time` (s) from (z0, v0).
    pub fn ctx(&self, time: Real) -> StepContext<'_> {
        StepContext {
            space: &self.space,
            z_start: &self.z0,
            zdot_start: &self.v0,
            dt: TOY_DT,
            time,
        }
    }
}

/// Checks an effect's gradient and Hessian against central differences of its energy.
/// `hessian_exact`: false for Gauss–Newton Hessians (only checked to be PSD then).
pub fn check_effect(
    effect: &dyn Effect,
    ctx: &StepContext<'_>,
    z: &DVector<Real>,
    hessian_exact: bool,
) {
    let s = ctx.space;
    let mut g = DVector::zeros(s.dim());
    let mut h = DMatrix::zeros(s.dim(), s.dim());
    effect.evaluate(ctx, z, &mut EffectTerms::new(Some(&mut g), Some(&mut h)));
    let eps = 1e-6;
    let scale = g.amax().max(1e-12);
    let hscale = h.amax().max(1e-12);
    for i in 0..s.dim() {
        let (mut zp, mut zm) = (z.clone(), z.clone());
        zp[i] += eps;
        zm[i] -= eps;
        let ep = effect.evaluate(ctx, &zp, &mut EffectTerms::none());
        let em = effect.evaluate(ctx, &zm, &mut EffectTerms::none());
        let d = (ep - em) / (2.0 * eps);
        assert!(
            (d - g[i]).abs() < 1e-5 * scale,
            "{}: dE/dz[{i}] {} vs fd {d}",
            effect.name(),
            g[i]
        );
        if hessian_exact {
            let mut gp = DVector::zeros(s.dim());
            let mut gm = DVector::zeros(s.dim());
            effect.evaluate(ctx, &zp, &mut EffectTerms::new(Some(&mut gp), None));
            effect.evaluate(ctx, &zm, &mut EffectTerms::new(Some(&mut gm), None));
            for j in 0..s.dim() {
                let d = (gp[j] - gm[j]) / (2.0 * eps);
                assert!(
                    (d - h[(j, i)]).abs() < 1e-4 * hscale,
                    "{}: H[{j},{i}] {} vs fd {d}",
                    effect.name(),
                    h[(j, i)]
                );
            }
        }
    }
    let sym = (&h - h.transpose()).amax();
    assert!(sym <= 1e-9 * hscale, "{}: Hessian not symmetric ({sym})", effect.name());
    let min_eig = h.symmetric_eigenvalues().min();
    assert!(min_eig >= -1e-8 * hscale, "{}: Hessian not PSD ({min_eig})", effect.name());
}

/// Asserts that the gradients `eval` returns at `x` match central differences (step 1e-6)
/// of its values, column by column, to `tolerance` × (1 + |difference|).
pub fn assert_gradients_match(
    eval: impl Fn([Real; 3]) -> (Vec<Real>, Vec<[Real; 3]>),
    x: [Real; 3],
    tolerance: Real,
) {
    let (_, grads) = eval(x);
    for d in 0..3 {
        let (mut xp, mut xm) = (x, x);
        xp[d] += 1e-6;
        xm[d] -= 1e-6;
        let (wp, wm) = (eval(xp).0, eval(xm).0);
        for (i, gi) in grads.iter().enumerate() {
            let fd = (wp[i] - wm[i]) / 2e-6;
            assert!(
                (fd - gi[d]).abs() < tolerance * (1.0 + fd.abs()),
                "at {x:?} column {i} ∂{d}: {fd} vs {}",
                gi[d]
            );
        }
    }
}
