use burn::module::Param;
use burn::nn::LinearConfig;
use burn::prelude::*;

/// A linear layer whose weight rows are orthonormalised by ONI (Huang et al. 2020;
/// PAPER.md §2): Zc = V − row means, S = Zc Zcᵀ + 1e-5 I, n = ‖S‖_F, S ← S/n, B ← I,
/// T times B ← 1.5 B − 0.5 B³ S, W = B Zc / √n. Gradients flow through the iteration.
#[derive(Module, Debug)]
pub struct OniLinear {
    /// V, `[out, in]` (rows are the output units).
    pub weight: Param<Tensor<2>>,
    /// Bias `[out]`.
    pub bias: Param<Tensor<1>>,
    /// T, Newton iterations.
    pub iterations: usize,
}

impl OniLinear {
    /// `d_in → d_out` with `iterations` Newton steps, initialised like burn's Linear.
    pub fn init(d_in: usize, d_out: usize, iterations: usize, device: &Device) -> Self {
        let init = LinearConfig::new(d_in, d_out).initializer;
        OniLinear {
            weight: init.init_with([d_out, d_in], Some(d_in), Some(d_out), device),
            bias: init.init_with([d_out], Some(d_in), Some(d_out), device),
            iterations,
        }
    }

    /// The orthonormalised weight W, `[out, in]` with W Wᵀ ≈ I (for out ≤ in).
    pub fn orthogonal_weight(&self) -> Tensor<2> {
        let v = self.weight.val();
        let [m, _] = v.dims();
        let device = v.device();
        let zc = v.clone() - v.mean_dim(1);
        let s = zc.clone().matmul(zc.clone().transpose())
            + Tensor::<2>::eye(m, &device).mul_scalar(1e-5);
        let norm = s.clone().powi_scalar(2).sum().sqrt(); // [1]
        let s = s / norm.clone().reshape([1, 1]);
        let mut b = Tensor::<2>::eye(m, &device);
        for _ in 0..self.iterations {
            let b3 = b.clone().matmul(b.clone()).matmul(b.clone());
            b = b.mul_scalar(1.5) - b3.matmul(s.clone()).mul_scalar(0.5);
        }
        b.matmul(zc) / norm.sqrt().reshape([1, 1])
    }

    /// # Shapes
    /// - x: `[N, in]`, output: `[N, out]`
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        x.matmul(self.orthogonal_weight().transpose()) + self.bias.val().unsqueeze_dim(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_orthonormal_at_five_iterations() {
        let device = physskin_testkit::test_device();
        device.seed(5);
        let oni = OniLinear::init(512, 16, 5, &device);
        let w = oni.orthogonal_weight();
        let dev = w.clone().matmul(w.transpose()) - Tensor::<2>::eye(16, &device);
        let f = dev.powi_scalar(2).sum().sqrt().into_scalar::<f32>();
        assert!(f < 1e-3, "‖W Wᵀ − I‖_F = {f}");
    }

    #[test]
    fn gradient_through_oni_matches_finite_differences() {
        let device = physskin_testkit::test_device().autodiff();
        device.seed(9);
        let oni = OniLinear::init(12, 4, 5, &device);
        // f(V) = Σ W ∘ R for a fixed R.
        let r = Tensor::<2>::random([4, 12], burn::tensor::Distribution::Normal(0.0, 1.0), &device);
        let f = |o: &OniLinear| (o.orthogonal_weight() * r.clone()).sum();
        let loss = f(&oni);
        let grads = loss.backward();
        let g = oni
            .weight
            .val()
            .grad(&grads)
            .unwrap()
            .into_data()
            .convert::<f32>()
            .try_into_vec::<f32>()
            .unwrap();
        let v =
            oni.weight.val().detach().into_data().convert::<f32>().try_into_vec::<f32>().unwrap();
        let h = 1e-2f32;
        for idx in [0usize, 5, 13, 30, 47] {
            let eval = |delta: f32| {
                let mut w = v.clone();
                w[idx] += delta;
                let t = Tensor::<2>::from_data(burn::tensor::TensorData::new(w, [4, 12]), &device);
                let o = OniLinear {
                    weight: Param::from_tensor(t),
                    bias: oni.bias.clone(),
                    iterations: 5,
                };
                f(&o).into_scalar::<f32>()
            };
            let fd = (eval(h) - eval(-h)) / (2.0 * h);
            assert!(
                (fd - g[idx]).abs() < 2e-2 * (1.0 + fd.abs()),
                "dV[{idx}]: autodiff {} vs fd {fd}",
                g[idx]
            );
        }
    }
}
