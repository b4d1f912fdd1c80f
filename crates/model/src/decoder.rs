use burn::module::Param;
use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::elu;

use crate::{AttentionBlock, DecoderConfig, FfnActivation, FourierEmbedding, OniLinear};

/// The last layer: ONI-orthogonalised or plain (the ablation).
#[derive(Module, Debug)]
pub enum OutputLayer {
    /// Rows orthonormalised by ONI.
    Oni(OniLinear),
    /// A plain linear layer.
    Plain(Linear),
}

impl OutputLayer {
    fn new(config: &DecoderConfig, inputs: usize, device: &Device) -> Self {
        if config.oni {
            OutputLayer::Oni(OniLinear::init(inputs, config.handles, config.oni_iterations, device))
        } else {
            OutputLayer::Plain(LinearConfig::new(inputs, config.handles).init(device))
        }
    }

    pub(crate) fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        match self {
            OutputLayer::Oni(l) => l.forward(x),
            OutputLayer::Plain(l) => l.forward(x),
        }
    }
}

/// The skinning decoder (PAPER.md §2): shape latents → one self-attention block; handle
/// tokens cross-attend to them (handle latents F_h); a query point's embedding
/// cross-attends to the shape latents, then to F_h (→ F_p); a residual ELU MLP on
/// [proj γ(X), F_p] gives m signed weights through an ONI last layer.
#[derive(Module, Debug)]
pub struct SkinningDecoder {
    pub(crate) embedding: FourierEmbedding,
    latent_in: Linear,
    latent_self: AttentionBlock,
    handle_tokens: Param<Tensor<2>>,
    handle_cross: AttentionBlock,
    pub(crate) point_in: Linear,
    pub(crate) point_to_shape: AttentionBlock,
    pub(crate) point_to_handles: AttentionBlock,
    pub(crate) mlp: Vec<Linear>,
    pub(crate) output: OutputLayer,
    /// The Simplicits baseline's per-object MLP; when present it alone gives W.
    per_object: Option<PerObjectMlp>,
    /// m.
    pub handles: usize,
}

/// Kaolin Simplicits' network (PAPER.md §6): an ELU MLP on X alone, for one object.
#[derive(Module, Debug)]
pub struct PerObjectMlp {
    layers: Vec<Linear>,
    output: OutputLayer,
}

impl PerObjectMlp {
    fn init(config: &DecoderConfig, width: usize, depth: usize, device: &Device) -> Self {
        let mut dims = vec![3, width];
        dims.extend(std::iter::repeat_n(width, depth));
        PerObjectMlp {
            layers: dims.windows(2).map(|d| LinearConfig::new(d[0], d[1]).init(device)).collect(),
            output: OutputLayer::new(config, width, device),
        }
    }

    /// # Shapes
    /// - points: `[N, 3]`; output: `[N, m]`
    fn forward(&self, points: Tensor<2>) -> Tensor<2> {
        let h = self.layers.iter().fold(points, |h, l| elu(l.forward(h), 1.0));
        self.output.forward(h)
    }
}

impl SkinningDecoder {
    /// Builds the decoder for latents of width `latent_width`.
    pub fn init(config: &DecoderConfig, latent_width: usize, device: &Device) -> Self {
        let embedding = FourierEmbedding { frequencies: config.fourier_frequencies };
        let w = config.width;
        let mut dims = vec![2 * w];
        dims.extend(&config.mlp);
        let last = dims.last().copied().unwrap_or(2 * w);
        let output = OutputLayer::new(config, last, device);
        let per_object = config
            .per_object
            .as_ref()
            .map(|p| PerObjectMlp::init(config, p.width, p.layers, device));
        let relu = config.ffn_activation == FfnActivation::Relu;
        let block = || AttentionBlock::with_ffn(w, config.heads, config.ffn_ratio, relu, device);
        SkinningDecoder {
            latent_in: LinearConfig::new(latent_width, w).init(device),
            latent_self: block(),
            handle_tokens: Param::from_tensor(Tensor::random(
                [config.handle_tokens, w],
                burn::tensor::Distribution::Normal(0.0, 0.02),
                device,
            )),
            handle_cross: block(),
            point_in: LinearConfig::new(embedding.output_width(), w).init(device),
            point_to_shape: block(),
            point_to_handles: block(),
            mlp: dims.windows(2).map(|d| LinearConfig::new(d[0], d[1]).init(device)).collect(),
            output,
            per_object,
            handles: config.handles,
            embedding,
        }
    }

    /// Shape context shared by every query point of one shape: (shape latents after the
    /// self-attention block, handle latents F_h). Compute once per shape and call
    /// [`Self::weights`] for any number of point sets.
    ///
    /// # Shapes
    /// - latents: `[1, K, latent_width]`
    /// - output: (`[1, K, width]`, `[1, handle_tokens, width]`)
    pub fn context(&self, latents: Tensor<3>) -> (Tensor<3>, Tensor<3>) {
        let lat = self.latent_self.forward(self.latent_in.forward(latents), None);
        let handles =
            self.handle_cross.forward(self.handle_tokens.val().unsqueeze_dim(0), Some(lat.clone()));
        (lat, handles)
    }

    /// Raw signed weights at `points` given the shape context. Query points do not
    /// interact, so a point's W does not depend on the other points of the call.
    ///
    /// Where it saves at least a tenth of the multiply-adds, this runs the folded point
    /// path ([`Self::weights_unfolded`] is the layer-by-layer one; they agree to f32
    /// round-off, see `fused.rs`).
    ///
    /// # Shapes
    /// - context: from [`Self::context`]; points: `[N, 3]`
    /// - output: `[N, m]`
    pub fn weights(&self, context: &(Tensor<3>, Tensor<3>), points: Tensor<2>) -> Tensor<2> {
        if let Some(mlp) = &self.per_object {
            return mlp.forward(points);
        }
        let [n, _] = points.dims();
        match self.fold_plan(context, n) {
            Some(plan) => self.weights_folded(context, points, plan),
            None => self.weights_unfolded(context, points),
        }
    }

    /// [`Self::weights`] layer by layer, as the blocks are written (the reference the
    /// folded path is checked against).
    ///
    /// # Shapes
    /// - context: from [`Self::context`]; points: `[N, 3]`
    /// - output: `[N, m]`
    pub fn weights_unfolded(
        &self,
        context: &(Tensor<3>, Tensor<3>),
        points: Tensor<2>,
    ) -> Tensor<2> {
        if let Some(mlp) = &self.per_object {
            return mlp.forward(points);
        }
        let (lat, handles) = context;
        let g = self.point_in.forward(self.embedding.forward(points));
        let p = self.point_to_shape.forward(g.clone().unsqueeze_dim(0), Some(lat.clone()));
        let p: Tensor<2> = self.point_to_handles.forward(p, Some(handles.clone())).squeeze_dim(0);
        self.mlp_output(Tensor::cat(vec![g, p], 1), self.mlp.iter())
    }

    /// The residual ELU MLP's `layers` from `h` on (a layer whose width keeps h's is
    /// residual), then the output layer.
    pub(crate) fn mlp_output<'a>(
        &self,
        mut h: Tensor<2>,
        layers: impl Iterator<Item = &'a Linear>,
    ) -> Tensor<2> {
        for layer in layers {
            let y = elu(layer.forward(h.clone()), 1.0);
            h = if y.dims() == h.dims() { h + y } else { y };
        }
        self.output.forward(h)
    }

    /// Convenience: context and weights in one call.
    ///
    /// # Shapes
    /// - latents: `[1, K, latent_width]`, points: `[N, 3]`; output: `[N, m]`
    pub fn forward(&self, latents: Tensor<3>, points: Tensor<2>) -> Tensor<2> {
        let ctx = self.context(latents);
        self.weights(&ctx, points)
    }
}
