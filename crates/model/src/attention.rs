use burn::nn::attention::{MhaInput, MultiHeadAttention, MultiHeadAttentionConfig};
use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::gelu;

/// A pre-LN transformer block (PAPER.md §2): x ← x + Attn(LN(x), LN(context)),
/// x ← x + FFN(LN(x)). Self-attention when no context is given. Dropout is off: the
/// losses take finite differences of the network, which must be deterministic.
#[derive(Module, Debug)]
pub struct AttentionBlock {
    norm_query: LayerNorm,
    norm_context: LayerNorm,
    attention: MultiHeadAttention,
    norm_ffn: LayerNorm,
    ffn_in: Linear,
    ffn_out: Linear,
}

impl AttentionBlock {
    /// A block of `width` with `heads` heads and a 4× FFN.
    pub fn init(width: usize, heads: usize, device: &Device) -> Self {
        AttentionBlock {
            norm_query: LayerNormConfig::new(width).init(device),
            norm_context: LayerNormConfig::new(width).init(device),
            attention: MultiHeadAttentionConfig::new(width, heads).with_dropout(0.0).init(device),
            norm_ffn: LayerNormConfig::new(width).init(device),
            ffn_in: LinearConfig::new(width, 4 * width).init(device),
            ffn_out: LinearConfig::new(4 * width, width).init(device),
        }
    }

    /// # Shapes
    /// - x: `[B, Lq, width]`
    /// - context: `[B, Lk, width]` (None: self-attention)
    /// - output: `[B, Lq, width]`
    pub fn forward(&self, x: Tensor<3>, context: Option<Tensor<3>>) -> Tensor<3> {
        let q = self.norm_query.forward(x.clone());
        let kv = match context {
            Some(c) => self.norm_context.forward(c),
            None => q.clone(),
        };
        let x = x + self.attention.forward(MhaInput::new(q, kv.clone(), kv)).context;
        let h = self.ffn_out.forward(gelu(self.ffn_in.forward(self.norm_ffn.forward(x.clone()))));
        x + h
    }
}
