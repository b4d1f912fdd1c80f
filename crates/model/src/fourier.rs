use burn::prelude::*;

/// γ(x) = [x, sin(2^k π x), cos(2^k π x)] for k < frequencies (PAPER.md §2). No parameters.
#[derive(Module, Debug)]
pub struct FourierEmbedding {
    /// Number of octaves.
    pub frequencies: usize,
}

impl FourierEmbedding {
    /// Output width for 3D input: 3 + 6 · frequencies.
    pub fn output_width(&self) -> usize {
        3 + 6 * self.frequencies
    }

    /// # Shapes
    /// - x: `[N, 3]`
    /// - output: `[N, 3 + 6F]`
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let mut parts = vec![x.clone()];
        for k in 0..self.frequencies {
            let scaled = x.clone().mul_scalar((1u64 << k) as f64 * std::f64::consts::PI);
            parts.push(scaled.clone().sin());
            parts.push(scaled.cos());
        }
        Tensor::cat(parts, 1)
    }
}
