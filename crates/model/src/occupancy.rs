use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::{gelu, log_sigmoid};

use serde::{Deserialize, Serialize};

use crate::{AttentionBlock, EncoderConfig, FourierEmbedding};

/// Sizes of the occupancy query decoder (pre-training only; never exported).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OccupancyDecoderConfig {
    /// Fourier octaves of the query point's embedding.
    pub fourier_frequencies: usize,
    /// Hidden sizes of the GELU MLP on [attended latent feature, γ(x)].
    pub mlp: Vec<usize>,
}

impl Default for OccupancyDecoderConfig {
    fn default() -> Self {
        OccupancyDecoderConfig { fourier_frequencies: 6, mlp: vec![128, 128] }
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
}

impl OccupancyDecoder {
    /// Builds the decoder for latents of `encoder.width`.
    pub fn init(encoder: &EncoderConfig, config: &OccupancyDecoderConfig, device: &Device) -> Self {
        let embedding = FourierEmbedding { frequencies: config.fourier_frequencies };
        let w = encoder.width;
        let mut hidden = Vec::with_capacity(config.mlp.len());
        let mut width = w + embedding.output_width();
        for &h in &config.mlp {
            hidden.push(LinearConfig::new(width, h).init(device));
            width = h;
        }
        OccupancyDecoder {
            input: LinearConfig::new(embedding.output_width(), w).init(device),
            cross: AttentionBlock::init(w, encoder.heads, device),
            hidden,
            output: LinearConfig::new(width, 1).init(device),
            embedding,
        }
    }

    /// # Shapes
    /// - latents: `[1, K, width]`, points: `[Q, 3]`
    /// - output: `[Q]` inside logits
    pub fn forward(&self, latents: Tensor<3>, points: Tensor<2>) -> Tensor<1> {
        let q = points.dims()[0];
        let gamma = self.embedding.forward(points);
        let x = self.input.forward(gamma.clone()).unsqueeze_dim(0);
        let x: Tensor<2> = self.cross.forward(x, Some(latents)).squeeze_dim(0);
        let mut h = Tensor::cat(vec![x, gamma], 1);
        for layer in &self.hidden {
            h = gelu(layer.forward(h));
        }
        self.output.forward(h).reshape([q])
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
        }
    }

    #[test]
    fn a_query_logit_does_not_depend_on_the_other_queries() {
        let device = crate::test_device();
        device.seed(4);
        let decoder =
            OccupancyDecoder::init(&config(), &OccupancyDecoderConfig::default(), &device);
        let latents = Tensor::<3>::random([1, 8, 16], burn::tensor::Distribution::Default, &device);
        let points =
            Tensor::<2>::random([5, 3], burn::tensor::Distribution::Uniform(-1.0, 1.0), &device);
        let all = decoder
            .forward(latents.clone(), points.clone())
            .into_data()
            .convert::<f32>()
            .try_into_vec::<f32>()
            .unwrap();
        assert_eq!(all.len(), 5);
        let one = decoder
            .forward(latents, points.narrow(0, 2, 1))
            .into_data()
            .convert::<f32>()
            .try_into_vec::<f32>()
            .unwrap();
        assert!((all[2] - one[0]).abs() < 1e-5, "{} vs {}", all[2], one[0]);
    }

    #[test]
    fn bce_matches_the_textbook_formula() {
        let device = crate::test_device();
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
