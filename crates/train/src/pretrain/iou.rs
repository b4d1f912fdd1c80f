//! Occupancy IoU, the pre-training's validation measure: the predicted inside set against
//! the labels, over all of a shape's queries and over each kind.

use burn::prelude::*;
use burn::tensor::TensorData;
use physskin_geom::PreparedShape;
use physskin_model::{EncoderInput, OccupancyDecoder, ShapeEncoder};

use super::corpus::Entry;
use crate::ModelSection;

/// Occupancy IoU of the predicted inside set against the labels.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct OccupancyIou {
    /// Over all queries (half near the surface, half uniform): stricter than `volume`, as
    /// half its queries lie within a few σ of the boundary.
    pub all: f64,
    /// Over the uniform queries only: volumetric IoU as Occupancy Networks define it, the
    /// measure the encoder's target (≥ 0.90) is stated in.
    pub volume: f64,
    /// Over the near-surface queries only (σ = 0.02 of the half-size): the boundary.
    pub near_surface: f64,
}

impl OccupancyIou {
    /// The mean of each measure over `items` (zeros without items).
    pub(super) fn mean(items: impl Iterator<Item = OccupancyIou> + Clone) -> OccupancyIou {
        let n = items.clone().count().max(1) as f64;
        let sum = |f: fn(&OccupancyIou) -> f64| items.clone().map(|x| f(&x)).sum::<f64>() / n;
        OccupancyIou {
            all: sum(|x| x.all),
            volume: sum(|x| x.volume),
            near_surface: sum(|x| x.near_surface),
        }
    }
}

/// A flat f32 tensor of `v` on `device`.
pub(super) fn tensor1(v: Vec<f32>, device: &Device) -> Tensor<1> {
    let n = v.len();
    Tensor::from_data(TensorData::new(v, [n]), device)
}

/// Points as an N × 3 f32 tensor on `device`.
pub(super) fn points_tensor(p: &[physskin_geom::Vec3], device: &Device) -> Tensor<2> {
    let v: Vec<f32> = p.iter().flat_map(|q| [q.x as f32, q.y as f32, q.z as f32]).collect();
    Tensor::from_data(TensorData::new(v, [p.len(), 3]), device)
}

/// IoU of the predicted inside set against the labels, over all of a shape's queries and
/// over each kind, from the fixed encoder input (no augmentation).
pub(super) fn shape_iou(
    encoder: &ShapeEncoder,
    decoder: &OccupancyDecoder,
    e: &Entry,
    cfg: &ModelSection,
    device: &Device,
) -> OccupancyIou {
    let input = EncoderInput::from_samples(&e.shape.samples, &cfg.encoder, device);
    let at = encoder.latent_positions(&input);
    let latents = encoder.forward(input);
    let logits = decoder.forward(latents, at, points_tensor(&e.shape.occupancy_points, device));
    let pred = logits.into_data().convert::<f32>().try_into_vec::<f32>().unwrap_or_default();
    // [inter, union] over all, uniform and near-surface queries.
    let mut counts = [[0usize; 2]; 3];
    for (i, (p, &l)) in pred.iter().zip(&e.shape.occupancy_labels).enumerate() {
        let p = *p > 0.0;
        let kind = if PreparedShape::is_uniform_query(i) { 1 } else { 2 };
        for c in [0, kind] {
            counts[c][0] += usize::from(p && l);
            counts[c][1] += usize::from(p || l);
        }
    }
    let iou =
        |[inter, union]: [usize; 2]| if union == 0 { 1.0 } else { inter as f64 / union as f64 };
    OccupancyIou { all: iou(counts[0]), volume: iou(counts[1]), near_surface: iou(counts[2]) }
}
