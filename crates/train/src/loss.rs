//! The self-supervised losses (PAPER.md §3). F is linear in z, so W and ∇W come from one
//! network evaluation at N points and their 6 finite-difference neighbours, and F for all
//! B transforms is a single matmul: F_bn = I + Zmat_b A_n with
//! A_n = W(X_n) ⊗ [I₃; 0] + ∇W(X_n) ⊗ [X_n; 1] (4K × 3, K = m + rigid).

use burn::prelude::*;
use burn::tensor::TensorData;
use physskin_model::{
    SkinningDecoder, append_rigid_column, column_norms, orthonormalizing_transform,
};

use physskin_sim::SpectralFields;

use crate::material::{DeformationGradients, linear_elastic_energy, neohookean_energy};
use crate::modal_loss::prefix_modal_loss;
use crate::{LossConfig, LossTerm};

/// Loss points and their finite-difference neighbours on a device.
#[derive(Debug, Clone)]
pub struct LossPoints {
    /// `[7N, 3]`: the N centres, then the blocks +δe_x, −δe_x, +δe_y, −δe_y, +δe_z, −δe_z.
    pub probe: Tensor<2>,
    /// N.
    pub n: usize,
    /// δ, normalised units.
    pub fd_step: f64,
    /// Fixed columns at every probe, `[7N, F]` (no gradient): the shape's spectral fields,
    /// which L_modal puts in its subspace ([`LossPoints::with_fields`]).
    pub fixed: Option<Tensor<2>>,
}

impl LossPoints {
    /// Builds the probe set for `points` (normalised frame).
    pub fn new(points: &[[f32; 3]], fd_step: f64, device: &Device) -> Self {
        Self::with_fields(points, fd_step, None, device)
    }

    /// The probe set for `points` with `fields` at every probe as fixed columns, each
    /// scaled by the rigid column's value (the fields have unit mean square, so the columns
    /// have about unit norm over the N centres, as the rigid one has). The fields are
    /// evaluated at the host's probe coordinates, the ones the tensor is made from.
    pub fn with_fields(
        points: &[[f32; 3]],
        fd_step: f64,
        fields: Option<&SpectralFields>,
        device: &Device,
    ) -> Self {
        let n = points.len();
        let mut data = Vec::with_capacity(7 * n * 3);
        data.extend(points.iter().flatten());
        for axis in 0..3 {
            for sign in [1.0f32, -1.0] {
                for p in points {
                    let mut q = *p;
                    q[axis] += sign * fd_step as f32;
                    data.extend(q);
                }
            }
        }
        let fixed = fields.filter(|f| f.count() > 0).map(|f| {
            let probes: Vec<[f64; 3]> =
                data.chunks_exact(3).map(|c| [c[0] as f64, c[1] as f64, c[2] as f64]).collect();
            let scale = rigid_value(n);
            let values: Vec<f32> =
                f.values_at(&probes).into_iter().map(|v| (v * scale) as f32).collect();
            Tensor::from_data(TensorData::new(values, [7 * n, f.count()]), device)
        });
        LossPoints {
            probe: Tensor::from_data(TensorData::new(data, [7 * n, 3]), device),
            n,
            fd_step,
            fixed,
        }
    }

    /// The centres, `[N, 3]`.
    pub fn centers(&self) -> Tensor<2> {
        self.probe.clone().narrow(0, 0, self.n)
    }
}

/// How the raw network columns become the W the losses see (and the runtime bakes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Columns {
    /// As the network gives them (the "w/o normalisation" ablation).
    Raw,
    /// Each divided by its ℓ2 norm over the N centres (PAPER.md §2).
    Normalized,
    /// Mixed by the upper-triangular map that makes them orthonormal over the N centres
    /// ([`orthonormalizing_transform`]); the same span as the raw columns.
    Orthonormalized,
}

impl Columns {
    /// What `[loss]` asks of W for the elastic and smoothness losses.
    pub fn of(loss: &LossConfig) -> Columns {
        match (loss.normalize_columns, loss.orthonormalize_columns) {
            (_, true) => Columns::Orthonormalized,
            (true, false) => Columns::Normalized,
            (false, false) => Columns::Raw,
        }
    }

    /// What L_orth measures: orthonormalised columns would make it zero, so it then
    /// measures the normalised columns Gram–Schmidt starts from (their conditioning).
    fn for_orthogonality(loss: &LossConfig) -> Columns {
        match Columns::of(loss) {
            Columns::Orthonormalized => Columns::Normalized,
            c => c,
        }
    }
}

/// Learned weights at the probe set: `[7N, m]` (the first `prefix` columns only, when
/// given: a nested step), mapped by `columns` with the map taken over the N centres (the
/// same map for the neighbours, so ∇W is the gradient of the mapped field).
pub(crate) fn probe_weights(
    decoder: &SkinningDecoder,
    latents: Tensor<3>,
    probe: Tensor<2>,
    n: usize,
    columns: Columns,
    prefix: Option<usize>,
) -> Tensor<2> {
    let raw = decoder.forward(latents, probe);
    let raw = match prefix {
        Some(k) => raw.narrow(1, 0, k),
        None => raw,
    };
    match columns {
        Columns::Raw => raw,
        Columns::Normalized => {
            let norms = column_norms(raw.clone().narrow(0, 0, n));
            raw / norms
        }
        Columns::Orthonormalized => {
            let t = orthonormalizing_transform(raw.clone().narrow(0, 0, n));
            raw.matmul(t)
        }
    }
}

/// The value of the rigid column over N loss points (PAPER.md §1).
pub(crate) fn rigid_value(n: usize) -> f64 {
    1.0 / (n as f64).sqrt()
}

/// A_n for the N centres, `[N, 4K, 3]`.
fn affine_jacobians(w: Tensor<2>, grads: [Tensor<2>; 3], centers: Tensor<2>) -> Tensor<3> {
    let [n, k] = w.dims();
    let device = w.device();
    let xh = Tensor::cat(vec![centers, Tensor::ones([n, 1], &device)], 1).unsqueeze_dim::<3>(1); // [N,1,4]
    let w3 = w.unsqueeze_dim::<3>(2); // [N,K,1]
    let columns: Vec<Tensor<2>> = grads
        .into_iter()
        .enumerate()
        .map(|(s, g)| {
            let mut e = [0.0f32; 4];
            e[s] = 1.0;
            let e = Tensor::<1>::from_data(TensorData::new(e.to_vec(), [4]), &device)
                .reshape([1, 1, 4]);
            (w3.clone() * e + g.unsqueeze_dim::<3>(2) * xh.clone()).reshape([n, 4 * k])
        })
        .collect();
    Tensor::stack(columns, 2)
}

/// F_bn = I + Zmat_b A_n for every transform and centre.
///
/// # Shapes
/// - latents: `[1, K, width]` (frozen encoder output)
/// - z: `[3B, 4K]`, row `3b + r` is row r of transform b's Zmat, column `4i + c`
/// - output: `[B, 3, N, 3]`, F[b, r, n, s]
pub fn deformation_gradients(
    decoder: &SkinningDecoder,
    latents: Tensor<3>,
    points: &LossPoints,
    z: Tensor<2>,
    columns: Columns,
) -> Tensor<4> {
    prefix_deformation_gradients(decoder, latents, points, z, columns, None)
}

/// [`deformation_gradients`] of the subspace of the first `prefix` learned columns and the
/// rigid one (z: `[3B, 4(prefix + 1)]`); `None`: all of them.
pub fn prefix_deformation_gradients(
    decoder: &SkinningDecoder,
    latents: Tensor<3>,
    points: &LossPoints,
    z: Tensor<2>,
    columns: Columns,
    prefix: Option<usize>,
) -> Tensor<4> {
    let n = points.n;
    let w = probe_weights(decoder, latents, points.probe.clone(), n, columns, prefix);
    let (_, a) = centre_maps(w, points); // [N, 4K, 3]
    let [_, k4, _] = a.dims();
    let [rows, _] = z.dims();
    let b = rows / 3;
    let a2 = a.swap_dims(0, 1).reshape([k4, 3 * n]);
    let identity = identity_brns(&z.device());
    z.matmul(a2).reshape([b, 3, n, 3]) + identity
}

/// From a subspace's column values at the probe set (`w`: `[7N, m]`, the centres, then the
/// − and + probes of each axis), its weights at the N centres with the rigid column
/// appended (`[N, K]`) and A_n (`[N, 4K, 3]`), ∇W by central differences (the rigid
/// column's is 0).
pub(crate) fn centre_maps(w: Tensor<2>, points: &LossPoints) -> (Tensor<2>, Tensor<3>) {
    let n = points.n;
    let block = |i: usize| w.clone().narrow(0, i * n, n);
    let inv = 1.0 / (2.0 * points.fd_step);
    let zero = |t: Tensor<2>| append_rigid_column(t, 0.0);
    let grads =
        [0, 1, 2].map(|axis| zero((block(1 + 2 * axis) - block(2 + 2 * axis)).mul_scalar(inv)));
    let wk = append_rigid_column(block(0), rigid_value(n));
    let a = affine_jacobians(wk.clone(), grads, points.centers());
    (wk, a)
}

/// The 3 × 3 identity as `[1, 3, 1, 3]`, broadcast over gradients `[B, 3, N, 3]`.
pub(crate) fn identity_brns(device: &Device) -> Tensor<4> {
    Tensor::<1>::from_data(
        TensorData::new(vec![1.0f32, 0., 0., 0., 1., 0., 0., 0., 1.], [9]),
        device,
    )
    .reshape([1, 3, 1, 3])
}

/// The Lamé parameters (μ, λ) of `[loss]`'s material.
pub(crate) fn lame(loss: &LossConfig) -> (f64, f64) {
    let (e, nu) = (loss.youngs_modulus, loss.poisson_ratio);
    (e / (2.0 * (1.0 + nu)), e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)))
}

/// L_pot = w · (V/N) · Σ_{b,n} ψ(F_bn), ψ = (1 − t) ψ_LE + t ψ_NH (PAPER.md §3).
///
/// # Shapes
/// - latents: `[1, K, width]` (frozen encoder output)
/// - z: `[3B, 4K]`, row `3b + r` is row r of transform b's Zmat
/// - output: `[1]`
pub fn elastic_loss(
    decoder: &SkinningDecoder,
    latents: Tensor<3>,
    points: &LossPoints,
    z: Tensor<2>,
    loss: &LossConfig,
    blend: f64,
) -> Tensor<1> {
    prefix_elastic_loss(decoder, latents, points, z, loss, blend, None)
}

/// [`elastic_loss`] in the subspace of the first `prefix` learned columns and the rigid
/// one (z: `[3B, 4(prefix + 1)]`); `None`: all of them.
pub fn prefix_elastic_loss(
    decoder: &SkinningDecoder,
    latents: Tensor<3>,
    points: &LossPoints,
    z: Tensor<2>,
    loss: &LossConfig,
    blend: f64,
    prefix: Option<usize>,
) -> Tensor<1> {
    let n = points.n;
    let f = prefix_deformation_gradients(decoder, latents, points, z, Columns::of(loss), prefix);
    let g = DeformationGradients::from_brns(f);
    let (mu, lambda) = lame(loss);
    let psi = if blend <= 0.0 {
        linear_elastic_energy(&g, mu, lambda)
    } else if blend >= 1.0 {
        neohookean_energy(&g, mu, lambda)
    } else {
        linear_elastic_energy(&g, mu, lambda).mul_scalar(1.0 - blend)
            + neohookean_energy(&g, mu, lambda).mul_scalar(blend)
    };
    psi.sum().mul_scalar(loss.elastic_weight * loss.volume / n as f64)
}

/// L_orth = w · mean((ŴᵀŴ − I)²) over the m learned columns at the N centres (rigid column
/// excluded), PAPER.md §3.
///
/// # Shapes
/// - latents: `[1, K, width]` (frozen encoder output), output: `[1]`
pub fn orthogonality_loss(
    decoder: &SkinningDecoder,
    latents: Tensor<3>,
    points: &LossPoints,
    loss: &LossConfig,
) -> Tensor<1> {
    prefix_orthogonality_loss(decoder, latents, points, loss, None)
}

/// [`orthogonality_loss`] over the first `prefix` learned columns; `None`: all of them.
pub fn prefix_orthogonality_loss(
    decoder: &SkinningDecoder,
    latents: Tensor<3>,
    points: &LossPoints,
    loss: &LossConfig,
    prefix: Option<usize>,
) -> Tensor<1> {
    let (n, columns) = (points.n, Columns::for_orthogonality(loss));
    let w = probe_weights(decoder, latents, points.centers(), n, columns, prefix);
    let [_, m] = w.dims();
    let gram = w.clone().transpose().matmul(w);
    let eye = Tensor::<2>::eye(m, &gram.device());
    (gram - eye).powi_scalar(2).mean().mul_scalar(loss.orthogonality_weight)
}

/// L_smooth = w · mean_n Σ_i ‖∇_X W_i(X_n)‖² over the m learned (normalised) columns, ∇ by
/// the same central differences as F (PAPER.md §3).
///
/// # Shapes
/// - latents: `[1, K, width]` (frozen encoder output), output: `[1]`
pub fn smoothness_loss(
    decoder: &SkinningDecoder,
    latents: Tensor<3>,
    points: &LossPoints,
    loss: &LossConfig,
) -> Tensor<1> {
    prefix_smoothness_loss(decoder, latents, points, loss, None)
}

/// [`smoothness_loss`] over the first `prefix` learned columns; `None`: all of them.
pub fn prefix_smoothness_loss(
    decoder: &SkinningDecoder,
    latents: Tensor<3>,
    points: &LossPoints,
    loss: &LossConfig,
    prefix: Option<usize>,
) -> Tensor<1> {
    let n = points.n;
    let probe = points.probe.clone();
    let w = probe_weights(decoder, latents, probe, n, Columns::of(loss), prefix);
    let block = |i: usize| w.clone().narrow(0, i * n, n);
    let inv = 1.0 / (2.0 * points.fd_step);
    let squared: Vec<Tensor<2>> = (0..3)
        .map(|axis| (block(1 + 2 * axis) - block(2 + 2 * axis)).mul_scalar(inv).powi_scalar(2))
        .collect();
    let total = squared.into_iter().reduce(|a, b| a + b).expect("three axes");
    total.sum().mul_scalar(loss.smoothness_weight / n as f64)
}

/// What one loss evaluation reads besides the model and the `[loss]` constants (STYLE.md
/// habit 2): a step's draw, or a validation shape's fixed one.
pub(crate) struct LossInput {
    /// The shape's latents, 1 × L × C.
    pub latents: Tensor<3>,
    /// The loss points (with their finite-difference probes).
    pub points: LossPoints,
    /// L_modal's volume points (`TrainingShape::draw_volume_points`); `None` when it is off.
    pub volume_points: Option<LossPoints>,
    /// The random subspace transforms, 3B × 4(m + 1) (the elastic loss only).
    pub z: Tensor<2>,
    /// The LE → NH blend t of the elastic loss.
    pub blend: f64,
    /// A nested step's prefix: the losses of the subspace of the first k learned columns
    /// (and the rigid one) alone; `None`: all m.
    pub prefix: Option<usize>,
}

/// One loss term's value on the autodiff graph: the loss `term` of `model` on `input`.
/// The training step and the validation pass both compute their losses through this.
pub(crate) fn loss_term(
    term: LossTerm,
    model: &SkinningDecoder,
    input: &LossInput,
    loss: &LossConfig,
) -> Tensor<1> {
    let (latents, points, prefix) = (input.latents.clone(), &input.points, input.prefix);
    match term {
        LossTerm::Elastic => {
            let z = match prefix {
                Some(k) => prefix_transforms(input.z.clone(), k),
                None => input.z.clone(),
            };
            prefix_elastic_loss(model, latents, points, z, loss, input.blend, prefix)
        }
        LossTerm::Orthogonality => prefix_orthogonality_loss(model, latents, points, loss, prefix),
        LossTerm::Smoothness => prefix_smoothness_loss(model, latents, points, loss, prefix),
        LossTerm::Modal => {
            let volume = input.volume_points.as_ref().unwrap_or(points);
            prefix_modal_loss(model, latents, volume, loss, prefix)
        }
    }
}

/// The transforms of the first `k` learned columns and the rigid one (the last 4 columns)
/// of transforms `z` (`[3B, 4(m + 1)]` → `[3B, 4(k + 1)]`).
fn prefix_transforms(z: Tensor<2>, k: usize) -> Tensor<2> {
    let [_, k4] = z.dims();
    Tensor::cat(vec![z.clone().narrow(1, 0, 4 * k), z.narrow(1, k4 - 4, 4)], 1)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use physskin_model::{EncoderInput, SkinningField, SkinningFieldConfig};

    /// A randomly initialised field and its latents of a fixed pseudo-random surface.
    pub(crate) fn field_and_latents(
        cfg: &SkinningFieldConfig,
        device: &Device,
    ) -> (SkinningField, Tensor<3>) {
        let field = SkinningField::init(cfg, device);
        let surface: Vec<f32> =
            (0..40 * 6).map(|i| ((i * 7919) % 113) as f32 / 113.0 - 0.5).collect();
        let input = EncoderInput {
            surface: Tensor::from_data(TensorData::new(surface, [40, 6]), device),
            fps_indices: None,
        };
        let latents = field.encode(input);
        (field, latents)
    }

    /// [`field_and_latents`] of the tiny preset with `handles` learned columns, after
    /// seeding `device` with `seed`.
    pub(crate) fn tiny_field(
        handles: usize,
        seed: u64,
        device: &Device,
    ) -> (SkinningField, Tensor<3>) {
        device.seed(seed);
        let mut cfg = SkinningFieldConfig::tiny();
        cfg.decoder.handles = handles;
        field_and_latents(&cfg, device)
    }

    fn to_vec(t: Tensor<2>) -> Vec<f64> {
        t.into_data()
            .convert::<f32>()
            .try_into_vec::<f32>()
            .unwrap()
            .into_iter()
            .map(f64::from)
            .collect()
    }

    /// Orthonormalised columns span what the normalised ones do: F at transforms z equals
    /// F of the normalised columns at z' with Z'_i = Σ_j T_ij Z_j (T the host's map over the
    /// same centres), and the orthonormalised W's Gram over the centres is I.
    #[test]
    fn orthonormalised_columns_move_the_shape_as_the_normalised_ones_do() {
        let device = physskin_testkit::test_device();
        let (field, code) = tiny_field(3, 5, &device);
        let pts = [
            [0.1f32, 0.2, -0.3],
            [-0.5, 0.4, 0.0],
            [0.3, -0.1, 0.6],
            [0.2, -0.4, 0.1],
            [0.0, 0.5, 0.5],
        ];
        let lp = LossPoints::new(&pts, 1e-3, &device);
        let (m, b, n) = (3, 2, pts.len());
        let decoder = &field.decoder;
        let normalised = to_vec(probe_weights(
            decoder,
            code.clone(),
            lp.centers(),
            n,
            Columns::Normalized,
            None,
        ));
        let ortho = to_vec(probe_weights(
            decoder,
            code.clone(),
            lp.centers(),
            n,
            Columns::Orthonormalized,
            None,
        ));
        for a in 0..m {
            for c in 0..m {
                let g: f64 = (0..n).map(|p| ortho[p * m + a] * ortho[p * m + c]).sum();
                assert!((g - f64::from(u8::from(a == c))).abs() < 1e-4, "Gram[{a}][{c}] = {g}");
            }
        }
        let t = physskin_model::orthonormalizing_map(&normalised, m, 1.0).unwrap();
        let k4 = 4 * (m + 1);
        let zv: Vec<f32> = (0..3 * b * k4).map(|i| ((i * 37 % 17) as f32 - 8.0) / 40.0).collect();
        let mapped: Vec<f32> = (0..3 * b * k4)
            .map(|e| {
                let (row, col) = (e / k4, e % k4);
                let (i, c) = (col / 4, col % 4);
                if i == m {
                    return zv[e];
                }
                (0..m).map(|j| t[i * m + j] as f32 * zv[row * k4 + 4 * j + c]).sum()
            })
            .collect();
        let z = |v: Vec<f32>| Tensor::<2>::from_data(TensorData::new(v, [3 * b, k4]), &device);
        let f_ortho =
            deformation_gradients(decoder, code.clone(), &lp, z(zv), Columns::Orthonormalized);
        let f_norm = deformation_gradients(decoder, code, &lp, z(mapped), Columns::Normalized);
        let (a, c) = (to_vec(f_ortho.reshape([-1, 3])), to_vec(f_norm.reshape([-1, 3])));
        for (x, y) in a.iter().zip(&c) {
            assert!((x - y).abs() < 1e-4 * (1.0 + y.abs()), "F {x} vs {y}");
        }
    }

    /// F from the A_n assembly must equal central differences of φ(X, z) itself.
    #[test]
    fn deformation_gradient_equals_finite_differences_of_phi() {
        let device = physskin_testkit::test_device();
        device.seed(11);
        // Low frequencies keep the O(h²) error of both difference schemes far below the tolerance.
        let mut cfg = SkinningFieldConfig::tiny();
        cfg.decoder.handles = 3;
        cfg.decoder.fourier_frequencies = 2;
        let (field, code) = field_and_latents(&cfg, &device);
        let pts = [[0.1f32, 0.2, -0.3], [-0.5, 0.4, 0.0], [0.3, -0.1, 0.6], [0.0, 0.0, 0.0]];
        let lp = LossPoints::new(&pts, 1e-7f64.sqrt(), &device);
        let (k, b) = (cfg.decoder.handles + 1, 2);
        let zv: Vec<f32> =
            (0..3 * b * 4 * k).map(|i| (((i * 37) % 17) as f32 / 17.0 - 0.5) * 0.4).collect();
        let z = Tensor::<2>::from_data(TensorData::new(zv.clone(), [3 * b, 4 * k]), &device);
        let f = deformation_gradients(&field.decoder, code.clone(), &lp, z, Columns::Normalized);
        let fv: Vec<f64> = f
            .reshape([b * 3, lp.n * 3])
            .into_data()
            .convert::<f32>()
            .try_into_vec::<f32>()
            .unwrap()
            .into_iter()
            .map(f64::from)
            .collect();
        // φ on the host from network weights normalised by the same norms (over the centres).
        let norms = to_vec(column_norms(field.decode(code.clone(), lp.centers())));
        let rigid = rigid_value(lp.n);
        let phi = |x: [f64; 3], bi: usize| -> [f64; 3] {
            let t = Tensor::<2>::from_data(
                TensorData::new(x.map(|v| v as f32).to_vec(), [1, 3]),
                &device,
            );
            let mut w = to_vec(field.decode(code.clone(), t));
            w.iter_mut().zip(&norms).for_each(|(a, n)| *a /= n);
            w.push(rigid);
            std::array::from_fn(|r| {
                let row = &zv[(bi * 3 + r) * 4 * k..(bi * 3 + r + 1) * 4 * k];
                x[r] + (0..k)
                    .map(|i| {
                        w[i] * (0..4)
                            .map(|c| row[4 * i + c] as f64 * if c < 3 { x[c] } else { 1.0 })
                            .sum::<f64>()
                    })
                    .sum::<f64>()
            })
        };
        let h = 2e-3;
        for (n, p) in pts.iter().enumerate() {
            let p = p.map(f64::from);
            for bi in 0..b {
                for s in 0..3 {
                    let (mut xp, mut xm) = (p, p);
                    xp[s] += h;
                    xm[s] -= h;
                    let (a, c) = (phi(xp, bi), phi(xm, bi));
                    for r in 0..3 {
                        let fd = (a[r] - c[r]) / (2.0 * h);
                        let got = fv[(bi * 3 + r) * lp.n * 3 + n * 3 + s];
                        assert!(
                            (fd - got).abs() < 2e-3 * (1.0 + fd.abs()),
                            "F[b{bi}][{r}][n{n}][{s}] = {got}, fd {fd}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn rest_transforms_have_zero_energy_and_random_ones_positive() {
        let device = physskin_testkit::test_device();
        let (field, code) = tiny_field(2, 3, &device);
        let lp = LossPoints::new(&[[0.1, 0.2, 0.3], [0.4, -0.2, 0.0]], 3e-4, &device);
        let k4 = 4 * 3;
        let loss = LossConfig::default();
        for blend in [0.0, 0.5, 1.0] {
            let zero = Tensor::<2>::zeros([6, k4], &device);
            let e0 = elastic_loss(&field.decoder, code.clone(), &lp, zero, &loss, blend)
                .into_scalar::<f32>();
            assert!(e0.abs() < 1e-3, "rest energy {e0} at blend {blend}");
            let z = Tensor::<2>::from_data(
                TensorData::new(
                    (0..6 * k4).map(|i| (i as f32 * 0.7).sin() * 0.2).collect::<Vec<f32>>(),
                    [6, k4],
                ),
                &device,
            );
            let e = elastic_loss(&field.decoder, code.clone(), &lp, z, &loss, blend)
                .into_scalar::<f32>();
            assert!(e > 0.0 && e.is_finite(), "energy {e} at blend {blend}");
        }
    }

    /// The smoothness loss equals Σ_i |∇W_i|² from central differences of the network's
    /// normalised W taken on the host, averaged over the points.
    /// A nested step's losses are those of the first k columns alone: the elastic loss
    /// equals the full one with the transforms of the other columns zero (F only sees the
    /// columns a transform moves), and orthogonality and smoothness are those of the
    /// k × k block and the k columns, computed on the host from the full W.
    #[test]
    fn a_prefix_trains_the_subspace_of_its_first_columns() {
        let device = physskin_testkit::test_device();
        let (field, code) = tiny_field(5, 8, &device);
        let pts = [[0.1f32, 0.2, -0.3], [-0.5, 0.4, 0.0], [0.3, -0.1, 0.6], [0.2, 0.2, 0.2]];
        let lp = LossPoints::new(&pts, 1e-3, &device);
        let loss = LossConfig::default();
        let (m, k, b) = (5, 2, 3);
        let zv: Vec<f32> =
            (0..3 * b * 4 * (m + 1)).map(|i| ((i * 37 % 17) as f32 - 8.0) / 40.0).collect();
        let full_z =
            Tensor::<2>::from_data(TensorData::new(zv.clone(), [3 * b, 4 * (m + 1)]), &device);
        // Zero the transforms of columns k..m; keep the first k and the rigid one.
        let masked: Vec<f32> = zv
            .iter()
            .enumerate()
            .map(|(i, &v)| {
                let column = (i % (4 * (m + 1))) / 4;
                if column < k || column == m { v } else { 0.0 }
            })
            .collect();
        let masked = Tensor::<2>::from_data(TensorData::new(masked, [3 * b, 4 * (m + 1)]), &device);
        let decoder = &field.decoder;
        let whole =
            elastic_loss(decoder, code.clone(), &lp, masked, &loss, 0.5).into_scalar::<f32>();
        let z = prefix_transforms(full_z, k);
        assert_eq!(z.dims(), [3 * b, 4 * (k + 1)]);
        let part = prefix_elastic_loss(decoder, code.clone(), &lp, z, &loss, 0.5, Some(k))
            .into_scalar::<f32>();
        assert!((whole - part).abs() <= 1e-5 * whole.abs(), "{whole} vs {part}");

        // The normalised W at the centres, on the host.
        let w = to_vec(probe_weights(
            decoder,
            code.clone(),
            lp.centers(),
            lp.n,
            Columns::Normalized,
            None,
        ));
        let n = pts.len();
        let mut want = 0.0;
        for a in 0..k {
            for c in 0..k {
                let g: f64 = (0..n).map(|p| w[p * m + a] * w[p * m + c]).sum();
                want += (g - if a == c { 1.0 } else { 0.0 }).powi(2);
            }
        }
        want *= loss.orthogonality_weight / (k * k) as f64;
        let got = prefix_orthogonality_loss(decoder, code.clone(), &lp, &loss, Some(k))
            .into_scalar::<f32>() as f64;
        assert!((got - want).abs() <= 1e-4 * want.abs().max(1e-6), "{got} vs {want}");
        // Smoothness is a sum over columns, so the prefix's is below the whole's.
        let all = smoothness_loss(decoder, code.clone(), &lp, &loss).into_scalar::<f32>();
        let some = prefix_smoothness_loss(decoder, code, &lp, &loss, Some(k)).into_scalar::<f32>();
        assert!(some > 0.0 && some < all, "{some} vs {all}");
    }

    #[test]
    fn smoothness_matches_host_finite_differences() {
        let device = physskin_testkit::test_device();
        device.seed(5);
        let mut cfg = SkinningFieldConfig::tiny();
        cfg.decoder.handles = 3;
        cfg.decoder.fourier_frequencies = 2;
        let (field, code) = field_and_latents(&cfg, &device);
        let pts = [[0.1f32, 0.2, -0.3], [-0.5, 0.4, 0.0], [0.3, -0.1, 0.6]];
        let lp = LossPoints::new(&pts, 1e-3, &device);
        let loss = LossConfig { smoothness_weight: 2.0, ..LossConfig::default() };
        let got =
            smoothness_loss(&field.decoder, code.clone(), &lp, &loss).into_scalar::<f32>() as f64;
        let norms = to_vec(column_norms(field.decode(code.clone(), lp.centers())));
        let w = |x: [f64; 3]| -> Vec<f64> {
            let t = Tensor::<2>::from_data(
                TensorData::new(x.map(|v| v as f32).to_vec(), [1, 3]),
                &device,
            );
            to_vec(field.decode(code.clone(), t)).iter().zip(&norms).map(|(a, n)| a / n).collect()
        };
        let h = 2e-3;
        let mut want = 0.0;
        for p in &pts {
            let p = p.map(f64::from);
            for s in 0..3 {
                let (mut a, mut b) = (p, p);
                a[s] += h;
                b[s] -= h;
                want +=
                    w(a).iter().zip(w(b)).map(|(x, y)| ((x - y) / (2.0 * h)).powi(2)).sum::<f64>();
            }
        }
        want *= 2.0 / pts.len() as f64;
        assert!(want > 0.0);
        assert!((got - want).abs() < 2e-2 * want, "loss {got}, host differences {want}");
    }
}
