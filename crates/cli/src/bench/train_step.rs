//! `physskin bench train-step`: one PISSL training step as `physskin train` runs it — the
//! elastic loss over B random transforms at N points (+ their 6N finite-difference
//! neighbours) and the orthogonality loss, one forward + backward each (burn has no
//! retain_graph), ConFIG combining the two gradients, the Adam update — per preset and
//! backend: median, min and max wall time, and the peak resident memory of the step.
//!
//! Latents are random (the encoder is frozen and its latents cached in training, so it is
//! not part of a step, as in the authors' release). Peak memory is Linux's VmHWM, reset
//! through /proc/self/clear_refs before each preset, minus the resident size before it.

use std::time::Instant;

use anyhow::Result;
use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use burn::tensor::TensorData;
use physskin_model::{SkinningDecoder, SkinningFieldConfig};
use physskin_train::{
    CombineMode, ConflictFreeOptimizer, LossConfig, LossPoints, elastic_loss, orthogonality_loss,
};
use rand::{Rng, SeedableRng};

use crate::backend::{self, Backend};

use super::stats;

/// What to time.
#[derive(Debug, Clone)]
pub struct TrainStepOptions {
    pub presets: Vec<String>,
    pub backends: Vec<Backend>,
    /// Random transforms B per step.
    pub transforms: usize,
    /// Loss points N per step.
    pub points: usize,
    /// Timed steps (after one warm-up step).
    pub runs: usize,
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
        opts.transforms >= 1 && opts.points >= 1,
        "--transforms and --points must be ≥ 1"
    );
    println!(
        "training step: {} transforms × {} points (+ 6 neighbours each), elastic + orthogonality \
         losses, ConFIG + Adam; median of {}",
        opts.transforms, opts.points, opts.runs
    );
    println!("| preset | backend | step ms (min–max) | steps/s | peak memory of the step |");
    println!("|---|---|---|---|---|");
    for name in &opts.presets {
        let cfg = SkinningFieldConfig::preset(name)
            .ok_or_else(|| anyhow::anyhow!("unknown preset {name:?}; known: tiny, small, paper"))?;
        for &b in &opts.backends {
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
            let mut optim =
                ConflictFreeOptimizer::new(AdamConfig::new().init(), CombineMode::ConFIG);
            let (rss_before, _) = memory_kib();
            reset_peak();
            let mut times = Vec::new();
            for run in 0..=opts.runs {
                let m = model.take().ok_or_else(|| anyhow::anyhow!("model lost"))?;
                let t = Instant::now();
                let le = elastic_loss(&m, latents.clone(), &points, z.clone(), &loss, 0.5);
                let g_el = GradientsParams::from_grads(le.backward(), &m);
                let lo = orthogonality_loss(&m, latents.clone(), &points, &loss);
                let g_or = GradientsParams::from_grads(lo.backward(), &m);
                let (next, _) = optim.step(1e-4, m, vec![g_el, g_or]);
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
                "| {name} | {b:?} | {median:.0} ({min:.0}–{max:.0}) | {:.2} | {peak_gib:.2} GiB |",
                1e3 / median
            );
        }
    }
    Ok(())
}
