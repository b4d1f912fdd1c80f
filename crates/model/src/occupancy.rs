use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::{gelu, log_sigmoid};

use crate::{AttentionBlock, EncoderConfig, FourierEmbedding};

/// The light query decoder of encoder pre-training (PAPER.md §2): a query point's Fourier
/// embedding cross-attends to the shape latents, an MLP gives the inside logit.
#[derive(Module, Debug)]
pub struct OccupancyDecoder {
    embedding: FourierEmbedding,
    input: Linear,
    cross: AttentionBlock,
    hidden: Linear,
    output: Linear,
}

impl OccupancyDecoder {
    /// Builds the decoder for latents of `config.width`.
    pub fn init(config: &EncoderConfig, device: &Device) -> Self {
        let embedding = FourierEmbedding { frequencies: config.fourier_frequencies };
        let w = config.width;
        OccupancyDecoder {
            input: LinearConfig::new(embedding.output_width(), w).init(device),
            cross: AttentionBlock::init(w, config.heads, device),
            hidden: LinearConfig::new(w, w).init(device),
            output: LinearConfig::new(w, 1).init(device),
            embedding,
        }
    }

    /// # Shapes
    /// - latents: `[1, K, width]`, points: `[Q, 3]`
    /// - output: `[Q]` inside logits
    pub fn forward(&self, latents: Tensor<3>, points: Tensor<2>) -> Tensor<1> {
        let q = points.dims()[0];
        let x = self.input.forward(self.embedding.forward(points)).unsqueeze_dim(0);
        let x: Tensor<2> = self.cross.forward(x, Some(latents)).squeeze_dim(0);
        self.output.forward(gelu(self.hidden.forward(x))).reshape([q])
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
