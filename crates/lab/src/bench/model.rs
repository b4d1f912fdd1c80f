//! `physskin bench model`: decoder forward (inference device, no autodiff) and forward +
//! backward (autodiff) time per preset and backend at 1k and 10k query points (median, min and max of `runs` repetitions, after one
//! warm-up), plus the encoder's forward.

use std::time::Instant;

use anyhow::Result;
use burn::prelude::*;
use burn::tensor::TensorData;
use physskin_model::{EncoderInput, SkinningField, SkinningFieldConfig};

use crate::backend::{self, Backend};

use super::stats;

fn time(runs: usize, device: &Device, mut f: impl FnMut()) -> (f64, f64, f64) {
    f(); // warm-up (allocations, kernel compilation on wgpu)
    let _ = device.sync();
    let v = (0..runs)
        .map(|_| {
            let t = Instant::now();
            f();
            let _ = device.sync();
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    stats(v)
}

/// Runs the model benchmark and prints one table.
pub fn model(
    presets: &[String],
    backends: &[Backend],
    points: &[usize],
    runs: usize,
) -> Result<()> {
    println!(
        "| preset | backend | encoder fwd ms | points | decoder fwd ms (min–max) | fwd+bwd ms (min–max) |"
    );
    println!("|---|---|---|---|---|---|");
    for name in presets {
        let cfg = SkinningFieldConfig::preset(name)
            .ok_or_else(|| anyhow::anyhow!("unknown preset {name:?}; known: tiny, small, paper"))?;
        for &b in backends {
            let base = backend::device(b)?;
            let device = base.clone().autodiff();
            device.seed(0);
            let field = SkinningField::init(&cfg, &device);
            let s = cfg.encoder.input_points;
            let surface: Vec<f32> =
                (0..s * 6).map(|i| ((i * 7919) % 997) as f32 / 498.5 - 1.0).collect();
            let input = || {
                let fps = (cfg.encoder.queries == physskin_model::LatentQueries::Fps).then(|| {
                    Tensor::<1, Int>::from_data(
                        TensorData::new(
                            (0..cfg.encoder.latents as i64).collect::<Vec<_>>(),
                            [cfg.encoder.latents],
                        ),
                        &device,
                    )
                });
                EncoderInput {
                    surface: Tensor::from_data(TensorData::new(surface.clone(), [s, 6]), &device),
                    fps_indices: fps,
                }
            };
            let (enc, _, _) = time(runs, &device, || {
                let _ = field.encode(input()).into_data();
            });
            let latents = field.encode(input()).detach();
            // Inference runs without autodiff, as the runtime does.
            let inference = field.valid();
            let plain_latents = Tensor::<3>::from_data(latents.to_data(), &base);
            for &n in points {
                let pts: Vec<f32> =
                    (0..n * 3).map(|i| ((i * 104729) % 2001) as f32 / 1000.0 - 1.0).collect();
                let pts = Tensor::<2>::from_data(TensorData::new(pts, [n, 3]), &device);
                let plain_pts = Tensor::<2>::from_data(pts.to_data(), &base);
                let fwd = time(runs, &base, || {
                    let _ = inference.decode(plain_latents.clone(), plain_pts.clone()).into_data();
                });
                let bwd = time(runs, &device, || {
                    let loss = field.decode(latents.clone(), pts.clone()).powi_scalar(2).mean();
                    let _ = loss.backward();
                });
                println!(
                    "| {name} | {b:?} | {enc:.1} | {n} | {:.1} ({:.1}–{:.1}) | {:.1} ({:.1}–{:.1}) |",
                    fwd.0, fwd.1, fwd.2, bwd.0, bwd.1, bwd.2
                );
            }
        }
    }
    Ok(())
}
