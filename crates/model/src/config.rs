//! Sizes of the network (PAPER.md §2). Every size is a field; presets are named
//! constructors (`tiny`, `small`, `paper`), serialised into run configs and exports.

use serde::{Deserialize, Serialize};

/// How the encoder's latent queries are formed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LatentQueries {
    /// A learnable `latents × width` array (permutation-invariant encoder).
    Learned,
    /// The embeddings of `latents` input points chosen by farthest-point sampling.
    Fps,
}

/// The perceiver shape encoder (PAPER.md §2, Michelangelo-style).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EncoderConfig {
    /// Surface samples (with normals) the encoder reads.
    pub input_points: usize,
    /// Fourier octaves of the point embedding (input concatenated).
    pub fourier_frequencies: usize,
    /// K, the number of latents.
    pub latents: usize,
    /// Width of every latent and attention layer.
    pub width: usize,
    /// Attention heads (must divide `width`).
    pub heads: usize,
    /// Self-attention blocks after the cross-attention.
    pub layers: usize,
    /// Learned or FPS latent queries.
    pub queries: LatentQueries,
    /// Per-head radii of the latents' cross-attention to the input points (a
    /// [`locality_bias`](crate::locality_bias); 0 = a global head), FPS queries only; empty:
    /// every head global, the perceiver as published.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub locality: Vec<f64>,
}

/// The skinning decoder with its ONI last layer (PAPER.md §2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DecoderConfig {
    /// m, learned weight columns (the rigid column comes on top).
    pub handles: usize,
    /// Learnable handle tokens that cross-attend to the shape latents.
    pub handle_tokens: usize,
    /// Fourier octaves of the query-point embedding γ(X).
    pub fourier_frequencies: usize,
    /// Width of the attention layers (the encoder's latents are projected to it).
    pub width: usize,
    /// Attention heads (must divide `width`).
    pub heads: usize,
    /// The FFN width of the decoder's attention blocks, in multiples of `width`: 4 in the
    /// tiny and small presets, 1 in the release (its model.py gives every decoder block
    /// a 768-wide ReLU FFN), and so in `paper`.
    #[serde(default = "default_ffn_ratio", skip_serializing_if = "is_default_ffn_ratio")]
    pub ffn_ratio: usize,
    /// The FFN's activation (GELU, or the release's ReLU).
    #[serde(default, skip_serializing_if = "FfnActivation::is_gelu")]
    pub ffn_activation: FfnActivation,
    /// Hidden sizes of the residual ELU MLP on [γ(X) projected, F_p].
    pub mlp: Vec<usize>,
    /// Orthogonalise the last layer by ONI (the "w/o ONI" ablation turns this off).
    pub oni: bool,
    /// Newton iterations of ONI.
    pub oni_iterations: usize,
    /// Replace the shape-conditioned network by a per-object MLP on X alone (the
    /// Simplicits baseline, PAPER.md §6): trained on one shape, it ignores the latents.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub per_object: Option<PerObjectConfig>,
}

/// The activation inside the decoder blocks' FFN.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FfnActivation {
    /// GELU (the transformer default; every run before the `paper` preset matched the release).
    #[default]
    Gelu,
    /// ReLU (the release's decoder).
    Relu,
}

impl FfnActivation {
    fn is_gelu(&self) -> bool {
        *self == FfnActivation::Gelu
    }
}

fn default_ffn_ratio() -> usize {
    4
}

fn is_default_ffn_ratio(ratio: &usize) -> bool {
    *ratio == default_ffn_ratio()
}

/// Kaolin Simplicits' per-object network: X → Linear(width) ELU, `layers` × (Linear(width)
/// ELU), → m (the last layer ONI or plain, as `oni` says; Simplicits' own is plain).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerObjectConfig {
    /// Hidden width.
    pub width: usize,
    /// Hidden width × width layers after the first.
    pub layers: usize,
}

/// Encoder + decoder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SkinningFieldConfig {
    /// `[model.encoder]`.
    pub encoder: EncoderConfig,
    /// `[model.decoder]`.
    pub decoder: DecoderConfig,
}

impl SkinningFieldConfig {
    /// Trains on a 2-core CPU: pre-training in minutes, PISSL in under an hour.
    pub fn tiny() -> Self {
        SkinningFieldConfig {
            // FPS queries and 4 octaves learn occupancy fastest at this size (measured: val IoU
            // 0.51 vs 0.38 for learned queries with 8 octaves after 1500 steps). 128 local
            // latents on 2048 points: held-out volume IoU 0.924 after 1500 steps against
            // 0.870 for 32 on 512 (both with the local quadric occupancy decoder).
            encoder: EncoderConfig {
                input_points: 2048,
                fourier_frequencies: 4,
                latents: 128,
                width: 64,
                heads: 4,
                layers: 2,
                queries: LatentQueries::Fps,
                locality: vec![0.08, 0.16, 0.32, 0.0],
            },
            decoder: DecoderConfig {
                handles: 8,
                handle_tokens: 16,
                fourier_frequencies: 6,
                width: 64,
                heads: 4,
                ffn_ratio: 4,
                ffn_activation: FfnActivation::Gelu,
                mlp: vec![128, 128],
                oni: true,
                oni_iterations: 5,
                per_object: None,
            },
        }
    }

    /// A middle size for a single GPU.
    pub fn small() -> Self {
        SkinningFieldConfig {
            encoder: EncoderConfig {
                input_points: 2048,
                fourier_frequencies: 8,
                latents: 128,
                width: 256,
                heads: 8,
                layers: 4,
                queries: LatentQueries::Learned,
                locality: Vec::new(),
            },
            decoder: DecoderConfig {
                handles: 16,
                handle_tokens: 32,
                fourier_frequencies: 8,
                width: 256,
                heads: 8,
                ffn_ratio: 4,
                ffn_activation: FfnActivation::Gelu,
                mlp: vec![512, 256],
                oni: true,
                oni_iterations: 5,
                per_object: None,
            },
        }
    }

    /// The release's sizes (PAPER.md §2): 4096 points, 256 × 768 latents, 12 heads,
    /// 8 encoder layers; decoder width 768, 32 handle tokens, 1× ReLU FFNs in the decoder
    /// blocks (the release's model.py at 4fe89cc), MLP 1536 → 512 → 512 → m.
    pub fn paper() -> Self {
        SkinningFieldConfig {
            encoder: EncoderConfig {
                input_points: 4096,
                fourier_frequencies: 8,
                latents: 256,
                width: 768,
                heads: 12,
                layers: 8,
                queries: LatentQueries::Learned,
                locality: Vec::new(),
            },
            decoder: DecoderConfig {
                handles: 16,
                handle_tokens: 32,
                fourier_frequencies: 8,
                width: 768,
                heads: 12,
                ffn_ratio: 1,
                ffn_activation: FfnActivation::Relu,
                mlp: vec![512, 512],
                oni: true,
                oni_iterations: 5,
                per_object: None,
            },
        }
    }

    /// A preset by name.
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "tiny" => Some(Self::tiny()),
            "small" => Some(Self::small()),
            "paper" => Some(Self::paper()),
            _ => None,
        }
    }

    /// m.
    pub fn handles(&self) -> usize {
        self.decoder.handles
    }

    /// The number of trainable values the network has, computed from the sizes alone (in
    /// u128, saturating), so a reader can compare a header's claim against the bytes it
    /// actually holds before allocating anything. Checked against burn's `num_params`.
    pub fn parameter_count(&self) -> u128 {
        let linear = |i: usize, o: usize| (i as u128).saturating_mul(o as u128) + o as u128;
        // Three LayerNorms (γ, β), Q/K/V/O projections and an r× FFN (see AttentionBlock):
        // 6w + 4(w² + w) + (r w² + r w) + (r w² + w).
        let block_with = |w: usize, r: usize| {
            let (w, r) = (w as u128, r as u128);
            w.saturating_mul(w)
                .saturating_mul(r.saturating_mul(2).saturating_add(4))
                .saturating_add(w.saturating_mul(r.saturating_add(11)))
        };
        let block = |w: usize| block_with(w, 4);
        let e = &self.encoder;
        let d = &self.decoder;
        let fourier = |f: usize| 3 + 6 * f;
        let encoder = linear(fourier(e.fourier_frequencies) + 3, e.width)
            .saturating_add((e.latents as u128).saturating_mul(e.width as u128))
            .saturating_add(block(e.width).saturating_mul(e.layers as u128 + 1))
            .saturating_add(2 * e.width as u128);
        let mut dims = vec![2 * d.width];
        dims.extend(&d.mlp);
        let mlp = dims.windows(2).fold(0u128, |acc, w| acc.saturating_add(linear(w[0], w[1])));
        let last = dims.last().copied().unwrap_or(2 * d.width);
        let decoder = linear(e.width, d.width)
            .saturating_add(block_with(d.width, d.ffn_ratio).saturating_mul(4))
            .saturating_add((d.handle_tokens as u128).saturating_mul(d.width as u128))
            .saturating_add(linear(fourier(d.fourier_frequencies), d.width))
            .saturating_add(mlp)
            .saturating_add(linear(last, d.handles));
        encoder.saturating_add(decoder)
    }

    /// Names the first size that cannot build a network, with its key path.
    pub fn check(&self) -> Result<(), String> {
        let e = &self.encoder;
        let d = &self.decoder;
        for (k, v) in [
            ("model.encoder.input_points", e.input_points),
            ("model.encoder.latents", e.latents),
            ("model.encoder.width", e.width),
            ("model.encoder.heads", e.heads),
            ("model.decoder.handles", d.handles),
            ("model.decoder.handle_tokens", d.handle_tokens),
            ("model.decoder.width", d.width),
            ("model.decoder.heads", d.heads),
            ("model.decoder.ffn_ratio", d.ffn_ratio),
        ] {
            if v == 0 {
                return Err(format!("{k} = 0; it must be at least 1"));
            }
        }
        if !e.width.is_multiple_of(e.heads) {
            return Err(format!(
                "model.encoder.heads = {} must divide model.encoder.width = {}",
                e.heads, e.width
            ));
        }
        if !d.width.is_multiple_of(d.heads) {
            return Err(format!(
                "model.decoder.heads = {} must divide model.decoder.width = {}",
                d.heads, d.width
            ));
        }
        if e.queries == LatentQueries::Fps && e.latents > e.input_points {
            return Err(format!(
                "model.encoder.latents = {} exceeds input_points = {} (FPS queries)",
                e.latents, e.input_points
            ));
        }
        check_locality("model.encoder.locality", &e.locality, e)?;
        check_octaves("model.encoder.fourier_frequencies", e.fourier_frequencies)?;
        check_octaves("model.decoder.fourier_frequencies", d.fourier_frequencies)?;
        if d.mlp.contains(&0) {
            return Err("model.decoder.mlp has a zero-width layer".into());
        }
        if d.oni && d.oni_iterations == 0 {
            return Err("model.decoder.oni_iterations = 0 with oni = true".into());
        }
        if let Some(p) = &d.per_object
            && p.width == 0
        {
            return Err("model.decoder.per_object.width = 0; it must be at least 1".into());
        }
        Ok(())
    }
}

/// Fourier octaves under `key`: at most 16, as 2^16 π already exhausts f32's precision.
pub(crate) fn check_octaves(key: &str, octaves: usize) -> Result<(), String> {
    if octaves > 16 {
        return Err(format!("{key} = {octaves} exceeds 16 (2^16 π overflows f32 precision)"));
    }
    Ok(())
}

/// Per-head attention radii under `key` (a [`locality_bias`](crate::locality_bias)); empty
/// is global attention. Otherwise: one radius per head of `encoder`, each finite and ≥ 0,
/// and FPS latents to measure distances from. The encoder's cross-attention and the
/// occupancy decoder's attention share these rules.
pub(crate) fn check_locality(
    key: &str,
    radii: &[f64],
    encoder: &EncoderConfig,
) -> Result<(), String> {
    if radii.is_empty() {
        return Ok(());
    }
    if radii.len() != encoder.heads {
        return Err(format!(
            "{key} has {} radii; give one per head (model.encoder.heads = {})",
            radii.len(),
            encoder.heads
        ));
    }
    if let Some(r) = radii.iter().find(|r| !(r.is_finite() && **r >= 0.0)) {
        return Err(format!("{key} holds {r}; a radius is ≥ 0 (0 = a global head)"));
    }
    if encoder.queries != LatentQueries::Fps {
        return Err(format!(
            "{key} needs model.encoder.queries = \"fps\" (learned latents have no positions)"
        ));
    }
    Ok(())
}
