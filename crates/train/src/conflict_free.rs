//! ConFIG (Liu et al., "ConFIG: Towards Conflict-free Training of Physics Informed Neural
//! Networks"; PAPER.md §3) as a wrapper around any burn optimiser: per-loss gradients are
//! flattened over all trainable parameters, combined into one conflict-free direction, and
//! handed to the inner optimiser as if they were a single gradient.

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use burn::tensor::TensorData;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// How per-loss gradients become one update.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum CombineMode {
    /// ConFIG: the minimum-norm direction with equal positive cosine to every loss gradient.
    #[serde(rename = "config")]
    ConFIG,
    /// Plain sum of the gradients (the "w/o ConFIG" ablation).
    #[serde(rename = "sum")]
    Sum,
}

/// ConFIG's combined update for gradients `g_1..g_k` (PAPER.md §3):
/// u_i = g_i/|g_i|; d = the minimum-norm solution of [u_1..u_k]ᵀ d = 1 (least squares,
/// via the pseudo-inverse of the k × k Gram matrix, so parallel or zero gradients are
/// handled); d̂ = d/|d|; update = (Σ_i g_i · d̂) d̂. A single gradient is returned unchanged.
pub fn config_direction(grads: &[&[f32]]) -> Vec<f32> {
    let k = grads.len();
    let n = grads.first().map_or(0, |g| g.len());
    if k == 0 || n == 0 {
        return vec![0.0; n];
    }
    let norms: Vec<f64> = grads
        .iter()
        .map(|g| g.iter().map(|&x| (x as f64) * (x as f64)).sum::<f64>().sqrt())
        .collect();
    let unit =
        |i: usize, j: usize| if norms[i] > 0.0 { grads[i][j] as f64 / norms[i] } else { 0.0 };
    let mut gram = DMatrix::<f64>::zeros(k, k);
    for a in 0..k {
        for b in a..k {
            let v: f64 = (0..n).map(|j| unit(a, j) * unit(b, j)).sum();
            gram[(a, b)] = v;
            gram[(b, a)] = v;
        }
    }
    // Pseudo-inverse of the Gram, dropping directions below round-off.
    let eig = gram.symmetric_eigen();
    let cutoff = 1e-10 * eig.eigenvalues.amax().max(f64::MIN_POSITIVE);
    let inv = eig.eigenvalues.map(|l| if l > cutoff { 1.0 / l } else { 0.0 });
    let coeff = &eig.eigenvectors
        * DMatrix::from_diagonal(&inv)
        * eig.eigenvectors.transpose()
        * DVector::from_element(k, 1.0);
    let mut d: Vec<f64> = (0..n).map(|j| (0..k).map(|i| coeff[i] * unit(i, j)).sum()).collect();
    let dn = d.iter().map(|x| x * x).sum::<f64>().sqrt();
    if !(dn > 0.0) {
        return vec![0.0; n];
    }
    d.iter_mut().for_each(|x| *x /= dn);
    let magnitude: f64 =
        grads.iter().map(|g| g.iter().zip(&d).map(|(&a, b)| a as f64 * b).sum::<f64>()).sum();
    d.iter().map(|x| (x * magnitude) as f32).collect()
}

/// What the combination saw at one step, for logging how much the losses conflict.
#[derive(Debug, Clone, PartialEq)]
pub struct ConflictReport {
    /// |g_i| per loss.
    pub norms: Vec<f64>,
    /// cos(g_0, g_1) (NaN with fewer than two losses).
    pub cosine: f64,
    /// |update|.
    pub update_norm: f64,
}

/// An optimiser that takes one gradient set per loss and steps its inner optimiser with
/// their combination.
pub struct ConflictFreeOptimizer {
    inner: ModuleOptimizer,
    mode: CombineMode,
}

impl ConflictFreeOptimizer {
    /// Wraps `inner` (e.g. `AdamConfig::new().init()`).
    pub fn new(inner: ModuleOptimizer, mode: CombineMode) -> Self {
        ConflictFreeOptimizer { inner, mode }
    }

    /// The wrapped optimiser, e.g. to save its state.
    pub fn inner(&self) -> &ModuleOptimizer {
        &self.inner
    }

    /// Restores the inner optimiser's state from bytes written by `inner().into_bytes()`.
    pub fn with_state(self, bytes: burn::tensor::Bytes) -> Result<Self, String> {
        // burn's loader panics on a tensor without a parameter id; a checksum-verified file
        // of ours always has them, a forged one need not, so vet the record first.
        let tensors = burn_pack::Reader::from_bytes(bytes.clone())
            .and_then(|r| r.into_tensors())
            .map_err(|e| e.to_string())?;
        for t in tensors {
            let (name, _, _, id, _) = t.into_parts().map_err(|e| e.to_string())?;
            if id.is_none() {
                return Err(format!("tensor {name:?} carries no parameter id"));
            }
        }
        let record = burn::optim::OptimizerRecord::from_bytes(bytes).map_err(|e| e.to_string())?;
        Ok(ConflictFreeOptimizer { inner: self.inner.load_record(record), mode: self.mode })
    }

    /// Combines `per_loss` gradients of `module` and applies one step at rate `lr`.
    pub fn step<M: Module>(
        &mut self,
        lr: f64,
        module: M,
        per_loss: Vec<GradientsParams>,
    ) -> (M, ConflictReport) {
        let flats: Vec<(Vec<f32>, Option<Device>)> = per_loss
            .iter()
            .map(|g| {
                let mut f = Flatten { grads: g, out: Vec::new(), device: None };
                module.visit(&mut f);
                (f.out, f.device)
            })
            .collect();
        let device = flats.iter().find_map(|f| f.1.clone());
        let views: Vec<&[f32]> = flats.iter().map(|f| f.0.as_slice()).collect();
        let norm = |v: &[f32]| v.iter().map(|&x| (x as f64).powi(2)).sum::<f64>().sqrt();
        let norms: Vec<f64> = views.iter().map(|v| norm(v)).collect();
        let cosine = if views.len() >= 2 && norms[0] > 0.0 && norms[1] > 0.0 {
            views[0].iter().zip(views[1]).map(|(&a, &b)| a as f64 * b as f64).sum::<f64>()
                / (norms[0] * norms[1])
        } else {
            f64::NAN
        };
        let combined = match self.mode {
            CombineMode::ConFIG => config_direction(&views),
            CombineMode::Sum => {
                let mut s = vec![0.0f32; views.first().map_or(0, |v| v.len())];
                for v in &views {
                    s.iter_mut().zip(*v).for_each(|(a, b)| *a += b);
                }
                s
            }
        };
        let report = ConflictReport { norms, cosine, update_norm: norm(&combined) };
        let Some(device) = device else {
            return (module, report); // no parameter received a gradient
        };
        let mut un = Unflatten { flat: &combined, at: 0, device, out: GradientsParams::new() };
        module.visit(&mut un);
        let grads = un.out;
        (self.inner.step(lr, module, grads), report)
    }
}

/// Concatenates a module's gradients in visiting order (zeros for parameters without one).
struct Flatten<'a> {
    grads: &'a GradientsParams,
    out: Vec<f32>,
    device: Option<Device>,
}

impl ModuleVisitor for Flatten<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let n = param.lazy_shape().num_elements();
        match self.grads.get::<D>(param.id) {
            Some(g) => {
                self.device.get_or_insert_with(|| g.device());
                let v = g
                    .into_data()
                    .convert::<f32>()
                    .try_into_vec::<f32>()
                    .unwrap_or_else(|_| vec![0.0; n]);
                self.out.extend(v);
            }
            None => self.out.extend(std::iter::repeat_n(0.0, n)),
        }
    }
}

/// The inverse of [`Flatten`]: registers slices of a flat vector as parameter gradients.
struct Unflatten<'a> {
    flat: &'a [f32],
    at: usize,
    device: Device,
    out: GradientsParams,
}

impl ModuleVisitor for Unflatten<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let shape = param.lazy_shape();
        let n = shape.num_elements();
        let slice = self.flat[self.at..self.at + n].to_vec();
        self.at += n;
        let t = Tensor::<D>::from_data(TensorData::new(slice, shape), &self.device);
        self.out.register::<D>(param.id, t);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dot(a: &[f32], b: &[f32]) -> f64 {
        a.iter().zip(b).map(|(&x, &y)| x as f64 * y as f64).sum()
    }

    #[test]
    fn single_gradient_is_returned_unchanged() {
        let g = [0.3f32, -1.2, 4.0, 0.0];
        let u = config_direction(&[&g]);
        for (a, b) in u.iter().zip(&g) {
            assert!((a - b).abs() < 1e-6, "{u:?}");
        }
    }

    #[test]
    fn update_never_opposes_any_gradient_and_has_equal_cosines() {
        // Strongly conflicting pair (cos ≈ −0.94) and a triple.
        let sets: Vec<Vec<Vec<f32>>> = vec![
            vec![vec![1.0, 0.1, 0.0], vec![-1.0, 0.3, 0.0]],
            vec![vec![1.0, 0.0, 0.0, 2.0], vec![0.0, 1.0, 0.0, -3.0], vec![-0.5, -0.5, 1.0, 0.0]],
            vec![vec![2.0, 0.0], vec![4.0, 0.0]], // parallel: the Gram is singular
        ];
        for set in sets {
            let views: Vec<&[f32]> = set.iter().map(|v| v.as_slice()).collect();
            let u = config_direction(&views);
            let un = dot(&u, &u).sqrt();
            assert!(un > 0.0);
            let cosines: Vec<f64> =
                views.iter().map(|g| dot(&u, g) / (un * dot(g, g).sqrt())).collect();
            for c in &cosines {
                assert!(*c >= -1e-9, "{cosines:?}");
                assert!((c - cosines[0]).abs() < 1e-5, "cosines not equal: {cosines:?}");
            }
        }
    }

    #[test]
    fn zero_gradient_is_ignored() {
        let u = config_direction(&[&[0.0, 0.0], &[0.0, 2.0]]);
        assert!((u[1] - 2.0).abs() < 1e-6 && u[0].abs() < 1e-9, "{u:?}");
    }
}
