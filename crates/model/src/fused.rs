//! The decoder's point path with its linear maps folded per shape: the same function as
//! [`SkinningDecoder::weights_unfolded`], in fewer multiply-adds per query point.
//!
//! Three identities, each exact in real arithmetic (only f32 round-off differs):
//! - **Shape scores.** g = γ(X) P + b is affine in the Fourier features e = γ(X), and
//!   LayerNorm's centring is linear, so LN(g) = (e P′ + b′)/σ(g) ⊙ γ_ln + β_ln with P′, b′
//!   the row-centred weights. The scores of head h are then
//!   `(e S_h + s_h)/σ + t_h`, with `S_h = P′ diag(γ_ln) W_q,h K_hᵀ/√d` (`[e, K]`, once per
//!   shape): e·H·K per point instead of w² (the query projection) + w·K.
//! - **Handle attention.** Over T handle tokens, `LN(x) W_q,h K_hᵀ` folds to one
//!   `[w, H·T]` matrix and `Σ_h P_h V_h W_o,h` to one `[H·T, w]` matrix: 2·w·H·T per point
//!   instead of 2w² + 2w·T (worth it while H·T < w; the release has 12 · 32 < 768).
//! - **MLP input.** [g, p] W₁ = e (P W₁,g) + p W₁,p + (b W₁,g + b₁): the g half costs e·m₁
//!   instead of w·m₁.
//!
//! The folds cost a fixed amount per shape, so [`SkinningDecoder::fold_plan`] folds only
//! where the call's point count pays for it. Gradients flow through the folded matrices,
//! so training takes the same path.

use burn::prelude::*;
use burn::tensor::activation::{elu, softmax};
use burn::tensor::ops::AttentionModuleOptions;

use crate::SkinningDecoder;
use crate::attention::LAYER_NORM_EPSILON;

/// Which of the three folds a call uses (each only where it is cheaper).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FoldPlan {
    /// Fold the query-point → shape-latent scores through the embedding.
    pub shape_scores: bool,
    /// Fold the query-point → handle-token attention into two matrices.
    pub handles: bool,
    /// Fold the MLP's first layer on the g half (ignored where that layer is residual).
    pub mlp_input: bool,
}

/// Multiply-adds of one call: per point and once per shape.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Cost {
    per_point: f64,
    per_shape: f64,
}

impl Cost {
    fn total(&self, points: usize) -> f64 {
        self.per_point * points as f64 + self.per_shape
    }
}

/// A fold saves this share of the call's multiply-adds at least, or the plain path runs:
/// below that the difference is noise and the layer-by-layer path is the reference.
const MIN_SAVING: f64 = 0.1;

impl SkinningDecoder {
    /// The folds worth making for `points` query points, or None when the layer-by-layer
    /// path is as cheap (the folds must save a tenth of the multiply-adds), as for the tiny
    /// preset.
    pub fn fold_plan(&self, context: &(Tensor<3>, Tensor<3>), points: usize) -> Option<FoldPlan> {
        let [_, latents, w] = context.0.dims();
        let [_, tokens, _] = context.1.dims();
        let [e, _] = shape(&self.point_in.weight);
        let heads = self.point_to_shape.attention.n_heads as f64;
        let (e, w, k, t) = (e as f64, w as f64, latents as f64, tokens as f64);
        let first = self.mlp.first().map(|l| shape(&l.weight));
        // Each fold's (plain, folded) cost, each a per-point and a per-shape part.
        let shape = (
            Cost { per_point: w * w + w * k, per_shape: 0.0 },
            Cost { per_point: e * heads * k, per_shape: e * w * w + e * w * k },
        );
        let handles = (
            Cost { per_point: 2.0 * w * w + 2.0 * w * t, per_shape: 0.0 },
            Cost { per_point: 2.0 * w * heads * t, per_shape: 2.0 * w * w * t },
        );
        // None where the first MLP layer is residual (it needs [g, p] itself) or absent.
        let mlp = first.filter(|[rows, cols]| rows != cols).map(|[_, cols]| {
            let cols = cols as f64;
            (
                Cost { per_point: w * cols, per_shape: 0.0 },
                Cost { per_point: e * cols, per_shape: e * w * cols },
            )
        });
        let saving_of = |(plain, folded): (Cost, Cost)| plain.total(points) - folded.total(points);
        let cheaper = |pair: (Cost, Cost)| saving_of(pair) > 0.0;
        let plan = FoldPlan {
            shape_scores: cheaper(shape),
            handles: cheaper(handles),
            mlp_input: mlp.is_some_and(cheaper),
        };
        let saving: f64 = [
            (plan.shape_scores, Some(shape)),
            (plan.handles, Some(handles)),
            (plan.mlp_input, mlp),
        ]
        .into_iter()
        .filter_map(|(used, pair)| pair.filter(|_| used))
        .map(saving_of)
        .sum();
        (saving >= MIN_SAVING * self.unfolded_cost(w, k, t, e).total(points)).then_some(plan)
    }

    /// The layer-by-layer path's multiply-adds (the dominant GEMMs).
    fn unfolded_cost(&self, w: f64, k: f64, t: f64, e: f64) -> Cost {
        let [_, ffn] = shape(&self.point_to_shape.ffn_in.weight);
        let ffn = 2.0 * w * ffn as f64;
        let attention = |context: f64| 2.0 * w * w + 2.0 * w * context;
        let mlp: f64 = self.mlp.iter().map(|l| shape(&l.weight)).map(|[a, b]| (a * b) as f64).sum();
        Cost { per_point: e * w + attention(k) + attention(t) + 2.0 * ffn + mlp, per_shape: 0.0 }
    }

    /// [`Self::weights`] with the folds of `plan` (see the module docs).
    ///
    /// # Shapes
    /// - context: from [`Self::context`]; points: `[N, 3]`; output: `[N, m]`
    pub fn weights_folded(
        &self,
        context: &(Tensor<3>, Tensor<3>),
        points: Tensor<2>,
        plan: FoldPlan,
    ) -> Tensor<2> {
        let (lat, handles) = context;
        let features = self.embedding.forward(points);
        let g = self.point_in.forward(features.clone());
        let x = if plan.shape_scores {
            g.clone() + self.folded_shape_attention(&features, &g, lat.clone())
        } else {
            self.point_to_shape.attend(g.clone().unsqueeze_dim(0), Some(lat.clone())).squeeze_dim(0)
        };
        let x = self.point_to_shape.feed_forward(x);
        let x = if plan.handles {
            x.clone() + self.folded_handle_attention(x, handles.clone())
        } else {
            self.point_to_handles.attend(x.unsqueeze_dim(0), Some(handles.clone())).squeeze_dim(0)
        };
        let p = self.point_to_handles.feed_forward(x);
        match self.mlp.split_first() {
            // A residual first layer (m₁ = 2w) needs [g, p] itself.
            Some((first, rest))
                if plan.mlp_input && shape(&first.weight)[0] != shape(&first.weight)[1] =>
            {
                let w1 = first.weight.val();
                let [rows, cols] = w1.dims();
                let width = rows / 2;
                let w1_g = w1.clone().slice([0..width, 0..cols]);
                let w1_p = w1.slice([width..rows, 0..cols]);
                let e_weight = self.point_in.weight.val().matmul(w1_g.clone());
                let e_bias = bias(&self.point_in).unsqueeze_dim(0).matmul(w1_g)
                    + bias(first).unsqueeze_dim(0);
                let h = elu(features.matmul(e_weight) + p.matmul(w1_p) + e_bias, 1.0);
                self.mlp_output(h, rest.iter())
            }
            _ => self.mlp_output(Tensor::cat(vec![g, p], 1), self.mlp.iter()),
        }
    }

    /// The point → shape attention's output (before the residual), scores folded through
    /// the embedding: `(e S + s)/σ(g) + t` per head.
    ///
    /// # Shapes
    /// - features: `[N, e]`, g: `[N, w]`, lat: `[1, K, w]`; output: `[N, w]`
    fn folded_shape_attention(
        &self,
        features: &Tensor<2>,
        g: &Tensor<2>,
        lat: Tensor<3>,
    ) -> Tensor<2> {
        let block = &self.point_to_shape;
        let mha = &block.attention;
        let (heads, d) = (mha.n_heads, mha.d_k);
        let [n, w] = g.dims();
        let kv: Tensor<2> = block.norm_context.forward(lat).squeeze_dim(0); // [K, w]
        let key = mha.key.forward(kv.clone());
        let value = mha.value.forward(kv);
        // σ of LN(g), from g itself (its centring is folded into P′, b′ below).
        let centred = g.clone() - g.clone().mean_dim(1);
        let inv_sigma =
            centred.powi_scalar(2).mean_dim(1).add_scalar(LAYER_NORM_EPSILON).sqrt().recip(); // [N, 1]
        let gamma = block.norm_query.gamma.val().unsqueeze_dim(0); // [1, w]
        let beta = block.norm_query.beta.as_ref().map(|b| b.val().unsqueeze_dim(0));
        let p_weight = self.point_in.weight.val();
        let p_bias = bias(&self.point_in).unsqueeze_dim(0);
        let wq = mha.query.weight.val();
        let a = (p_weight.clone() - p_weight.mean_dim(1)) * gamma.clone(); // P′ diag(γ), [e, w]
        let a_bias = (p_bias.clone() - p_bias.mean_dim(1)) * gamma; // b′ diag(γ), [1, w]
        let constant = match beta {
            Some(beta) => beta.matmul(wq.clone()) + bias(&mha.query).unsqueeze_dim(0),
            None => bias(&mha.query).unsqueeze_dim(0),
        }; // [1, w]
        let key_t = split_heads(key, heads, d).swap_dims(1, 2); // [H, d, K]
        let fold = |x: Tensor<2>| against_keys(x, &key_t); // [H, r, K]
        // Every head's scores are [e/σ, 1/σ, 1] · [S_h; s_h; t_h]: an attention whose query
        // is the same short row for every head and whose keys are the folded columns, run
        // by the backend's fused (flash) attention, so the N × H·K scores never exist whole.
        let folded = Tensor::cat(
            vec![fold(a.matmul(wq.clone())), fold(a_bias.matmul(wq)), fold(constant)],
            1,
        ); // [H, e + 2, K]
        let ones = Tensor::ones([n, 1], &g.device());
        let rows = Tensor::cat(vec![features.clone() * inv_sigma.clone(), inv_sigma, ones], 1);
        let [_, width] = rows.dims();
        let query = rows.reshape([1, 1, n, width]).expand([1, heads, n, width]);
        let keys = folded.swap_dims(1, 2).unsqueeze_dim(0); // [1, H, K, e + 2]
        let values = split_heads(value, heads, d).unsqueeze_dim(0); // [1, H, K, d]
        let options = AttentionModuleOptions { scale: Some(1.0), ..Default::default() };
        let context = burn::tensor::module::attention(query, keys, values, None, None, options)
            .squeeze_dim::<3>(0) // [H, N, d]
            .swap_dims(0, 1)
            .reshape([n, w]);
        mha.output.forward(context)
    }

    /// The point → handle attention's output (before the residual) as two matrices per
    /// shape: scores `LN(x) Q + q`, `[N, H·T]`, and values `softmax · M + b_o`.
    ///
    /// # Shapes
    /// - x: `[N, w]`, handles: `[1, T, w]`; output: `[N, w]`
    fn folded_handle_attention(&self, x: Tensor<2>, handles: Tensor<3>) -> Tensor<2> {
        let block = &self.point_to_handles;
        let mha = &block.attention;
        let (heads, d) = (mha.n_heads, mha.d_k);
        let [n, w] = x.dims();
        let kv: Tensor<2> = block.norm_context.forward(handles).squeeze_dim(0); // [T, w]
        let [t, _] = kv.dims();
        let key_t = split_heads(mha.key.forward(kv.clone()), heads, d).swap_dims(1, 2); // [H, d, T]
        let value = split_heads(mha.value.forward(kv), heads, d); // [H, T, d]
        // [r, w] ↦ [r, H·T], head major.
        let fold = |x: Tensor<2>| {
            let [r, _] = x.dims();
            against_keys(x, &key_t).swap_dims(0, 1).reshape([r, heads * t])
        };
        let query = fold(mha.query.weight.val()); // [w, H·T]
        let query_bias = fold(bias(&mha.query).unsqueeze_dim(0)); // [1, H·T]
        // Head h's rows of W_o, [H, d, w]: Σ_h P_h V_h W_o,h = P · (V_h W_o,h stacked).
        let out = mha.output.weight.val().reshape([heads, d, w]);
        let mixed = value.matmul(out).reshape([heads * t, w]); // [H·T, w]
        let scores = block.norm_query.forward(x).matmul(query) + query_bias;
        let weights = softmax(scores.reshape([n, heads, t]), 2).reshape([n, heads * t]);
        weights.matmul(mixed) + bias(&mha.output).unsqueeze_dim(0)
    }
}

/// x ↦ per head x_h K_hᵀ/√d: `[r, H·d]` against keys `[H, d, L]` gives `[H, r, L]`, the
/// scores of queries x.
fn against_keys(x: Tensor<2>, key_t: &Tensor<3>) -> Tensor<3> {
    let [heads, d, _] = key_t.dims();
    split_heads(x, heads, d).matmul(key_t.clone()).mul_scalar(1.0 / (d as f64).sqrt())
}

/// A weight's shape without initialising it: a lazy parameter's first access draws from the
/// device's seeded generator, so a cost query must not change the order of those draws
/// (it would change a seeded model's initial weights).
fn shape(weight: &burn::module::Param<Tensor<2>>) -> [usize; 2] {
    let s = weight.lazy_shape();
    [s[0], s[1]]
}

/// `[r, H·d]` → `[H, r, d]`.
fn split_heads(x: Tensor<2>, heads: usize, d: usize) -> Tensor<3> {
    let [r, _] = x.dims();
    x.reshape([r, heads, d]).swap_dims(0, 1)
}

/// A linear layer's bias, or zeros.
fn bias(linear: &burn::nn::Linear) -> Tensor<1> {
    match &linear.bias {
        Some(b) => b.val(),
        None => {
            let [_, out] = linear.weight.dims();
            Tensor::zeros([out], &linear.weight.device())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{DecoderConfig, FfnActivation, SkinningFieldConfig};
    use burn::tensor::Distribution;

    fn small(ratio: usize, activation: FfnActivation, mlp: Vec<usize>) -> DecoderConfig {
        DecoderConfig {
            handles: 5,
            handle_tokens: 4,
            fourier_frequencies: 3,
            width: 32,
            heads: 4,
            ffn_ratio: ratio,
            ffn_activation: activation,
            mlp,
            oni: true,
            oni_iterations: 5,
            per_object: None,
        }
    }

    fn values(t: Tensor<2>) -> Vec<f32> {
        t.into_data().convert::<f32>().try_into_vec::<f32>().unwrap()
    }

    fn inputs(device: &Device, n: usize) -> (Tensor<3>, Tensor<2>) {
        let latents = Tensor::<3>::random([1, 16, 24], Distribution::Normal(0.0, 1.0), device);
        let points = Tensor::<2>::random([n, 3], Distribution::Uniform(-1.0, 1.0), device);
        (latents, points)
    }

    /// Every combination of folds gives the layer-by-layer weights to 1e-5 of their largest
    /// magnitude, for the release's FFN (1×, ReLU) and ours (4×, GELU), with a residual
    /// first MLP layer (which must not fold) and without.
    #[test]
    fn every_fold_reproduces_the_layer_by_layer_path() {
        let device = physskin_testkit::test_device();
        device.seed(5);
        for config in [
            small(1, FfnActivation::Relu, vec![48, 48]),
            small(4, FfnActivation::Gelu, vec![64, 40]),
            small(1, FfnActivation::Gelu, vec![]),
        ] {
            let decoder = SkinningDecoder::init(&config, 24, &device);
            let (latents, points) = inputs(&device, 37);
            let context = decoder.context(latents);
            let reference = values(decoder.weights_unfolded(&context, points.clone()));
            let scale = reference.iter().fold(0f32, |m, v| m.max(v.abs()));
            assert!(scale > 1e-3, "degenerate reference");
            for bits in 0..8u8 {
                let plan = FoldPlan {
                    shape_scores: bits & 1 != 0,
                    handles: bits & 2 != 0,
                    mlp_input: bits & 4 != 0,
                };
                let folded = values(decoder.weights_folded(&context, points.clone(), plan));
                let worst =
                    reference.iter().zip(&folded).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
                assert!(worst <= 1e-5 * scale, "{config:?} {plan:?}: off by {worst} of {scale}");
            }
        }
    }

    /// The folded path's gradients (what training steps with) equal the layer-by-layer
    /// path's for every parameter the folds touch, to 1e-4 of the largest.
    #[test]
    fn the_folded_path_has_the_same_gradients() {
        let device = physskin_testkit::test_device().autodiff();
        device.seed(6);
        let config = small(1, FfnActivation::Relu, vec![48, 48]);
        let decoder = SkinningDecoder::init(&config, 24, &device);
        let (latents, points) = inputs(&device, 23);
        let plan = FoldPlan { shape_scores: true, handles: true, mlp_input: true };
        let grads = |folded: bool| {
            let context = decoder.context(latents.clone());
            let w = if folded {
                decoder.weights_folded(&context, points.clone(), plan)
            } else {
                decoder.weights_unfolded(&context, points.clone())
            };
            let grads = w.powi_scalar(2).sum().backward();
            let pick =
                |p: &burn::module::Param<Tensor<2>>| values(p.grad(&grads).expect("a gradient"));
            [
                pick(&decoder.point_in.weight),
                pick(&decoder.point_to_shape.attention.query.weight),
                pick(&decoder.point_to_shape.attention.key.weight),
                pick(&decoder.point_to_handles.attention.output.weight),
                pick(&decoder.mlp[0].weight),
            ]
        };
        let (plain, folded) = (grads(false), grads(true));
        for (i, (a, b)) in plain.iter().zip(&folded).enumerate() {
            let scale = a.iter().fold(0f32, |m, v| m.max(v.abs()));
            let worst = a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max);
            assert!(scale > 0.0 && worst <= 1e-4 * scale, "parameter {i}: {worst} of {scale}");
        }
    }

    /// The paper preset folds all three at 10k points; the tiny preset (the shipped model)
    /// stays layer by layer, and so does a call too small to pay for the folds. Asking
    /// initialises nothing.
    #[test]
    fn folds_are_chosen_by_cost() {
        let device = physskin_testkit::test_device();
        let plan = |config: SkinningFieldConfig, n: usize| {
            let decoder = SkinningDecoder::init(&config.decoder, config.encoder.width, &device);
            let d = &config.decoder;
            let context = (
                Tensor::<3>::zeros([1, config.encoder.latents, d.width], &device),
                Tensor::<3>::zeros([1, d.handle_tokens, d.width], &device),
            );
            let plan = decoder.fold_plan(&context, n);
            // The query leaves lazy parameters alone (their seeded draws keep their order).
            assert!(!decoder.point_in.weight.is_initialized());
            assert!(!decoder.mlp[0].weight.is_initialized());
            plan
        };
        let all = FoldPlan { shape_scores: true, handles: true, mlp_input: true };
        assert_eq!(plan(SkinningFieldConfig::paper(), 10_000), Some(all));
        assert_eq!(plan(SkinningFieldConfig::tiny(), 10_000), None);
        assert_eq!(plan(SkinningFieldConfig::paper(), 1), None);
    }
}
