use burn::prelude::*;

use crate::{EncoderInput, ShapeEncoder, SkinningDecoder, SkinningFieldConfig};

/// The whole skinning field W(X; shape) (PAPER.md §2): the frozen encoder and the decoder.
/// This is what an export holds and what the runtime loads.
#[derive(Module, Debug)]
pub struct SkinningField {
    /// Surface samples → shape latents.
    pub encoder: ShapeEncoder,
    /// (latents, X) → raw weights.
    pub decoder: SkinningDecoder,
}

impl SkinningField {
    /// Builds the field on `device` (any backend, with or without autodiff).
    pub fn init(config: &SkinningFieldConfig, device: &Device) -> Self {
        SkinningField {
            encoder: ShapeEncoder::init(&config.encoder, device),
            decoder: SkinningDecoder::init(&config.decoder, config.encoder.width, device),
        }
    }

    /// # Shapes
    /// - input.surface: `[S, 6]`; output: `[1, K, width]`
    pub fn encode(&self, input: EncoderInput) -> Tensor<3> {
        self.encoder.forward(input)
    }

    /// # Shapes
    /// - latents: `[1, K, width]`, points: `[N, 3]`; output: `[N, m]` raw signed weights
    pub fn decode(&self, latents: Tensor<3>, points: Tensor<2>) -> Tensor<2> {
        self.decoder.forward(latents, points)
    }
}

/// ℓ2 norm of each column over the rows (+1e-8), the on-the-fly normalisation of
/// PAPER.md §2.
///
/// # Shapes
/// - raw: `[N, m]`; output: `[1, m]`
pub fn column_norms(raw: Tensor<2>) -> Tensor<2> {
    raw.powi_scalar(2).sum_dim(0).sqrt().add_scalar(1e-8)
}

/// The upper-triangular T with (W T)ᵀ(W T) = I: classical Gram–Schmidt over the rows,
/// run twice (CGS2) so f32 keeps the result orthonormal to round-off. Column order is kept:
/// the first k columns of W T span what the first k of W do, so a nested model's prefixes
/// survive. A column with nothing left of it after the projections keeps a tiny norm
/// (+1e-8, as [`column_norms`]) instead of dividing by zero. Differentiable.
///
/// # Shapes
/// - raw: `[N, m]`; output: `[m, m]`
pub fn orthonormalizing_transform(raw: Tensor<2>) -> Tensor<2> {
    let [_, m] = raw.dims();
    let device = raw.device();
    let eye = Tensor::<2>::eye(m, &device);
    let (mut q, mut t): (Vec<Tensor<2>>, Vec<Tensor<2>>) = (Vec::new(), Vec::new());
    for i in 0..m {
        let mut v = raw.clone().narrow(1, i, 1);
        let mut ti = eye.clone().narrow(1, i, 1);
        if i > 0 {
            let (qs, ts) = (Tensor::cat(q.clone(), 1), Tensor::cat(t.clone(), 1));
            for _ in 0..2 {
                let c = qs.clone().transpose().matmul(v.clone()); // [i, 1]
                v = v - qs.clone().matmul(c.clone());
                ti = ti - ts.clone().matmul(c);
            }
        }
        let norm = v.clone().powi_scalar(2).sum().sqrt().add_scalar(1e-8).reshape([1, 1]);
        q.push(v / norm.clone());
        t.push(ti / norm);
    }
    Tensor::cat(t, 1)
}

/// Appends the constant rigid column (PAPER.md §1): `value` everywhere.
///
/// # Shapes
/// - weights: `[N, m]`; output: `[N, m + 1]`
pub fn append_rigid_column(weights: Tensor<2>, value: f64) -> Tensor<2> {
    let [n, _] = weights.dims();
    let device = weights.device();
    Tensor::cat(vec![weights, Tensor::full([n, 1], value, &device)], 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::TensorData;

    /// W T is orthonormal, T is upper-triangular (so each prefix keeps its span), and a
    /// nearly dependent pair of columns comes out orthonormal too.
    #[test]
    fn the_orthonormalizing_transform_keeps_prefixes_and_makes_columns_orthonormal() {
        let device = physskin_testkit::test_device();
        let (n, m) = (300, 5);
        let mut v: Vec<f32> =
            (0..n * m).map(|i| ((i * 7919 % 1013) as f32 / 506.5 - 1.0) + (i % m) as f32).collect();
        for r in 0..n {
            let noise = (r * 104_729 % 997) as f32 / 498.5 - 1.0;
            v[r * m + 4] = v[r * m + 3] + 3e-2 * noise; // κ of W ≈ 10², a collapsing pair
        }
        let w = tensor(v, n, m, &device);
        let t = orthonormalizing_transform(w.clone());
        let gram = values({
            let q = w.matmul(t.clone());
            q.clone().transpose().matmul(q)
        });
        for i in 0..m {
            for j in 0..m {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!(
                    (gram[i * m + j] - want).abs() < 1e-4,
                    "Gram[{i}][{j}] = {}",
                    gram[i * m + j]
                );
            }
        }
        let t = values(t);
        for i in 0..m {
            for j in 0..i {
                assert_eq!(t[i * m + j], 0.0, "T[{i}][{j}] below the diagonal");
            }
        }
    }

    fn surface(n: usize, device: &Device) -> Vec<f32> {
        let _ = device;
        (0..n * 6).map(|i| ((i * 7919) % 211) as f32 / 105.5 - 1.0).collect()
    }

    fn tensor(v: Vec<f32>, rows: usize, cols: usize, device: &Device) -> Tensor<2> {
        Tensor::from_data(TensorData::new(v, [rows, cols]), device)
    }

    fn values(t: Tensor<2>) -> Vec<f32> {
        t.into_data().convert::<f32>().try_into_vec::<f32>().unwrap()
    }

    /// Learned and FPS queries alike, with or without locality: permuting the surface samples leaves the latents
    /// unchanged up to f32 round-off (tolerance 1e-4 absolute).
    #[test]
    fn encoder_is_permutation_invariant() {
        let device = physskin_testkit::test_device();
        device.seed(1);
        let local = vec![0.2, 0.5, 1.0, 0.0];
        for (queries, locality) in [
            (crate::LatentQueries::Learned, vec![]),
            (crate::LatentQueries::Fps, vec![]),
            (crate::LatentQueries::Fps, local),
        ] {
            let mut cfg = SkinningFieldConfig::tiny().encoder;
            cfg.queries = queries;
            cfg.locality = locality;
            cfg.input_points = 64;
            cfg.latents = 16;
            let enc = ShapeEncoder::init(&cfg, &device);
            let rows: Vec<[f64; 6]> = surface(64, &device)
                .chunks(6)
                .map(|c| std::array::from_fn(|i| c[i] as f64))
                .collect();
            let mut shuffled = rows.clone();
            shuffled.reverse();
            shuffled.swap(3, 40);
            let latents = |rows: &[[f64; 6]]| {
                let samples = physskin_geom::ShapeSamples {
                    normalization: physskin_geom::Normalization { center: [0.0; 3], scale: 1.0 },
                    surface: physskin_geom::SurfaceSamples {
                        points: rows
                            .iter()
                            .map(|r| physskin_geom::Vec3::new(r[0], r[1], r[2]))
                            .collect(),
                        normals: rows
                            .iter()
                            .map(|r| physskin_geom::Vec3::new(r[3], r[4], r[5]))
                            .collect(),
                    },
                    sharp: Default::default(),
                    interior: Default::default(),
                };
                values(
                    enc.forward(EncoderInput::from_samples(&samples, &cfg, &device))
                        .reshape([cfg.latents, cfg.width]),
                )
            };
            let (a, b) = (latents(&rows), latents(&shuffled));
            let worst = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
            assert!(
                worst < 1e-4,
                "{queries:?} {:?}: permuting the input changed the latents by {worst}",
                cfg.locality
            );
        }
    }

    #[test]
    fn a_point_weight_does_not_depend_on_other_query_points() {
        let device = physskin_testkit::test_device();
        device.seed(2);
        let cfg = SkinningFieldConfig::tiny();
        let field = SkinningField::init(&cfg, &device);
        let lat = field.encode(EncoderInput {
            surface: tensor(surface(64, &device), 64, 6, &device),
            fps_indices: None,
        });
        let one = values(field.decode(lat.clone(), tensor(vec![0.1, -0.2, 0.3], 1, 3, &device)));
        let many: Vec<f32> =
            (0..50).flat_map(|i| [i as f32 * 0.01, 0.5, -0.3]).chain([0.1, -0.2, 0.3]).collect();
        let all = values(field.decode(lat, tensor(many, 51, 3, &device)));
        let last = &all[50 * cfg.decoder.handles..];
        let worst = one.iter().zip(last).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "W changed by {worst} when other points were added");
        assert_eq!(one.len(), cfg.decoder.handles);
    }

    #[test]
    fn every_preset_builds_and_runs_a_forward() {
        let device = physskin_testkit::test_device();
        for (name, cfg) in [
            ("tiny", SkinningFieldConfig::tiny()),
            ("small", SkinningFieldConfig::small()),
            ("paper", SkinningFieldConfig::paper()),
        ] {
            cfg.check().unwrap();
            let field = SkinningField::init(&cfg, &device);
            assert_eq!(cfg.parameter_count(), field.num_params() as u128, "{name}");
            let s = cfg.encoder.input_points.min(256);
            let lat = field.encode(EncoderInput {
                surface: tensor(surface(s, &device), s, 6, &device),
                fps_indices: None,
            });
            assert_eq!(lat.dims(), [1, cfg.encoder.latents, cfg.encoder.width], "{name}");
            let w = field.decode(lat, tensor(vec![0.0; 30], 10, 3, &device));
            assert_eq!(w.dims(), [10, cfg.decoder.handles], "{name}");
        }
    }

    #[test]
    fn parameter_count_matches_burn_for_varied_sizes() {
        let device = physskin_testkit::test_device();
        let mut cfg = SkinningFieldConfig::tiny();
        for (layers, width, mlp, oni, freq) in
            [(0, 8, vec![], true, 0), (2, 12, vec![7, 5], false, 3), (1, 16, vec![9], true, 8)]
        {
            cfg.encoder.layers = layers;
            cfg.encoder.width = width;
            cfg.encoder.heads = 2;
            cfg.encoder.fourier_frequencies = freq;
            cfg.decoder.width = width + 4;
            cfg.decoder.heads = 2;
            cfg.decoder.mlp = mlp;
            cfg.decoder.oni = oni;
            cfg.decoder.fourier_frequencies = freq + 1;
            cfg.decoder.handle_tokens = 3;
            cfg.decoder.handles = 5;
            let field = SkinningField::init(&cfg, &device);
            assert_eq!(cfg.parameter_count(), field.num_params() as u128, "{cfg:?}");
        }
    }
}
