//! `physskin bench train-step`: one PISSL training step as `physskin train` runs it — the
//! elastic loss over B random transforms at N points (+ their 6N finite-difference
//! neighbours), the orthogonality and the smoothness loss, one forward + backward each
//! (burn has no retain_graph), ConFIG combining the three gradients, the Adam update; or
//! M-ConFIG's one loss per step (the mean over the three in turn) — per preset, backend and
//! combination: median, min and max wall time, and the peak resident memory of the step.
//!
//! Latents are random (the encoder is frozen and its latents cached in training, so it is
//! not part of a step, as in the authors' release). Peak memory is Linux's VmHWM, reset
//! through /proc/self/clear_refs before each preset, minus the resident size before it.

use std::time::Instant;

use anyhow::Result;
use burn::optim::GradientsParams;
use burn::prelude::*;
use burn::tensor::TensorData;
use physskin_model::SkinningDecoder;
use physskin_train::{
    CombineMode, ConflictFreeOptimizer, LossConfig, LossPoints, elastic_loss, orthogonality_loss,
    smoothness_loss,
};
use rand::{Rng, SeedableRng};

use crate::backend::{self, Backend};

use super::stats;

/// What to time.
#[derive(Debug, Clone)]
pub struct TrainStepOptions {
    /// Model presets (tiny, small, paper).
    pub presets: Vec<String>,
    /// Backends to time each preset on.
    pub backends: Vec<Backend>,
    /// Random transforms B per step.
    pub transforms: usize,
    /// Loss points N per step.
    pub points: usize,
    /// Timed steps (after one warm-up step).
    pub runs: usize,
    /// Combinations to time.
    pub combine: Vec<CombineMode>,
    /// 3: elastic, orthogonality and smoothness (as `physskin train` runs); 2: elastic and
    /// orthogonality only, the authors' release's step.
    pub losses: usize,
}

/// Resident set now and its peak since the last reset, KiB (Linux; 0 elsewhere).
fn memory_kib() -> (u64, u64) {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        status
            .lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse().ok())
            .unwrap_or(0)
    };
    (field("VmRSS:"), field("VmHWM:"))
}

fn reset_peak() {
    // "5" resets the peak resident set size (Linux ≥ 4.0); harmless where it fails.
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// Times the step for every preset × backend; prints one table.
pub fn train_step(opts: &TrainStepOptions) -> Result<()> {
    anyhow::ensure!(opts.runs >= 1, "--runs must be at least 1");
    anyhow::ensure!(
        opts.losses == 2 || opts.losses == 3,
        "--losses {}: 3 (elastic, orthogonality, smoothness) or 2 (without smoothness, as the release)",
        opts.losses
    );
    anyhow::ensure!(
        opts.transforms >= 1 && opts.points >= 1,
        "--transforms and --points must be ≥ 1"
    );
    let n = opts.losses;
    println!(
        "training step: {} transforms × {} points (+ 6 neighbours each), elastic + orthogonality{} \
         losses; ConFIG + Adam ({n} forward + backward) or M-ConFIG + SGD (1, the losses in \
         turn); median of {}",
        opts.transforms,
        opts.points,
        if n == 3 { " + smoothness" } else { "" },
        opts.runs
    );
    println!(
        "| preset | backend | combine | step ms (min–max) | steps/s | peak memory of the step |"
    );
    println!("|---|---|---|---|---|---|");
    for name in &opts.presets {
        let cfg = super::model::preset(name)?;
        for (&b, &mode) in
            opts.backends.iter().flat_map(|b| opts.combine.iter().map(move |c| (b, c)))
        {
            let device = backend::device(b)?.autodiff();
            device.seed(0);
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
            let (k, width) = (cfg.encoder.latents, cfg.encoder.width);
            let latents: Vec<f32> =
                (0..k * width).map(|_| rng.random_range(-1.7f32..1.7)).collect();
            let latents = Tensor::<3>::from_data(TensorData::new(latents, [1, k, width]), &device);
            let pts: Vec<[f32; 3]> = (0..opts.points)
                .map(|_| std::array::from_fn(|_| rng.random_range(-0.8f32..0.8)))
                .collect();
            let loss = LossConfig::default();
            let points = LossPoints::new(&pts, loss.fd_step, &device);
            let k4 = 4 * (cfg.decoder.handles + 1);
            // Uniform on ±0.35: standard deviation 0.2, the configs' transform_std.
            let z: Vec<f32> =
                (0..3 * opts.transforms * k4).map(|_| rng.random_range(-0.35f32..0.35)).collect();
            let z = Tensor::<2>::from_data(TensorData::new(z, [3 * opts.transforms, k4]), &device);
            let mut model = Some(SkinningDecoder::init(&cfg.decoder, width, &device));
            let mut optim = ConflictFreeOptimizer::for_mode(mode, n, (0.9, 0.999));
            let (rss_before, _) = memory_kib();
            reset_peak();
            let mut times = Vec::new();
            for run in 0..=opts.runs {
                let m = model.take().ok_or_else(|| anyhow::anyhow!("model lost"))?;
                let t = Instant::now();
                let term = |i: usize| match i {
                    0 => elastic_loss(&m, latents.clone(), &points, z.clone(), &loss, 0.5),
                    1 => orthogonality_loss(&m, latents.clone(), &points, &loss),
                    _ => smoothness_loss(&m, latents.clone(), &points, &loss),
                };
                let grad = |i: usize| GradientsParams::from_grads(term(i).backward(), &m);
                let (next, _) = if mode.needs_all_losses() {
                    let grads = (0..n).map(grad).collect();
                    optim.step(1e-4, m, grads)
                } else {
                    let g = grad(run % n);
                    optim.step_one(1e-4, m, run % n, g)
                };
                let _ = device.sync();
                if run > 0 {
                    times.push(t.elapsed().as_secs_f64() * 1e3);
                }
                model = Some(next);
            }
            let (_, peak) = memory_kib();
            let (median, min, max) = stats(times);
            let peak_gib = peak.saturating_sub(rss_before) as f64 / (1024.0 * 1024.0);
            println!(
                "| {name} | {b:?} | {}, {n} losses | {median:.0} ({min:.0}–{max:.0}) | {:.2} | {peak_gib:.2} GiB |",
                mode.name(),
                1e3 / median
            );
        }
    }
    Ok(())
}
