use burn::module::Param;
use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::prelude::*;

use crate::{AttentionBlock, EncoderConfig, FourierEmbedding, LatentQueries, locality_bias};

/// The perceiver shape encoder (PAPER.md §2): Fourier-embedded surface points with normals,
/// K latent queries cross-attending to them, then `layers` self-attention blocks.
/// Pre-trained by occupancy reconstruction, then frozen. With FPS queries, heads of the
/// cross-attention may be local (`EncoderConfig::locality`, our addition: the latent at an
/// input point then summarises the surface around it; the self-attention stays global).
#[derive(Module, Debug)]
pub struct ShapeEncoder {
    embedding: FourierEmbedding,
    input: Linear,
    queries: Param<Tensor<2>>,
    cross: AttentionBlock,
    layers: Vec<AttentionBlock>,
    norm: LayerNorm,
    fps: bool,
    /// Per-head radii of the cross-attention (empty: global).
    locality: Vec<f64>,
}

/// What the encoder reads.
#[derive(Debug, Clone)]
pub struct EncoderInput {
    /// `[S, 6]`: points then unit normals, normalised frame.
    pub surface: Tensor<2>,
    /// Indices of the K farthest-point queries into `surface` (FPS queries only).
    pub fps_indices: Option<Tensor<1, Int>>,
}

impl EncoderInput {
    /// The fixed encoder input of a sampled shape ([`ShapeSamples::encoder_input`]), with
    /// FPS query indices when `fps_queries` (the first `latents` picks of farthest-point
    /// sampling over the input points).
    ///
    /// [`ShapeSamples::encoder_input`]: physskin_geom::ShapeSamples::encoder_input
    pub fn from_samples(
        samples: &physskin_geom::ShapeSamples,
        config: &EncoderConfig,
        device: &Device,
    ) -> Self {
        Self::from_rows(&samples.encoder_input(config.input_points), config, device)
    }

    /// An encoder input from explicit `[x, y, z, nx, ny, nz]` rows (pre-training passes
    /// augmented, randomly drawn rows), FPS query indices computed over them.
    pub fn from_rows(rows: &[[f64; 6]], config: &EncoderConfig, device: &Device) -> Self {
        let n = rows.len();
        let flat: Vec<f32> = rows.iter().flatten().map(|&v| v as f32).collect();
        let fps_indices = (config.queries == LatentQueries::Fps).then(|| {
            let pts: Vec<physskin_geom::Vec3> =
                rows.iter().map(|r| physskin_geom::Vec3::new(r[0], r[1], r[2])).collect();
            let idx: Vec<i64> = physskin_geom::farthest_point_indices(&pts, config.latents)
                .into_iter()
                .map(|i| i as i64)
                .collect();
            let k = idx.len();
            Tensor::<1, Int>::from_data(burn::tensor::TensorData::new(idx, [k]), device)
        });
        EncoderInput {
            surface: Tensor::from_data(burn::tensor::TensorData::new(flat, [n, 6]), device),
            fps_indices,
        }
    }
}

impl ShapeEncoder {
    /// Builds the encoder on `device`.
    pub fn init(config: &EncoderConfig, device: &Device) -> Self {
        let embedding = FourierEmbedding { frequencies: config.fourier_frequencies };
        let w = config.width;
        ShapeEncoder {
            input: LinearConfig::new(embedding.output_width() + 3, w).init(device),
            queries: Param::from_tensor(Tensor::random(
                [config.latents, w],
                burn::tensor::Distribution::Normal(0.0, 0.02),
                device,
            )),
            cross: AttentionBlock::init(w, config.heads, device),
            layers: (0..config.layers)
                .map(|_| AttentionBlock::init(w, config.heads, device))
                .collect(),
            norm: LayerNormConfig::new(w).init(device),
            fps: config.queries == LatentQueries::Fps,
            locality: config.locality.clone(),
            embedding,
        }
    }

    /// # Shapes
    /// - input.surface: `[S, 6]`
    /// - output: `[1, K, width]` shape latents
    pub fn forward(&self, input: EncoderInput) -> Tensor<3> {
        let points = input.surface.clone().narrow(1, 0, 3);
        let normals = input.surface.clone().narrow(1, 3, 3);
        let tokens = self
            .input
            .forward(Tensor::cat(vec![self.embedding.forward(points.clone()), normals], 1));
        let bias = self
            .latent_positions(&input)
            .filter(|_| !self.locality.is_empty())
            .map(|at| locality_bias(at, points.clone(), &self.locality));
        let queries = match (&input.fps_indices, self.fps) {
            (Some(idx), true) => tokens.clone().select(0, idx.clone()),
            _ => self.queries.val(),
        };
        let mut x = self.cross.forward_biased(
            queries.unsqueeze_dim(0),
            Some(tokens.unsqueeze_dim(0)),
            bias,
        );
        for layer in &self.layers {
            x = layer.forward(x, None);
        }
        self.norm.forward(x)
    }

    /// Where the latents sit: the FPS input points, None for learned queries.
    ///
    /// # Shapes
    /// - output: `[K, 3]`
    pub fn latent_positions(&self, input: &EncoderInput) -> Option<Tensor<2>> {
        match (&input.fps_indices, self.fps) {
            (Some(idx), true) => Some(input.surface.clone().narrow(1, 0, 3).select(0, idx.clone())),
            _ => None,
        }
    }

    /// Whether the encoder wants FPS indices in its input.
    pub fn uses_fps(&self) -> bool {
        self.fps
    }
}
