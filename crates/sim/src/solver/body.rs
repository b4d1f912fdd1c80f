//! One simulated body: state, material, effects, and its elastic energy with gradient and
//! SPD-projected Hessian summed over cubature points in a fixed partition.

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use crate::effect::{BodyContact, contact_spacing};
use crate::{ContactLaw, Effect, NeoHookean, Real, Subspace, project_spd};

/// One simulated object: its subspace, material, state (z, ż) and its own effects.
#[derive(Debug)]
pub struct Body {
    /// Name used in reports.
    pub name: String,
    /// Precomputed kinematics.
    pub space: Subspace,
    /// Elastic model.
    pub material: NeoHookean,
    /// Per-cubature-point models where the material varies by region (else `material`).
    pub point_materials: Option<Vec<NeoHookean>>,
    /// Reduced coordinates z (layout: crate docs).
    pub z: DVector<Real>,
    /// Reduced velocity ż.
    pub zdot: DVector<Real>,
    /// The scene's effects acting on this body (each with its own lagged state).
    pub effects: Vec<Box<dyn Effect>>,
    /// Object–object contact, when the scene lists it.
    pub contact: Option<BodyContact>,
    /// Fast mode's factorised system matrix and when / for which step it was built.
    pub(super) fast_factor: Option<FastFactor>,
    /// Steps taken.
    pub(super) steps: usize,
}

/// Fast mode's system matrix M + h² (K + H_const) + εI, factorised once: K the elastic
/// Hessian at rest (or at the last refresh), H_const the Hessians of the effects whose
/// Hessian never changes (pins, damping; forces and gravity have none). Contacts are left
/// to the line search, so an iteration costs a gradient and a back-substitution.
#[derive(Debug, Clone)]
pub(super) struct FastFactor {
    pub(super) step: usize,
    pub(super) h: Real,
    pub(super) cholesky: nalgebra::linalg::Cholesky<Real, nalgebra::Dyn>,
}

/// Cubature points per partition of the elastic sums (fixed, for determinism).
const PARTITION: usize = 64;

impl Body {
    /// A body at rest in its rest shape, with no effects.
    pub fn new(name: impl Into<String>, space: Subspace, material: NeoHookean) -> Body {
        let d = space.dim();
        Body {
            name: name.into(),
            space,
            material,
            point_materials: None,
            z: DVector::zeros(d),
            zdot: DVector::zeros(d),
            effects: Vec::new(),
            contact: None,
            fast_factor: None,
            steps: 0,
        }
    }

    /// Adds an effect acting on this body.
    pub fn with_effect(mut self, e: Box<dyn Effect>) -> Body {
        self.effects.push(e);
        self
    }

    /// Turns on object–object contact for this body; `radius_scale` × its contact-point
    /// spacing is each point's contact radius.
    pub fn enable_contact(&mut self, law: ContactLaw, radius_scale: Real) {
        let spacing = contact_spacing(&self.space);
        self.contact = Some(BodyContact::new(law, spacing, radius_scale));
    }

    /// Gives the body a rigid velocity: `linear` (m/s) at `centre` (m) and `angular`
    /// (rad/s), through the rigid (last, constant) column.
    pub fn set_velocity(&mut self, linear: [Real; 3], angular: [Real; 3], centre: [Real; 3]) {
        let s = &self.space;
        let rigid = s.columns - 1;
        let w = s.q[4 * rigid + 3]; // the rigid column's constant value
        let (v, om, c) = (
            nalgebra::Vector3::from(linear),
            nalgebra::Vector3::from(angular),
            nalgebra::Vector3::from(centre),
        );
        // ẋ = v + ω × (X − c) = [ω]× X + (v − ω × c).
        let skew = om.cross_matrix();
        let offset = v - om.cross(&c);
        for r in 0..3 {
            for col in 0..3 {
                self.zdot[r * s.block() + 4 * rigid + col] = skew[(r, col)] / w;
            }
            self.zdot[r * s.block() + 4 * rigid + 3] = offset[r] / w;
        }
    }

    /// Gives the body a uniform velocity (m/s).
    pub fn set_linear_velocity(&mut self, v: [Real; 3]) {
        self.set_velocity(v, [0.0; 3], [0.0; 3]);
    }

    /// Elastic energy Σ_p v_p ψ(F_p) (J), with gradient and SPD-projected Hessian on request.
    pub fn elastic(
        &self,
        z: &DVector<Real>,
        gradient: bool,
        hessian: bool,
    ) -> (Real, Option<DVector<Real>>, Option<DMatrix<Real>>) {
        let s = &self.space;
        let (n4, dim) = (s.block(), s.dim());
        let np = s.rest.len();
        let parts: Vec<(Real, Vec<Real>, Vec<Real>)> = (0..np.div_ceil(PARTITION))
            .into_par_iter()
            .map(|part| {
                let mut e = 0.0;
                let mut g = if gradient { vec![0.0; dim] } else { Vec::new() };
                let mut h = if hessian { vec![0.0; dim * dim] } else { Vec::new() };
                for p in part * PARTITION..((part + 1) * PARTITION).min(np) {
                    self.add_point(
                        p,
                        z,
                        &mut e,
                        gradient.then_some(&mut g),
                        hessian.then_some(&mut h),
                    );
                }
                (e, g, h)
            })
            .collect();
        // Sum the partitions in order: the same bits whatever the thread count.
        let mut e = 0.0;
        let mut g = if gradient { vec![0.0; dim] } else { Vec::new() };
        let mut h = if hessian { vec![0.0; dim * dim] } else { Vec::new() };
        for (pe, pg, ph) in parts {
            e += pe;
            g.iter_mut().zip(&pg).for_each(|(a, b)| *a += b);
            h.iter_mut().zip(&ph).for_each(|(a, b)| *a += b);
        }
        let g = gradient.then(|| DVector::from_vec(g));
        let h = hessian.then(|| {
            // Only blocks r ≤ t were filled (row-major); mirror them.
            let mut m = DMatrix::from_row_slice(dim, dim, &h);
            for r in 0..3 {
                for t in 0..r {
                    let upper = m.view((t * n4, r * n4), (n4, n4)).transpose();
                    m.view_mut((r * n4, t * n4), (n4, n4)).copy_from(&upper);
                }
            }
            m
        });
        (e, g, h)
    }

    /// One cubature point's energy, gradient and upper-block Hessian, accumulated.
    fn add_point(
        &self,
        p: usize,
        z: &DVector<Real>,
        e: &mut Real,
        g: Option<&mut Vec<Real>>,
        h: Option<&mut Vec<Real>>,
    ) {
        let s = &self.space;
        let (n4, dim) = (s.block(), s.dim());
        let f = s.deformation_gradient(p, z);
        let v = s.volumes[p];
        let material = self.point_materials.as_ref().map_or(&self.material, |m| &m[p]);
        *e += v * material.energy(&f);
        let ap = &s.a[p * n4 * 3..(p + 1) * n4 * 3];
        if let Some(g) = g {
            let pk = material.stress(&f);
            for r in 0..3 {
                for a in 0..n4 {
                    let row = &ap[a * 3..a * 3 + 3];
                    g[r * n4 + a] +=
                        v * (pk[r][0] * row[0] + pk[r][1] * row[1] + pk[r][2] * row[2]);
                }
            }
        }
        if let Some(h) = h {
            let hp = project_spd(&material.hessian(&f));
            let mut ga = vec![0.0; n4 * 3];
            for r in 0..3 {
                for t in r..3 {
                    // G = A · H_rt (4K × 3), then block_rt += v · G Aᵀ.
                    for a in 0..n4 {
                        for u in 0..3 {
                            ga[a * 3 + u] = (0..3)
                                .map(|s_| ap[a * 3 + s_] * hp[3 * r + s_][3 * t + u])
                                .sum::<Real>()
                                * v;
                        }
                    }
                    for a in 0..n4 {
                        let row = (r * n4 + a) * dim + t * n4;
                        let gr = &ga[a * 3..a * 3 + 3];
                        for b in 0..n4 {
                            let ab = &ap[b * 3..b * 3 + 3];
                            h[row + b] += gr[0] * ab[0] + gr[1] * ab[1] + gr[2] * ab[2];
                        }
                    }
                }
            }
        }
    }

    /// Kinetic energy ½ żᵀ M ż, J.
    pub fn kinetic(&self) -> Real {
        0.5 * self.space.mass_inner(&self.zdot, &self.zdot)
    }

    /// Lowest coordinate of the surface along `axis`, m.
    pub fn surface_min(&self, axis: usize) -> Real {
        let mut x = Vec::new();
        self.space.surface_positions(&self.z, &mut x);
        x.iter().map(|p| p[axis]).fold(Real::INFINITY, Real::min)
    }

    /// World positions of the contact points at the current state.
    pub fn contact_positions(&self) -> Vec<nalgebra::Vector3<Real>> {
        (0..self.space.contact_rest.len())
            .map(|c| self.space.contact_position(c, &self.z))
            .collect()
    }
}
