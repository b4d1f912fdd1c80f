use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::elu;

use crate::{FourierEmbedding, SkinningFieldConfig};

/// Maps (shape code, X) to m signed weights: a residual ELU MLP on [γ(X), code]
/// (PAPER.md §2, without attention for now). No softmax: weights are signed.
#[derive(Module, Debug)]
pub struct WeightDecoder {
    embedding: FourierEmbedding,
    input: Linear,
    blocks: Vec<Linear>,
    output: Linear,
}

impl WeightDecoder {
    /// Builds the decoder on `device`.
    pub fn init(config: &SkinningFieldConfig, device: &Device) -> Self {
        let embedding = FourierEmbedding { frequencies: config.fourier_frequencies };
        let w = config.decoder_width;
        WeightDecoder {
            input: LinearConfig::new(embedding.output_width() + config.code_width, w).init(device),
            blocks: (0..config.decoder_blocks)
                .map(|_| LinearConfig::new(w, w).init(device))
                .collect(),
            output: LinearConfig::new(w, config.handles).init(device),
            embedding,
        }
    }

    /// # Shapes
    /// - code: `[1, code_width]`
    /// - points: `[N, 3]`, normalised frame
    /// - output: `[N, m]`, raw (unnormalised) signed weights
    pub fn forward(&self, code: Tensor<2>, points: Tensor<2>) -> Tensor<2> {
        let n = points.dims()[0];
        let [_, c] = code.dims();
        let x = Tensor::cat(vec![self.embedding.forward(points), code.expand([n, c])], 1);
        let mut h = elu(self.input.forward(x), 1.0);
        for block in &self.blocks {
            h = h.clone() + elu(block.forward(h), 1.0);
        }
        self.output.forward(h)
    }
}
