//! `physskin bench model`: decoder forward (inference device, no autodiff; folded where it
//! pays, and layer by layer beside it) and forward + backward (autodiff) time per preset and backend at 1k and 10k query points (median, min and max of `runs` repetitions, after one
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

/// A preset by name, or `NAME:ffnR` for that preset with R× GELU FFNs in the decoder
/// blocks (`paper:ffn4` is the paper preset before it matched the release).
pub(crate) fn preset(spec: &str) -> Result<SkinningFieldConfig> {
    let (name, variant) = spec.split_once(':').unwrap_or((spec, ""));
    let mut cfg = SkinningFieldConfig::preset(name)
        .ok_or_else(|| anyhow::anyhow!("unknown preset {name:?}; known: tiny, small, paper"))?;
    if !variant.is_empty() {
        let ratio = variant
            .strip_prefix("ffn")
            .and_then(|r| r.parse::<usize>().ok())
            .filter(|r| *r > 0)
            .ok_or_else(|| {
                anyhow::anyhow!("preset {spec:?}: the variant is ffnR with R ≥ 1, e.g. paper:ffn4")
            })?;
        cfg.decoder.ffn_ratio = ratio;
        cfg.decoder.ffn_activation = physskin_model::FfnActivation::Gelu;
    }
    Ok(cfg)
}

/// Runs the model benchmark and prints one table.
pub fn model(
    presets: &[String],
    backends: &[Backend],
    points: &[usize],
    runs: usize,
) -> Result<()> {
    println!(
        "| preset | backend | encoder fwd ms | points | folds | decoder fwd ms (min–max) | layer by layer ms (min–max) | fwd+bwd ms (min–max) |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for name in presets {
        let cfg = preset(name)?;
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
                let decoder = &inference.decoder;
                let context = decoder.context(plain_latents.clone());
                let folds = match decoder.fold_plan(&context, n) {
                    None => "none".to_string(),
                    Some(p) => {
                        [(p.shape_scores, "shape"), (p.handles, "handles"), (p.mlp_input, "mlp")]
                            .iter()
                            .filter(|(on, _)| *on)
                            .map(|(_, name)| *name)
                            .collect::<Vec<_>>()
                            .join("+")
                    }
                };
                let unfolded = time(runs, &base, || {
                    let context = decoder.context(plain_latents.clone());
                    let _ = decoder.weights_unfolded(&context, plain_pts.clone()).into_data();
                });
                let bwd = time(runs, &device, || {
                    let loss = field.decode(latents.clone(), pts.clone()).powi_scalar(2).mean();
                    let _ = loss.backward();
                });
                println!(
                    "| {name} | {b:?} | {enc:.1} | {n} | {folds} | {:.1} ({:.1}–{:.1}) | {:.1} ({:.1}–{:.1}) | {:.1} ({:.1}–{:.1}) |",
                    fwd.0, fwd.1, fwd.2, unfolded.0, unfolded.1, unfolded.2, bwd.0, bwd.1, bwd.2
                );
            }
        }
    }
    Ok(())
}
