use serde::{Deserialize, Serialize};

/// Sizes of the skinning field. Every size is a field here (no loose defaults); presets are
/// named constructors. Serialised into run configs and exported models.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SkinningFieldConfig {
    /// m, the learned handles (the rigid column comes on top).
    pub handles: usize,
    /// Fourier frequencies of the position embedding (2^k π, k < this), PAPER.md §2.
    pub fourier_frequencies: usize,
    /// Hidden width of the per-point shape encoder.
    pub encoder_width: usize,
    /// Length of the shape code.
    pub code_width: usize,
    /// Hidden width of the weight decoder.
    pub decoder_width: usize,
    /// Residual ELU blocks in the decoder.
    pub decoder_blocks: usize,
}

impl SkinningFieldConfig {
    /// Small enough to train in minutes on a 2-core CPU; the walking skeleton's network.
    pub fn tiny() -> Self {
        SkinningFieldConfig {
            handles: 8,
            fourier_frequencies: 6,
            encoder_width: 64,
            code_width: 64,
            decoder_width: 128,
            decoder_blocks: 2,
        }
    }

    /// Names the first size that cannot build a network.
    pub fn check(&self) -> Result<(), String> {
        for (name, v) in [
            ("handles", self.handles),
            ("encoder_width", self.encoder_width),
            ("code_width", self.code_width),
            ("decoder_width", self.decoder_width),
        ] {
            if v == 0 {
                return Err(format!("model.{name} = 0; it must be at least 1"));
            }
        }
        if self.fourier_frequencies > 16 {
            return Err(format!(
                "model.fourier_frequencies = {} exceeds 16 (2^16 π overflows f32 precision)",
                self.fourier_frequencies
            ));
        }
        Ok(())
    }
}
