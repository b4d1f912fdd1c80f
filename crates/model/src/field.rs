use burn::prelude::*;

use crate::{PointEncoder, SkinningFieldConfig, WeightDecoder};

/// The skinning field W(X; shape): encoder + decoder (PAPER.md §2).
#[derive(Module, Debug)]
pub struct SkinningField {
    /// Surface samples → shape code.
    pub encoder: PointEncoder,
    /// (code, X) → raw weights.
    pub decoder: WeightDecoder,
    /// m, the learned columns.
    pub handles: usize,
}

impl SkinningField {
    /// Builds the field on `device` (any backend, with or without autodiff).
    pub fn init(config: &SkinningFieldConfig, device: &Device) -> Self {
        SkinningField {
            encoder: PointEncoder::init(config, device),
            decoder: WeightDecoder::init(config, device),
            handles: config.handles,
        }
    }

    /// # Shapes
    /// - surface: `[S, 6]` points + normals (normalised frame)
    /// - output: `[1, code_width]`
    pub fn encode(&self, surface: Tensor<2>) -> Tensor<2> {
        self.encoder.forward(surface)
    }

    /// # Shapes
    /// - code: `[1, code_width]`, points: `[N, 3]`
    /// - output: `[N, m]` raw signed weights
    pub fn decode(&self, code: Tensor<2>, points: Tensor<2>) -> Tensor<2> {
        self.decoder.forward(code, points)
    }
}

/// ℓ2 norm of each column over the rows (+1e-8), the on-the-fly normalisation of
/// PAPER.md §2.
///
/// # Shapes
/// - raw: `[N, m]`
/// - output: `[1, m]`
pub fn column_norms(raw: Tensor<2>) -> Tensor<2> {
    raw.powi_scalar(2).sum_dim(0).sqrt().add_scalar(1e-8)
}

/// Appends the constant rigid column (PAPER.md §1): `value` everywhere.
///
/// # Shapes
/// - weights: `[N, m]`
/// - output: `[N, m + 1]`
pub fn append_rigid_column(weights: Tensor<2>, value: f64) -> Tensor<2> {
    let [n, _] = weights.dims();
    let device = weights.device();
    Tensor::cat(vec![weights, Tensor::full([n, 1], value, &device)], 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::TensorData;

    #[test]
    fn shapes_and_determinism() {
        let device = Device::flex();
        device.seed(7);
        let cfg = SkinningFieldConfig::tiny();
        let field = SkinningField::init(&cfg, &device);
        let surface = Tensor::<2>::from_data(
            TensorData::new(
                (0..60).map(|i| (i as f32 * 0.37).sin()).collect::<Vec<f32>>(),
                [10, 6],
            ),
            &device,
        );
        let code = field.encode(surface);
        assert_eq!(code.dims(), [1, cfg.code_width]);
        let pts = Tensor::<2>::from_data(
            TensorData::new(vec![0.1f32, -0.2, 0.3, 0.5, 0.5, -0.5], [2, 3]),
            &device,
        );
        let w = field.decode(code.clone(), pts.clone());
        assert_eq!(w.dims(), [2, cfg.handles]);
        let w2 = field.decode(code, pts);
        assert_eq!(w.into_data(), w2.into_data());
        let norms = column_norms(Tensor::<2>::from_data(
            TensorData::new(vec![3.0f32, 0.0, 4.0, 1.0], [2, 2]),
            &device,
        ));
        let v = norms.into_data().try_to_vec::<f32>().unwrap();
        assert!((v[0] - 5.0).abs() < 1e-5 && (v[1] - 1.0).abs() < 1e-5);
    }
}
