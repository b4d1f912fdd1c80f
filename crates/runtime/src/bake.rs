//! Baking: one network pass over every point the simulator needs, turned into the
//! [`BakedObject`] contract in world units.
//!
//! W is normalised the way training normalised it (the export's [`WeightConvention`]):
//! each learned column is divided by its ℓ2 norm over a fixed set of
//! `normalization_points` points drawn (seed 0) half from the surface and half from the
//! interior samples, and the rigid column is 1/√normalization_points. So W does not depend
//! on how many vertices a mesh has. ∇W comes from central differences of the network at
//! step `fd_step` (normalised units), divided by the normalisation scale.
//!
//! [`WeightConvention`]: physskin_model::WeightConvention

use std::path::Path;
use std::time::Instant;

use burn::prelude::*;
use burn::tensor::TensorData;
use physskin_geom::{
    BakedObject, Cubature, CubaturePoint, Normalization, SamplingConfig, ShapeSamples,
    SurfaceBinding, TriMesh, Vec3, farthest_point_indices,
};
use physskin_model::EncoderInput;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::{LoadedModel, RuntimeError};

/// How densely an object is baked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BakeSettings {
    /// P, cubature points (farthest-point subset of the interior samples).
    pub cubature_points: usize,
    /// Interior grid cells along the longest side.
    pub interior_resolution: usize,
    /// Surface vertices used as contact points (all when the mesh has fewer).
    pub max_contact_points: usize,
}

impl Default for BakeSettings {
    fn default() -> Self {
        BakeSettings { cubature_points: 500, interior_resolution: 24, max_contact_points: 800 }
    }
}

/// A baked object and what it cost.
#[derive(Debug, Clone)]
pub struct Baked {
    /// The simulator's input, world units.
    pub object: BakedObject,
    /// World ↔ the network's frame.
    pub normalization: Normalization,
    /// Points sent through the network.
    pub query_points: usize,
    /// Time in the network pass, ms.
    pub inference_ms: f64,
    /// Total bake time (sampling + inference + assembly), ms.
    pub total_ms: f64,
}

/// Rows at most per network call; bounds memory for large meshes (the pass is still one
/// sweep over the points).
const CHUNK: usize = 16_384;

/// Bakes `mesh` (world units, metres) with `model`. `name` and `source` label errors.
pub fn bake(
    model: &LoadedModel,
    mesh: &TriMesh,
    name: &str,
    source: &Path,
    settings: &BakeSettings,
) -> Result<Baked, RuntimeError> {
    let start = Instant::now();
    let conv = &model.header.weights;
    let sampling = SamplingConfig {
        surface_points: model.header.model.encoder.input_points.max(2048),
        interior_resolution: settings.interior_resolution,
        ..SamplingConfig::default()
    };
    let samples = ShapeSamples::from_mesh(mesh, &sampling, 0, source)?;
    let norm = samples.normalization;
    let unit = |v: &Vec3| norm.to_unit(v);

    // Query set: cubature centres and their ±δ neighbours, the normalisation set, vertices.
    let rule = Cubature::farthest_point(&samples.interior, settings.cubature_points.max(1));
    let centres = rule.points.clone();
    let np = centres.len();
    let delta = conv.fd_step;
    let mut queries: Vec<Vec3> = centres.clone();
    for axis in 0..3 {
        for sign in [1.0, -1.0] {
            queries.extend(centres.iter().map(|c| {
                let mut q = *c;
                q[axis] += sign * delta;
                q
            }));
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let norm_set = samples.draw_mixed(conv.normalization_points, &mut rng);
    queries.extend(norm_set.iter().copied());
    let nv = mesh.vertices.len();
    queries.extend(mesh.vertices.iter().map(unit));

    let t = Instant::now();
    let raw = infer(model, &samples, &queries);
    let inference_ms = t.elapsed().as_secs_f64() * 1e3;
    let m = model.header.model.handles();
    let k = m + 1;
    if raw.iter().any(|v| !v.is_finite()) {
        return Err(RuntimeError::Bake {
            object: name.into(),
            message: "the network produced NaN or infinite weights".into(),
        });
    }
    let row = |i: usize| &raw[i * m..(i + 1) * m];
    let norm_rows = 7 * np..7 * np + norm_set.len();
    let mut norms = vec![1.0f64; m];
    if conv.normalize_columns {
        for (j, n) in norms.iter_mut().enumerate() {
            *n = norm_rows.clone().map(|i| row(i)[j] * row(i)[j]).sum::<f64>().sqrt() + 1e-8;
        }
    }
    let rigid = 1.0 / (conv.normalization_points as f64).sqrt();
    let weights = |i: usize| -> Vec<f64> {
        let mut w: Vec<f64> = row(i).iter().zip(&norms).map(|(v, n)| v / n).collect();
        w.push(rigid);
        w
    };
    let volume_scale = norm.scale.powi(3);
    let cubature = (0..np)
        .map(|p| {
            let w = weights(p);
            let grads = (0..k)
                .map(|i| {
                    std::array::from_fn(|axis| {
                        if i == m {
                            return 0.0; // the rigid column is constant
                        }
                        let plus = weights((1 + 2 * axis) * np + p)[i];
                        let minus = weights((2 + 2 * axis) * np + p)[i];
                        (plus - minus) / (2.0 * delta) / norm.scale
                    })
                })
                .collect();
            let x = norm.from_unit(&centres[p]);
            CubaturePoint {
                rest: [x.x, x.y, x.z],
                volume: rule.volumes[p] * volume_scale,
                weights: w,
                weight_gradients: grads,
            }
        })
        .collect();
    let first_vertex = 7 * np + norm_set.len();
    let surface = SurfaceBinding {
        rest: mesh.vertices.iter().map(|v| [v.x, v.y, v.z]).collect(),
        faces: mesh.faces.clone(),
        weights: (0..nv).flat_map(|v| weights(first_vertex + v)).collect(),
    };
    let contact_vertices = if nv <= settings.max_contact_points {
        (0..nv as u32).collect()
    } else {
        farthest_point_indices(&mesh.vertices, settings.max_contact_points)
            .into_iter()
            .map(|i| i as u32)
            .collect()
    };
    let object = BakedObject { columns: k, cubature, surface, contact_vertices };
    object.check().map_err(|message| RuntimeError::Bake { object: name.into(), message })?;
    Ok(Baked {
        object,
        normalization: norm,
        query_points: queries.len(),
        inference_ms,
        total_ms: start.elapsed().as_secs_f64() * 1e3,
    })
}

/// Raw learned weights (rows × m, f64) at `queries` (normalised frame): the shape is
/// encoded once, then the decoder sweeps the queries in chunks.
fn infer(model: &LoadedModel, samples: &ShapeSamples, queries: &[Vec3]) -> Vec<f64> {
    let device = &model.device;
    let input = EncoderInput::from_samples(samples, &model.header.model.encoder, device);
    let context = model.field.decoder.context(model.field.encode(input));
    let mut out = Vec::with_capacity(queries.len() * model.header.model.handles());
    for chunk in queries.chunks(CHUNK) {
        let data: Vec<f32> =
            chunk.iter().flat_map(|q| [q.x as f32, q.y as f32, q.z as f32]).collect();
        let pts = Tensor::<2>::from_data(TensorData::new(data, [chunk.len(), 3]), device);
        let w = model.field.decoder.weights(&context, pts);
        let v = w.into_data().convert::<f32>().try_into_vec::<f32>().unwrap_or_default();
        out.extend(v.into_iter().map(f64::from));
    }
    out
}
