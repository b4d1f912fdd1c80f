//! The validation pass run at every checkpoint: the paper's metrics (PAPER.md §5) on each
//! held-out shape, and the trained losses at points and transforms fixed by the seed and at
//! the final (Neo-Hookean) material, so the numbers of different steps compare.

use std::sync::Arc;

use burn::prelude::*;
use burn::tensor::TensorData;
use nalgebra::DMatrix;
use physskin_model::{SkinningDecoder, orthonormalizing_map};
use physskin_sim::SpectralFields;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::latents::latents_tensor;
use crate::loss::{LossInput, loss_term};
use crate::modal_loss::subspace_eigenvalues;
use crate::{
    BestMetric, FrozenEncoder, LossPoints, OrthogonalityMetrics, TrainConfig, TrainError,
    TrainingShape, orthogonality_metrics,
};

/// One validation pass.
#[derive(Debug, Clone)]
pub struct Validation {
    /// Per shape: name, metrics, the sum of the trained losses.
    pub per_shape: Vec<(String, OrthogonalityMetrics, f64)>,
    /// Per shape, in `per_shape`'s order: mean_i ln λ_i (NaN when not solved).
    pub modal_log: Vec<f64>,
    /// Means over the shapes (NaN without validation shapes).
    pub mean_loss: f64,
    /// Mean Ω_orth (not ×100).
    pub mean_omega: f64,
    /// Mean κ_log.
    pub mean_kappa_log: f64,
    /// Mean H_spec.
    pub mean_h_spec: f64,
    /// Mean over the shapes of mean_i ln λ_i ([`BestMetric::Modal`]); NaN where a shape's
    /// eigenproblem could not be solved.
    pub mean_modal_log: f64,
}

impl Validation {
    /// The value `metric` ranks checkpoints by (lower is better).
    pub fn metric(&self, metric: BestMetric) -> f64 {
        match metric {
            BestMetric::ValidationLoss => self.mean_loss,
            BestMetric::OmegaOrth => self.mean_omega,
            BestMetric::KappaLog => self.mean_kappa_log,
            BestMetric::Modal => self.mean_modal_log,
        }
    }
}

impl BestMetric {
    /// The config spelling.
    pub fn name(self) -> &'static str {
        match self {
            BestMetric::ValidationLoss => "validation_loss",
            BestMetric::OmegaOrth => "omega_orth",
            BestMetric::KappaLog => "kappa_log",
            BestMetric::Modal => "modal",
        }
    }
}

struct Held {
    name: String,
    latents: (Vec<f32>, [usize; 3]),
    metric_points: Vec<[f32; 3]>,
    loss_points: Vec<[f32; 3]>,
    z: Vec<f32>,
    /// The modal measure's volume points (drawn last, so the others are what they were).
    volume_points: Vec<[f32; 3]>,
    /// The shape's spectral fields in the modal subspace (`loss.modal_spectral` > 0).
    fields: Option<Arc<SpectralFields>>,
}

/// The validation shapes with their fixed points and transforms.
pub(crate) struct ValidationSet {
    held: Vec<Held>,
}

impl ValidationSet {
    pub(crate) fn new(
        config: &TrainConfig,
        shapes: &[TrainingShape],
        encoder: &FrozenEncoder,
    ) -> Result<Self, TrainError> {
        let t = &config.train;
        let k4 = 4 * (config.model.decoder.handles + 1);
        let normal =
            Normal::new(0.0f32, t.transform_std as f32).map_err(|e| TrainError::Value {
                path: config.run_dir().join("config.toml"),
                key: "train.transform_std".into(),
                value: t.transform_std.to_string(),
                reason: e.to_string(),
            })?;
        let held = shapes
            .iter()
            .enumerate()
            .map(|(i, shape)| {
                let mut rng =
                    ChaCha8Rng::seed_from_u64(config.run.seed.wrapping_add(1000 + i as u64));
                let metric_points = shape.draw_points(t.validation_points, &mut rng);
                let loss_points = shape.draw_points(t.points_per_step, &mut rng);
                let z =
                    (0..3 * t.transforms_per_step * k4).map(|_| normal.sample(&mut rng)).collect();
                let volume_points = shape.draw_volume_points(t.validation_points, &mut rng);
                Ok(Held {
                    name: shape.name.clone(),
                    latents: encoder.latents(shape)?,
                    metric_points,
                    loss_points,
                    z,
                    volume_points,
                    fields: (config.loss.modal_spectral > 0)
                        .then(|| shape.spectral_fields(config.loss.modal_spectral)),
                })
            })
            .collect::<Result<Vec<_>, TrainError>>()?;
        Ok(ValidationSet { held })
    }

    /// Evaluates `model` (on an inference device) on every validation shape.
    pub(crate) fn run(
        &self,
        model: &SkinningDecoder,
        config: &TrainConfig,
        device: &Device,
    ) -> Result<Validation, TrainError> {
        let k4 = 4 * (config.model.decoder.handles + 1);
        let mut per_shape = Vec::with_capacity(self.held.len());
        let mut modal_log = Vec::with_capacity(self.held.len());
        for h in &self.held {
            let latents = latents_tensor(&h.latents, device);
            let mut w = weights_at(model, latents.clone(), &h.metric_points, device);
            if config.loss.orthonormalize_columns {
                // As the runtime does: the map from the shape's other points (the loss
                // points), applied to the metric points.
                let at = weights_at(model, latents.clone(), &h.loss_points, device);
                // Row-major rows: the column-major storage of the transpose.
                let rows = at.transpose();
                // Columns too dependent to orthonormalise keep their raw metrics (κ says so).
                if let Ok(t) = orthonormalizing_map(rows.as_slice(), at.ncols(), 1.0) {
                    let m = at.ncols();
                    w *= DMatrix::from_row_slice(m, m, &t);
                }
            }
            let metrics = orthogonality_metrics(&w);
            let points = LossPoints::new(&h.loss_points, config.loss.fd_step, device);
            let rows = h.z.len() / k4;
            let z = Tensor::<2>::from_data(TensorData::new(h.z.clone(), [rows, k4]), device);
            let volume = |p: &[[f32; 3]]| {
                LossPoints::with_fields(p, config.loss.fd_step, h.fields.as_deref(), device)
            };
            let modal_points = config.loss.modal_loss.then(|| {
                volume(&h.volume_points[..h.loss_points.len().min(h.volume_points.len())])
            });
            let input = LossInput {
                latents,
                points,
                z,
                blend: 1.0,
                prefix: None,
                volume_points: modal_points,
            };
            let loss: f64 = config
                .loss
                .active()
                .into_iter()
                .map(|term| {
                    loss_term(term, model, &input, &config.loss).into_scalar::<f32>() as f64
                })
                .sum();
            // At the volume points: more of them than a step's, so a closer quadrature.
            let points = volume(&h.volume_points);
            let modal = subspace_eigenvalues(model, input.latents.clone(), &points, &config.loss)
                .map_or(f64::NAN, |l| l.iter().map(|v| v.ln()).sum::<f64>() / l.len() as f64);
            modal_log.push(modal);
            per_shape.push((h.name.clone(), metrics, loss));
        }
        let mean = |f: &dyn Fn(&(String, OrthogonalityMetrics, f64)) -> f64| {
            if per_shape.is_empty() {
                f64::NAN
            } else {
                per_shape.iter().map(f).sum::<f64>() / per_shape.len() as f64
            }
        };
        Ok(Validation {
            mean_loss: mean(&|s| s.2),
            mean_omega: mean(&|s| s.1.omega),
            mean_kappa_log: mean(&|s| s.1.kappa_log),
            mean_h_spec: mean(&|s| s.1.h_spec),
            mean_modal_log: if modal_log.is_empty() {
                f64::NAN
            } else {
                modal_log.iter().sum::<f64>() / modal_log.len() as f64
            },
            modal_log,
            per_shape,
        })
    }
}

/// The learned raw weights at `points`, N × m, in f64 (the rigid column is excluded from
/// the metrics, PAPER.md §5).
pub(crate) fn weights_at(
    model: &SkinningDecoder,
    latents: Tensor<3>,
    points: &[[f32; 3]],
    device: &Device,
) -> DMatrix<f64> {
    let n = points.len();
    let pts = Tensor::<2>::from_data(
        TensorData::new(points.iter().flatten().copied().collect::<Vec<f32>>(), [n, 3]),
        device,
    );
    let raw = model.forward(latents, pts);
    let m = raw.dims()[1];
    let v = raw.into_data().convert::<f32>().try_into_vec::<f32>().unwrap_or_default();
    DMatrix::from_row_iterator(n, m, v.into_iter().map(f64::from))
}
