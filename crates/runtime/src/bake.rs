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
    BakedObject, Cubature, CubaturePoint, GaussianSplats, Normalization, SamplingConfig,
    ShapeSamples, SurfaceBinding, TriMesh, Vec3, farthest_point_indices, occupancy_interior,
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
        BakeSettings { cubature_points: 500, interior_resolution: 24, max_contact_points: 2000 }
    }
}

/// What is baked, in world units (metres).
#[derive(Debug, Clone, Copy)]
pub enum BakeShape<'a> {
    /// A triangle mesh: its vertices are the output surface.
    Mesh(&'a TriMesh),
    /// A point cloud (normals optional): its points are the output.
    Cloud(&'a [Vec3], Option<&'a [Vec3]>),
    /// Gaussian splats: centres are the output; each also gets its deformation gradient.
    Splats(&'a GaussianSplats),
}

/// A baked object and what it cost.
#[derive(Debug, Clone)]
pub struct Baked {
    /// The simulator's input, world units.
    pub object: BakedObject,
    /// For splats: A_s per Gaussian (4K × 3, the layout of `physskin_sim::Subspace::a`), so
    /// F_s = I + Zmat A_s deforms its covariance.
    pub splat_jacobians: Vec<f64>,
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

/// Bakes `shape` (world units, metres) with `model`. `name` and `source` label errors.
pub fn bake(
    model: &LoadedModel,
    shape: BakeShape<'_>,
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
    let splat_normals: Vec<Vec3>;
    let (samples, output_points, faces): (ShapeSamples, Vec<Vec3>, Vec<[u32; 3]>) = match shape {
        BakeShape::Mesh(mesh) => (
            ShapeSamples::from_mesh(mesh, &sampling, 0, source)?,
            mesh.vertices.clone(),
            mesh.faces.clone(),
        ),
        BakeShape::Cloud(points, normals) => {
            let interior = occupancy_interior(points, None, settings.interior_resolution, source)?;
            let s = ShapeSamples::from_cloud(points, normals, &interior, &sampling, 0, source)?;
            (s, points.to_vec(), Vec::new())
        }
        BakeShape::Splats(splats) => {
            let interior =
                physskin_geom::splat_interior(splats, settings.interior_resolution, source)?;
            let centres: Vec<Vec3> = (0..splats.len()).map(|i| splats.center(i)).collect();
            splat_normals = (0..splats.len()).map(|i| splats.normal(i)).collect();
            let s = ShapeSamples::from_cloud(
                &centres,
                Some(&splat_normals),
                &interior,
                &sampling,
                0,
                source,
            )?;
            (s, centres, Vec::new())
        }
    };
    let with_jacobians = matches!(shape, BakeShape::Splats(_));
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
    let nv = output_points.len();
    queries.extend(output_points.iter().map(unit));
    if with_jacobians {
        // ±δ neighbours of every output point, for ∇W there.
        for axis in 0..3 {
            for sign in [1.0, -1.0] {
                queries.extend(output_points.iter().map(|p| {
                    let mut q = unit(p);
                    q[axis] += sign * delta;
                    q
                }));
            }
        }
    }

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
        rest: output_points.iter().map(|v| [v.x, v.y, v.z]).collect(),
        faces,
        weights: (0..nv).flat_map(|v| weights(first_vertex + v)).collect(),
    };
    let mut splat_jacobians = Vec::new();
    if with_jacobians {
        let base = first_vertex + nv;
        let n4 = 4 * k;
        splat_jacobians.reserve(nv * n4 * 3);
        for v in 0..nv {
            let w = weights(first_vertex + v);
            let x = output_points[v];
            let xh = [x.x, x.y, x.z, 1.0];
            let mut a = vec![0.0; n4 * 3];
            for i in 0..m {
                for axis in 0..3 {
                    let plus = weights(base + (2 * axis) * nv + v)[i];
                    let minus = weights(base + (2 * axis + 1) * nv + v)[i];
                    let g = (plus - minus) / (2.0 * delta) / norm.scale;
                    for c in 0..4 {
                        a[(4 * i + c) * 3 + axis] += xh[c] * g;
                    }
                }
            }
            for i in 0..k {
                for c in 0..3 {
                    a[(4 * i + c) * 3 + c] += w[i];
                }
            }
            splat_jacobians.extend(a);
        }
    }
    let contact_vertices = if nv <= settings.max_contact_points {
        (0..nv as u32).collect()
    } else {
        farthest_point_indices(&output_points, settings.max_contact_points)
            .into_iter()
            .map(|i| i as u32)
            .collect()
    };
    let object = BakedObject { columns: k, cubature, surface, contact_vertices };
    object.check().map_err(|message| RuntimeError::Bake { object: name.into(), message })?;
    Ok(Baked {
        object,
        splat_jacobians,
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
