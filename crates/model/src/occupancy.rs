use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::{gelu, log_sigmoid, softmax};

use serde::{Deserialize, Serialize};

use crate::config::{check_locality, check_octaves};
use crate::{AttentionBlock, EncoderConfig, FourierEmbedding, LatentQueries, locality_bias};

/// Sizes of the occupancy query decoder (pre-training only; never exported).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OccupancyDecoderConfig {
    /// Fourier octaves of the query point's embedding.
    pub fourier_frequencies: usize,
    /// Hidden sizes of the GELU MLP on [attended latent feature, γ(x)].
    pub mlp: Vec<usize>,
    /// Per-head radii of the query's attention to the latents (a [`locality_bias`]; 0 = a
    /// global head), used when the latents have positions (FPS); empty: global.
    pub locality: Vec<f64>,
    /// G local quadrics per latent: each latent k at p_k predicts G functions
    /// n·(x − p_k) + c + q‖x − p_k‖², blended over the latents near x (within about
    /// `quadric_radius`) and fed to the MLP; 0 = off. Needs positioned (FPS) latents.
    pub local_quadrics: usize,
    /// The blend's radius, normalised units.
    pub quadric_radius: f64,
}

impl OccupancyDecoderConfig {
    /// Names the first `[pretrain.decoder]` value that cannot work with `encoder`'s latents.
    pub fn check(&self, encoder: &EncoderConfig) -> Result<(), String> {
        check_locality("pretrain.decoder.locality", &self.locality, encoder)?;
        check_octaves("pretrain.decoder.fourier_frequencies", self.fourier_frequencies)?;
        if self.mlp.contains(&0) {
            return Err(format!("pretrain.decoder.mlp = {:?} has a zero-width layer", self.mlp));
        }
        if !(self.quadric_radius.is_finite() && self.quadric_radius > 0.0) {
            return Err(format!(
                "pretrain.decoder.quadric_radius = {}: must be a positive finite number",
                self.quadric_radius
            ));
        }
        if self.local_quadrics > 0 && encoder.queries != LatentQueries::Fps {
            return Err(format!(
                "pretrain.decoder.local_quadrics = {} needs model.encoder.queries = \"fps\" \
                 (learned latents have no positions)",
                self.local_quadrics
            ));
        }
        Ok(())
    }
}

impl Default for OccupancyDecoderConfig {
    fn default() -> Self {
        OccupancyDecoderConfig {
            fourier_frequencies: 6,
            mlp: vec![128, 128],
            locality: Vec::new(),
            local_quadrics: 0,
            quadric_radius: 0.2,
        }
    }
}

/// The light query decoder of encoder pre-training (PAPER.md §2): a query point's Fourier
/// embedding cross-attends to the shape latents; a GELU MLP on the attended feature and
/// the embedding again gives the inside logit. Seeing γ(x) after the attention lets the
/// decoder place a boundary more finely than the latents are spaced.
#[derive(Module, Debug)]
pub struct OccupancyDecoder {
    embedding: FourierEmbedding,
    input: Linear,
    cross: AttentionBlock,
    hidden: Vec<Linear>,
    output: Linear,
    locality: Vec<f64>,
    /// Latent → G × [n (3), c, q] (None: no local quadrics).
    quadrics: Option<Linear>,
    quadric_radius: f64,
}

impl OccupancyDecoder {
    /// Builds the decoder for latents of `encoder.width`.
    pub fn init(encoder: &EncoderConfig, config: &OccupancyDecoderConfig, device: &Device) -> Self {
        let embedding = FourierEmbedding { frequencies: config.fourier_frequencies };
        let w = encoder.width;
        let mut hidden = Vec::with_capacity(config.mlp.len());
        let g = config.local_quadrics;
        let mut width = w + embedding.output_width() + g;
        for &h in &config.mlp {
            hidden.push(LinearConfig::new(width, h).init(device));
            width = h;
        }
        OccupancyDecoder {
            input: LinearConfig::new(embedding.output_width(), w).init(device),
            cross: AttentionBlock::init(w, encoder.heads, device),
            hidden,
            output: LinearConfig::new(width, 1).init(device),
            locality: config.locality.clone(),
            quadrics: (g > 0).then(|| LinearConfig::new(w, 5 * g).init(device)),
            quadric_radius: config.quadric_radius,
            embedding,
        }
    }

    /// # Shapes
    /// - latents: `[1, K, width]`, points: `[Q, 3]`
    /// - latent_positions: `[K, 3]` ([`ShapeEncoder::latent_positions`]; None: no locality)
    /// - output: `[Q]` inside logits
    ///
    /// [`ShapeEncoder::latent_positions`]: crate::ShapeEncoder::latent_positions
    pub fn forward(
        &self,
        latents: Tensor<3>,
        latent_positions: Option<Tensor<2>>,
        points: Tensor<2>,
    ) -> Tensor<1> {
        let q = points.dims()[0];
        let bias = latent_positions
            .clone()
            .filter(|_| !self.locality.is_empty())
            .map(|at| locality_bias(points.clone(), at, &self.locality));
        let quadrics = match (&self.quadrics, latent_positions) {
            (Some(layer), Some(at)) => {
                Some(self.local_quadrics(layer, latents.clone(), at, points.clone()))
            }
            _ => None,
        };
        let gamma = self.embedding.forward(points);
        let x = self.input.forward(gamma.clone()).unsqueeze_dim(0);
        let x: Tensor<2> = self.cross.forward_biased(x, Some(latents), bias).squeeze_dim(0);
        let mut parts = vec![x, gamma];
        parts.extend(quadrics);
        let mut h = Tensor::cat(parts, 1);
        for layer in &self.hidden {
            h = gelu(layer.forward(h));
        }
        self.output.forward(h).reshape([q])
    }

    /// The blended local quadrics at each query: f_g(x) = Σ_k a_k(x) [n_kg·(x − p_k) + c_kg +
    /// q_kg ‖x − p_k‖²], a = softmax_k(−‖x − p_k‖² / 2ρ²). A latent on a face learns that
    /// face's plane, so the inside test near the surface is a signed distance rather than
    /// something the MLP must rebuild from absolute Fourier features.
    ///
    /// # Shapes
    /// - latents: `[1, K, width]`, at: `[K, 3]`, points: `[Q, 3]`
    /// - output: `[Q, G]`
    fn local_quadrics(
        &self,
        layer: &Linear,
        latents: Tensor<3>,
        at: Tensor<2>,
        points: Tensor<2>,
    ) -> Tensor<2> {
        let [_, k, _] = latents.dims();
        let q = points.dims()[0];
        let g = layer.weight.dims()[1] / 5;
        let params: Tensor<3> = layer.forward(latents.squeeze_dim::<2>(0)).reshape([k, g, 5]);
        let normals = params.clone().narrow(2, 0, 3).swap_dims(1, 2); // [K, 3, G]
        let offsets = params.clone().narrow(2, 3, 1).swap_dims(1, 2); // [K, 1, G]
        let curvatures = params.narrow(2, 4, 1).swap_dims(1, 2); // [K, 1, G]
        let rel = points.unsqueeze_dim::<3>(0) - at.unsqueeze_dim::<3>(1); // [K, Q, 3]
        let r2 = rel.clone().powi_scalar(2).sum_dim(2); // [K, Q, 1]
        let f = rel.matmul(normals) + offsets + curvatures * r2.clone(); // [K, Q, G]
        let rho = self.quadric_radius.max(1e-6);
        let weights = softmax(r2.mul_scalar(-0.5 / (rho * rho)), 0); // [K, Q, 1]
        (f * weights).sum_dim(0).reshape([q, g])
    }
}

/// Mean binary cross-entropy of logits against 0/1 labels, in the stable form
/// −[y log σ(x) + (1 − y) log σ(−x)].
///
/// # Shapes
/// - logits, labels: `[Q]`; output: `[1]`
pub fn binary_cross_entropy_with_logits(logits: Tensor<1>, labels: Tensor<1>) -> Tensor<1> {
    let pos = log_sigmoid(logits.clone()) * labels.clone();
    let neg = log_sigmoid(logits.neg()) * labels.neg().add_scalar(1.0);
    (pos + neg).mean().neg()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> EncoderConfig {
        EncoderConfig {
            input_points: 64,
            fourier_frequencies: 4,
            latents: 8,
            width: 16,
            heads: 2,
            layers: 1,
            queries: crate::LatentQueries::Learned,
            locality: Vec::new(),
        }
    }

    /// Plain and positioned (locality + local quadrics) alike.
    #[test]
    fn a_query_logit_does_not_depend_on_the_other_queries() {
        let device = physskin_testkit::test_device();
        device.seed(4);
        let positioned = OccupancyDecoderConfig {
            locality: vec![0.3, 0.0],
            local_quadrics: 4,
            quadric_radius: 0.3,
            ..Default::default()
        };
        let uniform = burn::tensor::Distribution::Uniform(-1.0, 1.0);
        for cfg in [OccupancyDecoderConfig::default(), positioned] {
            let decoder = OccupancyDecoder::init(&config(), &cfg, &device);
            let latents =
                Tensor::<3>::random([1, 8, 16], burn::tensor::Distribution::Default, &device);
            let at = Tensor::<2>::random([8, 3], uniform, &device);
            let points = Tensor::<2>::random([5, 3], uniform, &device);
            let all = vec_of(decoder.forward(latents.clone(), Some(at.clone()), points.clone()));
            assert_eq!(all.len(), 5);
            let one = vec_of(decoder.forward(latents, Some(at), points.narrow(0, 2, 1)));
            assert!((all[2] - one[0]).abs() < 1e-5, "{cfg:?}: {} vs {}", all[2], one[0]);
        }
    }

    fn vec_of<const D: usize>(t: Tensor<D>) -> Vec<f64> {
        t.into_data().convert::<f64>().try_into_vec::<f64>().unwrap()
    }

    #[test]
    fn local_quadrics_match_a_direct_per_point_sum() {
        let device = physskin_testkit::test_device();
        device.seed(5);
        let cfg =
            OccupancyDecoderConfig { local_quadrics: 3, quadric_radius: 0.4, ..Default::default() };
        let decoder = OccupancyDecoder::init(&config(), &cfg, &device);
        let uniform = burn::tensor::Distribution::Uniform(-1.0, 1.0);
        let latents = Tensor::<3>::random([1, 8, 16], burn::tensor::Distribution::Default, &device);
        let at = Tensor::<2>::random([8, 3], uniform, &device);
        let points = Tensor::<2>::random([5, 3], uniform, &device);
        let layer = decoder.quadrics.as_ref().unwrap();
        let got =
            vec_of(decoder.local_quadrics(layer, latents.clone(), at.clone(), points.clone()));
        // The same sum written out per query, latent and group in f64.
        let (lat, p, x) = (vec_of(latents), vec_of(at), vec_of(points));
        let (w, b) = (vec_of(layer.weight.val()), vec_of(layer.bias.as_ref().unwrap().val()));
        let out = w.len() / 16;
        for qi in 0..5 {
            let rel =
                |k: usize| -> [f64; 3] { std::array::from_fn(|d| x[qi * 3 + d] - p[k * 3 + d]) };
            let r2 = |k: usize| rel(k).iter().map(|v| v * v).sum::<f64>();
            let logits: Vec<f64> = (0..8).map(|k| -r2(k) / (2.0 * 0.16)).collect();
            let max = logits.iter().cloned().fold(f64::MIN, f64::max);
            let z: f64 = logits.iter().map(|l| (l - max).exp()).sum();
            for g in 0..3 {
                let mut want = 0.0;
                for k in 0..8 {
                    let param = |j: usize| {
                        let o = g * 5 + j;
                        b[o] + (0..16).map(|i| lat[k * 16 + i] * w[i * out + o]).sum::<f64>()
                    };
                    let r = rel(k);
                    let f = param(0) * r[0]
                        + param(1) * r[1]
                        + param(2) * r[2]
                        + param(3)
                        + param(4) * r2(k);
                    want += (logits[k] - max).exp() / z * f;
                }
                let g_got = got[qi * 3 + g];
                assert!(
                    (g_got - want).abs() < 1e-4 * (1.0 + want.abs()),
                    "q{qi} g{g}: {g_got} vs {want}"
                );
            }
        }
    }

    #[test]
    fn bce_matches_the_textbook_formula() {
        let device = physskin_testkit::test_device();
        let logits = [2.0f32, -1.0, 0.5, -30.0];
        let labels = [1.0f32, 0.0, 0.0, 1.0];
        let expected = logits
            .iter()
            .zip(&labels)
            .map(|(&x, &y)| {
                let p = 1.0 / (1.0 + (-(x as f64)).exp());
                -(y as f64 * p.ln() + (1.0 - y as f64) * (1.0 - p).ln())
            })
            .sum::<f64>()
            / 4.0;
        let t = |v: [f32; 4]| {
            Tensor::<1>::from_data(burn::tensor::TensorData::new(v.to_vec(), [4]), &device)
        };
        let got =
            binary_cross_entropy_with_logits(t(logits), t(labels)).into_scalar::<f32>() as f64;
        assert!((got - expected).abs() < 1e-4 * expected, "{got} vs {expected}");
    }
}
