use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::elu;

use crate::{FourierEmbedding, SkinningFieldConfig};

/// A PointNet-style shape encoder: a shared per-point MLP on [γ(x), n] and a max-pool over
/// points. It is trained jointly with the decoder so one model serves many shapes; the
/// paper's pre-trained perceiver replaces it later (PAPER.md §2).
#[derive(Module, Debug)]
pub struct PointEncoder {
    embedding: FourierEmbedding,
    layers: Vec<Linear>,
}

impl PointEncoder {
    /// Builds the encoder on `device`.
    pub fn init(config: &SkinningFieldConfig, device: &Device) -> Self {
        let embedding = FourierEmbedding { frequencies: config.fourier_frequencies };
        let d_in = embedding.output_width() + 3;
        let w = config.encoder_width;
        let layers = vec![
            LinearConfig::new(d_in, w).init(device),
            LinearConfig::new(w, w).init(device),
            LinearConfig::new(w, config.code_width).init(device),
        ];
        PointEncoder { embedding, layers }
    }

    /// # Shapes
    /// - surface: `[S, 6]`, points then unit normals, normalised frame
    /// - output: `[1, code_width]`
    pub fn forward(&self, surface: Tensor<2>) -> Tensor<2> {
        let points = surface.clone().narrow(1, 0, 3);
        let normals = surface.narrow(1, 3, 3);
        let mut h = Tensor::cat(vec![self.embedding.forward(points), normals], 1);
        let last = self.layers.len() - 1;
        for (i, layer) in self.layers.iter().enumerate() {
            h = layer.forward(h);
            if i < last {
                h = elu(h, 1.0);
            }
        }
        h.max_dim(0)
    }
}
