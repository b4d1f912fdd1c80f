use burn::nn::attention::{MhaInput, MultiHeadAttention, MultiHeadAttentionConfig};
use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::{gelu, relu, softmax};

/// The LayerNorms' ε; the decoder's folded point path (`fused.rs`) reuses it.
pub(crate) const LAYER_NORM_EPSILON: f64 = 1e-5;

/// A pre-LN transformer block (PAPER.md §2): x ← x + Attn(LN(x), LN(context)),
/// x ← x + FFN(LN(x)). Self-attention when no context is given. Dropout is off: the
/// losses take finite differences of the network, which must be deterministic.
#[derive(Module, Debug)]
pub struct AttentionBlock {
    pub(crate) norm_query: LayerNorm,
    pub(crate) norm_context: LayerNorm,
    pub(crate) attention: MultiHeadAttention,
    norm_ffn: LayerNorm,
    pub(crate) ffn_in: Linear,
    ffn_out: Linear,
    /// ReLU in the FFN (the release's decoder) instead of GELU.
    relu: bool,
}

impl AttentionBlock {
    /// A block of `width` with `heads` heads and a 4× GELU FFN (the encoder's).
    pub fn init(width: usize, heads: usize, device: &Device) -> Self {
        Self::with_ffn(width, heads, 4, false, device)
    }

    /// A block whose FFN is `ratio` × `width` wide, with ReLU when `relu` (else GELU).
    pub fn with_ffn(width: usize, heads: usize, ratio: usize, relu: bool, device: &Device) -> Self {
        let norm = || LayerNormConfig::new(width).with_epsilon(LAYER_NORM_EPSILON).init(device);
        AttentionBlock {
            norm_query: norm(),
            norm_context: norm(),
            attention: MultiHeadAttentionConfig::new(width, heads).with_dropout(0.0).init(device),
            norm_ffn: norm(),
            ffn_in: LinearConfig::new(width, ratio * width).init(device),
            ffn_out: LinearConfig::new(ratio * width, width).init(device),
            relu,
        }
    }

    /// The second half of the block: x + FFN(LN(x)).
    ///
    /// # Shapes
    /// - x: `[..., width]`; output: same
    pub fn feed_forward<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        let hidden = self.ffn_in.forward(self.norm_ffn.forward(x.clone()));
        let hidden = if self.relu { relu(hidden) } else { gelu(hidden) };
        x + self.ffn_out.forward(hidden)
    }

    /// # Shapes
    /// - x: `[B, Lq, width]`
    /// - context: `[B, Lk, width]` (None: self-attention)
    /// - output: `[B, Lq, width]`
    pub fn forward(&self, x: Tensor<3>, context: Option<Tensor<3>>) -> Tensor<3> {
        self.forward_biased(x, context, None)
    }

    /// [`forward`](Self::forward) with an additive bias on the attention scores before the
    /// softmax (a [`locality_bias`]), same parameters: a block trained without a bias
    /// loads into a model that uses one.
    ///
    /// # Shapes
    /// - x: `[B, Lq, width]`, context: `[B, Lk, width]` (None: self-attention)
    /// - bias: `[1 or B, heads, Lq, Lk]`
    /// - output: `[B, Lq, width]`
    pub fn forward_biased(
        &self,
        x: Tensor<3>,
        context: Option<Tensor<3>>,
        bias: Option<Tensor<4>>,
    ) -> Tensor<3> {
        self.feed_forward(self.attend_biased(x, context, bias))
    }

    /// The first half of the block: x + Attn(LN(x), LN(context)), self-attention when no
    /// context is given ([`Self::feed_forward`] is the second half).
    ///
    /// # Shapes
    /// - x: `[B, Lq, width]`, context: `[B, Lk, width]`; output: `[B, Lq, width]`
    pub fn attend(&self, x: Tensor<3>, context: Option<Tensor<3>>) -> Tensor<3> {
        self.attend_biased(x, context, None)
    }

    fn attend_biased(
        &self,
        x: Tensor<3>,
        context: Option<Tensor<3>>,
        bias: Option<Tensor<4>>,
    ) -> Tensor<3> {
        let q = self.norm_query.forward(x.clone());
        let kv = match context {
            Some(c) => self.norm_context.forward(c),
            None => q.clone(),
        };
        let attended = match bias {
            None => self.attention.forward(MhaInput::new(q, kv.clone(), kv)).context,
            Some(bias) => self.biased_attention(q, kv, bias),
        };
        x + attended
    }

    /// burn's multi-head attention (same projections, scale and output layer) with the
    /// bias added to the scaled scores.
    fn biased_attention(&self, q: Tensor<3>, kv: Tensor<3>, bias: Tensor<4>) -> Tensor<3> {
        let mha = &self.attention;
        let [b, lq, width] = q.dims();
        let split = |x: Tensor<3>, linear: &Linear| {
            let [b, l, _] = x.dims();
            linear.forward(x).reshape([b, l, mha.n_heads, mha.d_k]).swap_dims(1, 2)
        };
        let query = split(q, &mha.query);
        let key = split(kv.clone(), &mha.key);
        let value = split(kv, &mha.value);
        let scores = query.matmul(key.transpose()).div_scalar((mha.d_k as f64).sqrt()) + bias;
        let context = softmax(scores, 3).matmul(value).swap_dims(1, 2).reshape([b, lq, width]);
        mha.output.forward(context)
    }
}

/// Multi-scale locality for attention between positioned tokens: head h's scores get
/// −‖q − k‖² / (2 r_h²), so it attends within about r_h of the query; a radius of 0 leaves
/// that head global. Occupancy near x depends mostly on the surface near x, which global
/// attention has to discover from the Fourier features alone (slowly, measured on the
/// procedural corpus); the bias gives it from the start, and the global heads keep the
/// context.
///
/// # Shapes
/// - query_positions: `[Lq, 3]`, key_positions: `[Lk, 3]`, `radii.len()` = heads
/// - output: `[1, heads, Lq, Lk]`
pub fn locality_bias(
    query_positions: Tensor<2>,
    key_positions: Tensor<2>,
    radii: &[f64],
) -> Tensor<4> {
    let device = query_positions.device();
    let [lq, _] = query_positions.dims();
    let [lk, _] = key_positions.dims();
    let qq = query_positions.clone().powi_scalar(2).sum_dim(1); // [Lq, 1]
    let kk = key_positions.clone().powi_scalar(2).sum_dim(1).transpose(); // [1, Lk]
    let cross = query_positions.matmul(key_positions.transpose()).mul_scalar(2.0);
    let d2 = (qq + kk - cross).clamp_min(0.0).reshape([1, 1, lq, lk]);
    let coefficients: Vec<f32> =
        radii.iter().map(|&r| if r > 0.0 { (-0.5 / (r * r)) as f32 } else { 0.0 }).collect();
    let h = coefficients.len();
    let c = Tensor::<1>::from_data(burn::tensor::TensorData::new(coefficients, [h]), &device);
    d2 * c.reshape([1, h, 1, 1])
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Distribution;

    fn values(t: Tensor<3>) -> Vec<f32> {
        t.into_data().convert::<f32>().try_into_vec::<f32>().unwrap()
    }

    #[test]
    fn a_zero_bias_reproduces_burns_attention() {
        let device = physskin_testkit::test_device();
        device.seed(11);
        let block = AttentionBlock::init(16, 4, &device);
        let x = Tensor::<3>::random([1, 5, 16], Distribution::Normal(0.0, 1.0), &device);
        let c = Tensor::<3>::random([1, 7, 16], Distribution::Normal(0.0, 1.0), &device);
        let plain = values(block.forward(x.clone(), Some(c.clone())));
        let zero = Tensor::<4>::zeros([1, 4, 5, 7], &device);
        let biased = values(block.forward_biased(x, Some(c), Some(zero)));
        for (a, b) in plain.iter().zip(&biased) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
    }

    #[test]
    fn the_locality_bias_is_minus_half_the_squared_distance_over_r_squared() {
        let device = physskin_testkit::test_device();
        let p = |v: Vec<f32>, n: usize| {
            Tensor::<2>::from_data(burn::tensor::TensorData::new(v, [n, 3]), &device)
        };
        let q = p(vec![0.0, 0.0, 0.0, 1.0, 2.0, -1.0], 2);
        let k = p(vec![0.5, 0.0, 0.0, 1.0, 2.0, -1.0, -1.0, 1.0, 0.0], 3);
        let radii = [0.5, 0.0];
        let got =
            locality_bias(q, k, &radii).into_data().convert::<f32>().try_to_vec::<f32>().unwrap();
        let (qs, ks) = (
            [[0.0, 0.0, 0.0], [1.0, 2.0, -1.0]],
            [[0.5, 0.0, 0.0], [1.0, 2.0, -1.0], [-1.0, 1.0, 0.0]],
        );
        for (h, r) in radii.iter().enumerate() {
            for (i, a) in qs.iter().enumerate() {
                for (j, b) in ks.iter().enumerate() {
                    let d2: f64 = (0..3).map(|c| (a[c] - b[c]) * (a[c] - b[c])).sum();
                    let want = if *r > 0.0 { -d2 / (2.0 * r * r) } else { 0.0 };
                    let g = got[(h * 2 + i) * 3 + j] as f64;
                    assert!(
                        (g - want).abs() < 1e-4 * (1.0 + want.abs()),
                        "h{h} q{i} k{j}: {g} vs {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_local_head_ignores_far_keys() {
        // One head, radius 0.1: a key 2 away has weight e^-200 against a key at the query.
        let device = physskin_testkit::test_device();
        device.seed(12);
        let block = AttentionBlock::init(8, 1, &device);
        let x = Tensor::<3>::random([1, 1, 8], Distribution::Normal(0.0, 1.0), &device);
        let near = Tensor::<3>::random([1, 1, 8], Distribution::Normal(0.0, 1.0), &device);
        let far = Tensor::<3>::random([1, 1, 8], Distribution::Normal(0.0, 1.0), &device);
        let pos = |v: Vec<f32>, n| {
            Tensor::<2>::from_data(burn::tensor::TensorData::new(v, [n, 3]), &device)
        };
        let bias =
            locality_bias(pos(vec![0.0; 3], 1), pos(vec![0.0, 0.0, 0.0, 2.0, 0.0, 0.0], 2), &[0.1]);
        let both = values(block.forward_biased(
            x.clone(),
            Some(Tensor::cat(vec![near.clone(), far], 1)),
            Some(bias),
        ));
        let only = values(block.forward(x, Some(near)));
        for (a, b) in both.iter().zip(&only) {
            assert!((a - b).abs() < 1e-4, "{a} vs {b}");
        }
    }
}
