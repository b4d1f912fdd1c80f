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

use crate::AdamSettings;

/// How per-loss gradients become one update.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum CombineMode {
    /// ConFIG: the minimum-norm direction with equal positive cosine to every loss gradient.
    #[serde(rename = "config")]
    ConFIG,
    /// M-ConFIG: one loss (and one backward) per step, cycling the losses; ConFIG of the
    /// per-loss momenta, scaled by a shared second moment (the `conflictfree` package's
    /// `PseudoMomentumOperator`), applied by plain SGD.
    #[serde(rename = "m-config")]
    MConFIG,
    /// Plain sum of the gradients (the "w/o ConFIG" ablation).
    #[serde(rename = "sum")]
    Sum,
}

impl CombineMode {
    /// The config spelling.
    pub fn name(self) -> &'static str {
        match self {
            CombineMode::ConFIG => "config",
            CombineMode::MConFIG => "m-config",
            CombineMode::Sum => "sum",
        }
    }

    /// Whether a step needs every loss's gradient (else one loss per step).
    pub fn needs_all_losses(self) -> bool {
        !matches!(self, CombineMode::MConFIG)
    }

    /// The losses (indices into the `losses` active ones) whose forwards step `step`
    /// needs: all of them for ConFIG and the sum; M-ConFIG cycles through them, one a
    /// step. burn has no retain_graph, so each is one forward and one backward.
    pub fn losses_for_step(self, step: usize, losses: usize) -> Vec<usize> {
        if self.needs_all_losses() {
            (0..losses).collect()
        } else if losses == 0 {
            Vec::new()
        } else {
            vec![step % losses]
        }
    }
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
    let dot = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(&x, &y)| x as f64 * y as f64).sum();
    let norms: Vec<f64> = grads.iter().map(|g| f64::sqrt(dot(g, g))).collect();
    let mut gram = DMatrix::<f64>::zeros(k, k);
    for a in 0..k {
        for b in a..k {
            let v = if norms[a] > 0.0 && norms[b] > 0.0 {
                dot(grads[a], grads[b]) / (norms[a] * norms[b])
            } else {
                0.0
            };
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
    let scale: Vec<f64> =
        (0..k).map(|i| if norms[i] > 0.0 { coeff[i] / norms[i] } else { 0.0 }).collect();
    let mut d: Vec<f64> =
        (0..n).map(|j| (0..k).map(|i| scale[i] * grads[i][j] as f64).sum()).collect();
    let dn = d.iter().map(|x| x * x).sum::<f64>().sqrt();
    if !(dn > 0.0) {
        return vec![0.0; n];
    }
    d.iter_mut().for_each(|x| *x /= dn);
    let magnitude: f64 =
        grads.iter().map(|g| g.iter().zip(&d).map(|(&a, b)| a as f64 * b).sum::<f64>()).sum();
    d.iter().map(|x| (x * magnitude) as f32).collect()
}

/// M-ConFIG's state (Liu et al., the `conflictfree` package's `PseudoMomentumOperator`):
/// a first moment per loss, updated only when that loss's gradient arrives; the update is
/// ConFIG of the bias-corrected moments, divided by the square root of a second moment
/// built from the increments of the combined first moment ("fake gradient"). Steps before
/// every loss has been seen once return zeros, as the reference does.
#[derive(Debug, Clone, PartialEq)]
pub struct PseudoMomentum {
    beta1: f64,
    beta2: f64,
    m: Vec<Vec<f32>>,
    s: Vec<f32>,
    fake_m: Vec<f32>,
    t: u64,
    t_grads: Vec<u64>,
}

const MOMENTUM_MAGIC: &[u8; 8] = b"PSKMCF01";

impl PseudoMomentum {
    /// Empty state for `losses` losses.
    pub fn new(losses: usize, beta1: f64, beta2: f64) -> Self {
        PseudoMomentum {
            beta1,
            beta2,
            m: vec![Vec::new(); losses],
            s: Vec::new(),
            fake_m: Vec::new(),
            t: 0,
            t_grads: vec![0; losses],
        }
    }

    /// Takes loss `index`'s gradient and returns the update to hand to SGD.
    pub fn update(&mut self, index: usize, grad: &[f32]) -> Vec<f32> {
        let n = grad.len();
        if self.s.len() != n {
            self.m.iter_mut().for_each(|m| *m = vec![0.0; n]);
            self.s = vec![0.0; n];
            self.fake_m = vec![0.0; n];
        }
        let b1 = self.beta1;
        self.t_grads[index] += 1;
        for (m, &g) in self.m[index].iter_mut().zip(grad) {
            *m = (b1 * *m as f64 + (1.0 - b1) * g as f64) as f32;
        }
        if self.t_grads.contains(&0) {
            return vec![0.0; n];
        }
        self.t += 1;
        let m_hats: Vec<Vec<f32>> = self
            .m
            .iter()
            .zip(&self.t_grads)
            .map(|(m, &t)| {
                let c = 1.0 - b1.powi(t as i32);
                m.iter().map(|&x| (x as f64 / c) as f32).collect()
            })
            .collect();
        let views: Vec<&[f32]> = m_hats.iter().map(|v| v.as_slice()).collect();
        let mut out = config_direction(&views);
        let c1 = 1.0 - b1.powi(self.t as i32);
        let c2 = 1.0 - self.beta2.powi(self.t as i32);
        for j in 0..n {
            let fake_m = out[j] as f64 * c1;
            let fake_grad = (fake_m - b1 * self.fake_m[j] as f64) / (1.0 - b1);
            self.fake_m[j] = fake_m as f32;
            let s = self.beta2 * self.s[j] as f64 + (1.0 - self.beta2) * fake_grad * fake_grad;
            self.s[j] = s as f32;
            out[j] = (out[j] as f64 / ((s / c2).sqrt() + 1e-8)) as f32;
        }
        out
    }

    /// The bias-corrected first moments (for logging how much the losses conflict).
    fn moments(&self) -> Vec<Vec<f32>> {
        self.m
            .iter()
            .zip(&self.t_grads)
            .map(|(m, &t)| {
                let c = 1.0 - self.beta1.powi(t.max(1) as i32);
                m.iter().map(|&x| (x as f64 / c) as f32).collect()
            })
            .collect()
    }

    /// The state as bytes (for checkpoints): every field, exactly.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = MOMENTUM_MAGIC.to_vec();
        b.extend((self.m.len() as u64).to_le_bytes());
        b.extend((self.s.len() as u64).to_le_bytes());
        b.extend(self.beta1.to_le_bytes());
        b.extend(self.beta2.to_le_bytes());
        b.extend(self.t.to_le_bytes());
        self.t_grads.iter().for_each(|t| b.extend(t.to_le_bytes()));
        for v in self.m.iter().chain([&self.s, &self.fake_m]) {
            v.iter().for_each(|x| b.extend(x.to_le_bytes()));
        }
        b
    }

    /// Reads [`PseudoMomentum::to_bytes`]; the error says what does not fit.
    pub fn from_bytes(bytes: &[u8], losses: usize) -> Result<Self, String> {
        let word = |i: usize| -> Result<[u8; 8], String> {
            bytes
                .get(8 + 8 * i..16 + 8 * i)
                .and_then(|s| s.try_into().ok())
                .ok_or_else(|| "truncated header".to_string())
        };
        if bytes.get(..8) != Some(MOMENTUM_MAGIC.as_slice()) {
            return Err("not an M-ConFIG state (bad magic)".into());
        }
        let k = u64::from_le_bytes(word(0)?) as usize;
        let n = u64::from_le_bytes(word(1)?) as usize;
        if k != losses {
            return Err(format!("state for {k} losses, this run has {losses}"));
        }
        let header = 8 + 8 * (5 + k);
        let expected = n.checked_mul(4 * (k + 2)).and_then(|x| x.checked_add(header));
        if expected != Some(bytes.len()) {
            return Err(format!(
                "{} bytes, expected {expected:?} for {k} losses × {n}",
                bytes.len()
            ));
        }
        let floats = |i: usize| -> Vec<f32> {
            bytes[header + 4 * n * i..header + 4 * n * (i + 1)]
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect()
        };
        Ok(PseudoMomentum {
            beta1: f64::from_le_bytes(word(2)?),
            beta2: f64::from_le_bytes(word(3)?),
            t: u64::from_le_bytes(word(4)?),
            t_grads: (0..k)
                .map(|i| word(5 + i).map(u64::from_le_bytes))
                .collect::<Result<_, _>>()?,
            m: (0..k).map(floats).collect(),
            s: floats(k),
            fake_m: floats(k + 1),
        })
    }
}

/// What the combination saw at one step, for logging how much the losses conflict.
#[derive(Debug, Clone, PartialEq)]
pub struct ConflictReport {
    /// |g_i| per loss (M-ConFIG: of the per-loss momenta).
    pub norms: Vec<f64>,
    /// cos(g_a, g_b) for the pairs (0,1), (0,2), (1,2), … (NaN where a norm is 0).
    pub cosines: Vec<f64>,
    /// |update|.
    pub update_norm: f64,
}

impl ConflictReport {
    fn of(views: &[&[f32]], update: &[f32]) -> Self {
        let dot = |a: &[f32], b: &[f32]| -> f64 {
            a.iter().zip(b).map(|(&x, &y)| x as f64 * y as f64).sum()
        };
        let norms: Vec<f64> = views.iter().map(|v| dot(v, v).sqrt()).collect();
        let mut cosines = Vec::new();
        for a in 0..views.len() {
            for b in a + 1..views.len() {
                let c = dot(views[a], views[b]) / (norms[a] * norms[b]);
                cosines.push(if c.is_finite() { c } else { f64::NAN });
            }
        }
        ConflictReport { norms, cosines, update_norm: dot(update, update).sqrt() }
    }

    /// cos(g_a, g_b) for losses `a` ≠ `b` (NaN where it was not measured).
    pub fn cosine(&self, a: usize, b: usize) -> f64 {
        let (k, i, j) = (self.norms.len(), a.min(b), a.max(b));
        if i == j || j >= k {
            return f64::NAN;
        }
        // The index of (i, j) in the order `of` lists the pairs.
        self.cosines.get(i * k - i * (i + 1) / 2 + (j - i - 1)).copied().unwrap_or(f64::NAN)
    }

    /// The smallest pairwise cosine: how much the most conflicting pair conflicts.
    pub fn min_cosine(&self) -> f64 {
        self.cosines.iter().copied().filter(|c| c.is_finite()).fold(f64::NAN, f64::min)
    }
}

/// An optimiser that takes one gradient set per loss and steps its inner optimiser with
/// their combination.
pub struct ConflictFreeOptimizer {
    inner: ModuleOptimizer,
    mode: CombineMode,
    losses: usize,
    momentum: Option<PseudoMomentum>,
}

impl ConflictFreeOptimizer {
    /// Wraps `inner` (e.g. `AdamConfig::new().init()`) for `losses` losses. M-ConFIG keeps
    /// its own moments (β₁, β₂), so give it a plain SGD there, as ConFIG's authors do.
    pub fn new(
        inner: ModuleOptimizer,
        mode: CombineMode,
        losses: usize,
        betas: (f64, f64),
    ) -> Self {
        let momentum =
            (mode == CombineMode::MConFIG).then(|| PseudoMomentum::new(losses, betas.0, betas.1));
        ConflictFreeOptimizer { inner, mode, losses, momentum }
    }

    /// The optimiser a run uses for `mode` with the default Adam constants
    /// ([`AdamSettings::default`], burn's): [`ConflictFreeOptimizer::for_settings`].
    pub fn for_mode(mode: CombineMode, losses: usize, betas: (f64, f64)) -> Self {
        Self::for_settings(mode, losses, betas, &AdamSettings::default())
    }

    /// The optimiser a run uses for `mode`: Adam with `adam`'s constants
    /// (`train.adam`) for ConFIG and the sum; plain SGD for M-ConFIG, whose moments
    /// (`betas`, `train.mconfig_betas`) are its own.
    pub fn for_settings(
        mode: CombineMode,
        losses: usize,
        betas: (f64, f64),
        adam: &AdamSettings,
    ) -> Self {
        let inner = match mode {
            CombineMode::MConFIG => burn::optim::SgdConfig::new().init(),
            _ => adam.config().init(),
        };
        Self::new(inner, mode, losses, betas)
    }

    /// The losses (indices into the active ones) whose forwards step `step` needs, as the
    /// mode says ([`CombineMode::losses_for_step`]); hand their gradients, in this order,
    /// to [`ConflictFreeOptimizer::step_losses`].
    pub fn losses_for_step(&self, step: usize) -> Vec<usize> {
        self.mode.losses_for_step(step, self.losses)
    }

    /// The combination mode.
    pub fn mode(&self) -> CombineMode {
        self.mode
    }

    /// The wrapped optimiser, e.g. to save its state.
    pub fn inner(&self) -> &ModuleOptimizer {
        &self.inner
    }

    /// The combiner's own state (M-ConFIG's moments; empty otherwise), for checkpoints.
    pub fn combiner_state(&self) -> Vec<u8> {
        self.momentum.as_ref().map(PseudoMomentum::to_bytes).unwrap_or_default()
    }

    /// Restores the inner optimiser's state from bytes written by `inner().into_bytes()`
    /// and the combiner's from [`ConflictFreeOptimizer::combiner_state`].
    pub fn with_state(
        mut self,
        bytes: burn::tensor::Bytes,
        combiner: &[u8],
    ) -> Result<Self, String> {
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
        match &mut self.momentum {
            Some(m) => {
                *m = PseudoMomentum::from_bytes(combiner, m.m.len())
                    .map_err(|e| format!("combiner.bin: {e}"))?
            }
            None if !combiner.is_empty() => {
                return Err(format!(
                    "combiner.bin holds {} bytes of M-ConFIG state, but train.combine is {:?}",
                    combiner.len(),
                    self.mode
                ));
            }
            None => {}
        }
        let record = burn::optim::OptimizerRecord::from_bytes(bytes).map_err(|e| e.to_string())?;
        Ok(ConflictFreeOptimizer { inner: self.inner.load_record(record), ..self })
    }

    /// ConFIG or the sum: combines `per_loss` gradients of `module` and applies one step at
    /// rate `lr`.
    pub fn step<M: Module>(
        &mut self,
        lr: f64,
        module: M,
        per_loss: Vec<GradientsParams>,
    ) -> (M, ConflictReport) {
        let (flats, device) = flatten_all(&module, &per_loss);
        self.step_flat(lr, module, flats, device)
    }

    /// [`ConflictFreeOptimizer::step`] on gradients already flattened in the module's
    /// visiting order ([`flatten_gradients`]); `device` is where a parameter's gradient
    /// lives (`None`: no parameter received one, and the module is returned as it was).
    pub fn step_flat<M: Module>(
        &mut self,
        lr: f64,
        module: M,
        flats: Vec<Vec<f32>>,
        device: Option<Device>,
    ) -> (M, ConflictReport) {
        let views: Vec<&[f32]> = flats.iter().map(|f| f.as_slice()).collect();
        let combined = match self.mode {
            CombineMode::ConFIG => config_direction(&views),
            CombineMode::Sum => {
                let mut s = vec![0.0f32; views.first().map_or(0, |v| v.len())];
                for v in &views {
                    s.iter_mut().zip(*v).for_each(|(a, b)| *a += b);
                }
                s
            }
            CombineMode::MConFIG => {
                // One loss per step: take them in turn, as if cycled.
                let mut out = Vec::new();
                for (i, v) in views.iter().enumerate() {
                    out = self.momentum_update(i, v);
                }
                out
            }
        };
        let report = ConflictReport::of(&views, &combined);
        (self.apply(lr, module, &combined, device), report)
    }

    /// Steps with the gradients of the losses `which` (what
    /// [`ConflictFreeOptimizer::losses_for_step`] asked for, in its order): ConFIG and the
    /// sum combine them all ([`ConflictFreeOptimizer::step`]); M-ConFIG takes each in turn
    /// ([`ConflictFreeOptimizer::step_one`]; one per step). Without gradients (M-ConFIG)
    /// the module is returned as it was.
    pub fn step_losses<M: Module>(
        &mut self,
        lr: f64,
        module: M,
        which: &[usize],
        per_loss: Vec<GradientsParams>,
    ) -> (M, ConflictReport) {
        let (flats, device) = flatten_all(&module, &per_loss);
        self.step_flat_losses(lr, module, which, flats, device)
    }

    /// [`ConflictFreeOptimizer::step_losses`] on flattened gradients (see
    /// [`ConflictFreeOptimizer::step_flat`]): what a data-parallel step hands over once
    /// each loss's gradient is averaged over the ranks.
    pub fn step_flat_losses<M: Module>(
        &mut self,
        lr: f64,
        module: M,
        which: &[usize],
        flats: Vec<Vec<f32>>,
        device: Option<Device>,
    ) -> (M, ConflictReport) {
        if self.mode.needs_all_losses() {
            return self.step_flat(lr, module, flats, device);
        }
        let mut out = (module, ConflictReport { norms: vec![], cosines: vec![], update_norm: 0.0 });
        for (&index, flat) in which.iter().zip(flats) {
            out = self.step_one_flat(lr, out.0, index, &flat, device.clone());
        }
        out
    }

    /// M-ConFIG: takes loss `index`'s gradient alone and applies one step at rate `lr`.
    pub fn step_one<M: Module>(
        &mut self,
        lr: f64,
        module: M,
        index: usize,
        grads: GradientsParams,
    ) -> (M, ConflictReport) {
        let (flats, device) = flatten_all(&module, std::slice::from_ref(&grads));
        self.step_one_flat(lr, module, index, &flats[0], device)
    }

    fn step_one_flat<M: Module>(
        &mut self,
        lr: f64,
        module: M,
        index: usize,
        flat: &[f32],
        device: Option<Device>,
    ) -> (M, ConflictReport) {
        let combined = self.momentum_update(index, flat);
        let moments = self.momentum.as_ref().map(PseudoMomentum::moments).unwrap_or_default();
        let views: Vec<&[f32]> = moments.iter().map(|v| v.as_slice()).collect();
        let report = ConflictReport::of(&views, &combined);
        (self.apply(lr, module, &combined, device), report)
    }

    fn momentum_update(&mut self, index: usize, grad: &[f32]) -> Vec<f32> {
        let losses = self.momentum.as_ref().map_or(0, |m| m.m.len()).max(index + 1);
        self.momentum
            .get_or_insert_with(|| PseudoMomentum::new(losses, 0.9, 0.999))
            .update(index, grad)
    }

    fn apply<M: Module>(&mut self, lr: f64, module: M, flat: &[f32], device: Option<Device>) -> M {
        let Some(device) = device else {
            return module; // no parameter received a gradient
        };
        let mut un = Unflatten { flat, at: 0, device, out: GradientsParams::new() };
        module.visit(&mut un);
        self.inner.step(lr, module, un.out)
    }
}

/// Each gradient set flattened in the module's visiting order, and a device they live on.
fn flatten_all<M: Module>(
    module: &M,
    per_loss: &[GradientsParams],
) -> (Vec<Vec<f32>>, Option<Device>) {
    let mut device = None;
    let flats = per_loss
        .iter()
        .map(|g| {
            let (flat, on) = flatten_gradients(module, g);
            device = device.take().or(on);
            flat
        })
        .collect();
    (flats, device)
}

/// `grads` of `module` as one vector in the module's visiting order (zeros for parameters
/// without a gradient), and the device a gradient lives on (`None` if none has one).
pub fn flatten_gradients<M: Module>(
    module: &M,
    grads: &GradientsParams,
) -> (Vec<f32>, Option<Device>) {
    let mut f = Flatten { grads, out: Vec::new(), device: None };
    module.visit(&mut f);
    (f.out, f.device)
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

    #[test]
    fn the_combiner_names_the_losses_each_step_needs() {
        for mode in [CombineMode::ConFIG, CombineMode::Sum] {
            assert_eq!(mode.losses_for_step(7, 3), vec![0, 1, 2]);
        }
        let cycle: Vec<Vec<usize>> =
            (0..4).map(|s| CombineMode::MConFIG.losses_for_step(s, 3)).collect();
        assert_eq!(cycle, vec![vec![0], vec![1], vec![2], vec![0]]);
        assert!(CombineMode::MConFIG.losses_for_step(5, 0).is_empty());
        let optim = ConflictFreeOptimizer::for_mode(CombineMode::MConFIG, 2, (0.9, 0.999));
        assert_eq!(optim.losses_for_step(3), vec![1]);
    }
}
