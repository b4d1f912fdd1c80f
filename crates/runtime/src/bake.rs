//! Baking: one network pass, turned into the [`BakedObject`] contract in world units.
//!
//! The learned columns are, by default, the trilinear interpolant of the network's values
//! on a lattice over the shape (`field_lattice` cells along its longest side): W and ∇W at
//! every cubature point and vertex come from that one function, so the subspace is a
//! Ritz space of the shape and its stiffness is neither under- nor over-stated by
//! gradients that disagree with the values. With `field_lattice = 0` the network is
//! queried at every point and ∇W comes from central differences at the export's `fd_step`
//! (normalised units), as training computes it.
//!
//! W is normalised the way training normalised it (the export's [`WeightConvention`]):
//! each learned column is divided by its ℓ2 norm over a fixed set of
//! `normalization_points` points drawn (seed 0) half from the surface and half from the
//! interior samples, and the rigid column is 1/√normalization_points. So W does not depend
//! on how many vertices a mesh has. An orthonormalised model's columns are instead mixed by
//! the map that makes them orthonormal over `orthonormalization_points` points drawn the
//! same way (`WeightConvention::column_map`): the same span, an orthonormal basis of it.
//!
//! [`WeightConvention`]: physskin_model::WeightConvention

use std::path::Path;
use std::time::Instant;

use burn::prelude::*;
use burn::tensor::TensorData;
use physskin_geom::{
    BakedObject, Cubature, CubaturePoint, GaussianSplats, Lattice, MomentBasis, Normalization,
    SamplingConfig, ShapeSamples, SurfaceBinding, TriMesh, Vec3, farthest_point_indices,
    occupancy_interior,
};
use physskin_model::{ColumnMap, EncoderInput};
use physskin_sim::ClampRamp;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::{LoadedModel, RuntimeError};

/// How densely an object is baked, and which analytic columns and clamps its basis gets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BakeSettings {
    /// P, cubature points (farthest-point subset of the interior samples).
    pub cubature_points: usize,
    /// Interior grid cells along the longest side.
    pub interior_resolution: usize,
    /// Surface vertices used as contact points (all when the mesh has fewer).
    pub max_contact_points: usize,
    /// The learned columns are the trilinear interpolant of the network's values on a
    /// lattice with this many cells along the object's longest side (W and ∇W from one
    /// function: a true Ritz space); 0 = the network at every point with ∇W by central
    /// differences at the export's `fd_step`, as training computes it.
    pub field_lattice: usize,
    /// The cubature weights integrate every Legendre product up to this degree (≤ 4)
    /// exactly (`Cubature::fit_moments`; against the exact moments of a closed mesh, else
    /// the interior samples'); 0 keeps the nearest-sample weights.
    pub cubature_moments: usize,
    /// Monomials up to this degree go beside the learned columns (the hybrid basis,
    /// `physskin_sim::with_polynomial_columns`); 0 = the learned columns alone.
    pub polynomial_degree: usize,
    /// Up to this many eigenfunctions of the shape's Laplacian go beside the other columns
    /// (`physskin_sim::with_spectral_columns`: parts joined by thin necks or walls, and
    /// disjoint parts, get their own handles); 0 = none.
    pub spectral_columns: usize,
    /// Which columns the bake keeps: the learned ones (with the polynomials, if any), or
    /// none of them (a polynomial-only basis, the baseline the learned columns must beat).
    pub learned_columns: bool,
    /// The cutoff's ramp for clamps in the basis (`physskin_sim::clamp_basis`).
    pub clamp_ramp: ClampRamp,
    /// Keep only the first this many learned columns (a nested model's prefix, the
    /// object's `handles`); `None`: all m. The caller checks it against the model
    /// ([`check_handles`]).
    pub handles: Option<usize>,
}

impl Default for BakeSettings {
    fn default() -> Self {
        BakeSettings {
            cubature_points: 500,
            interior_resolution: 24,
            max_contact_points: 2000,
            cubature_moments: DEFAULT_CUBATURE_MOMENTS,
            field_lattice: DEFAULT_FIELD_LATTICE,
            polynomial_degree: DEFAULT_POLYNOMIAL_DEGREE,
            spectral_columns: DEFAULT_SPECTRAL_COLUMNS,
            learned_columns: true,
            clamp_ramp: ClampRamp::default(),
            handles: None,
        }
    }
}

/// The default lattice of the learned columns (README, "What accuracy costs in time").
pub const DEFAULT_FIELD_LATTICE: usize = 24;

/// The default degree of the moments the cubature matches (README, "What accuracy costs
/// in time").
pub const DEFAULT_CUBATURE_MOMENTS: usize = 4;

/// The default polynomial degree of the hybrid basis (README, "What accuracy costs in
/// time": chosen from the accuracy study and the modal measure).
pub const DEFAULT_POLYNOMIAL_DEGREE: usize = 2;

/// The default number of spectral columns (README, "The basis: what a baked object can
/// move": chosen by the modal measure).
pub const DEFAULT_SPECTRAL_COLUMNS: usize = 8;

pub use physskin_sim::MAX_SPECTRAL_COLUMNS;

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
    /// The simulator's input, world units. For splats the surface binding also holds ∇W
    /// at each centre ([`SurfaceBinding::jacobians`] turns them into F_s = I + Zmat A_s).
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

/// Interior cells the bake wants across the thinnest bounding side: with 3 (a 0.8 × 0.1 m
/// beam at resolution 24) the cubature under-integrates bending and the clamped beam sagged
/// 9 % past FEM; with 6 it is within the 1–2 % of finer grids.
const CELLS_ACROSS: f64 = 6.0;

/// The interior grid resolution for `shape`: `requested` cells along the longest side, more
/// (up to 4×) so the thinnest side gets [`CELLS_ACROSS`] cells.
fn interior_resolution(shape: BakeShape<'_>, requested: usize) -> usize {
    let points: Vec<Vec3> = match shape {
        BakeShape::Mesh(m) => m.vertices.clone(),
        BakeShape::Cloud(p, _) => p.to_vec(),
        BakeShape::Splats(s) => (0..s.len()).map(|i| s.center(i)).collect(),
    };
    interior_grid_resolution(&points, requested)
}

/// The interior grid resolution the bake uses for a shape with these points (mesh
/// vertices, cloud points or splat centres) at `bake.interior_resolution = requested`:
/// what a reference that must see the bake's solid (the accuracy study's FEM on a point
/// cloud) samples the occupancy at.
pub fn interior_grid_resolution(points: &[Vec3], requested: usize) -> usize {
    let (lo, hi) = TriMesh::bounds_of(points);
    let e = hi - lo;
    if !(e.min() > 0.0 && e.max().is_finite()) {
        return requested;
    }
    let wanted = (CELLS_ACROSS * e.max() / e.min()).ceil() as usize;
    wanted.clamp(requested, 4 * requested)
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
    let (samples, output_points, faces) = sample(model, shape, source, settings)?;
    let with_jacobians = matches!(shape, BakeShape::Splats(_));
    let norm = samples.normalization;
    let unit = |v: &Vec3| norm.to_unit(v);

    // Where W is needed: the cubature points (with ∇W), the normalisation set, the output
    // points (with ∇W for splats), all in the network's frame.
    let rule = cubature_rule(shape, &samples, settings);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let norm_set = samples.draw_mixed(conv.map_points(), &mut rng);
    let mut points: Vec<(Vec3, bool)> = rule.points.iter().map(|c| (*c, true)).collect();
    points.extend(norm_set.iter().map(|p| (*p, false)));
    points.extend(output_points.iter().map(|p| (unit(p), with_jacobians)));

    let t = Instant::now();
    let field = if settings.field_lattice > 0 {
        lattice_field(model, &samples, &points, settings.field_lattice)
    } else {
        finite_difference_field(model, &samples, &points, conv.fd_step)
    };
    let inference_ms = t.elapsed().as_secs_f64() * 1e3;
    let m = model.header.model.handles();
    let field = match settings.handles {
        Some(k) if k < m => field.first_columns(m, k),
        _ => field,
    };
    if field.values.iter().chain(field.gradients.iter().flatten()).any(|v| !v.is_finite()) {
        return Err(RuntimeError::Bake {
            object: name.into(),
            message: "the network produced NaN or infinite weights".into(),
        });
    }
    let at = EvaluationPoints { rule: &rule, norm_set: norm_set.len(), output: &output_points };
    let map = column_map(model, &field, &at).map_err(|why| RuntimeError::Bake {
        object: name.into(),
        message: format!("{why}; bake it with another model or without this shape's thin parts"),
    })?;
    let object = assemble(model, &field, &map, &at, norm, faces, with_jacobians, settings);
    object.check().map_err(|message| RuntimeError::Bake { object: name.into(), message })?;
    Ok(Baked {
        object,
        normalization: norm,
        query_points: field.queries,
        inference_ms,
        total_ms: start.elapsed().as_secs_f64() * 1e3,
    })
}

/// A shape's samples, output points (world units) and faces.
type Sampled = (ShapeSamples, Vec<Vec3>, Vec<[u32; 3]>);

/// The shape's samples (surface and interior, for the network and the cubature), its
/// output points (world units) and faces (a mesh's; none for clouds and splats).
fn sample(
    model: &LoadedModel,
    shape: BakeShape<'_>,
    source: &Path,
    settings: &BakeSettings,
) -> Result<Sampled, RuntimeError> {
    let resolution = interior_resolution(shape, settings.interior_resolution);
    let sampling = SamplingConfig {
        surface_points: model.header.model.encoder.input_points.max(2048),
        interior_resolution: resolution,
        ..SamplingConfig::default()
    };
    Ok(match shape {
        BakeShape::Mesh(mesh) => (
            ShapeSamples::from_mesh(mesh, &sampling, 0, source)?,
            mesh.vertices.clone(),
            mesh.faces.clone(),
        ),
        BakeShape::Cloud(points, normals) => {
            let interior = occupancy_interior(points, None, resolution, source)?;
            let s = ShapeSamples::from_cloud(points, normals, &interior, &sampling, 0, source)?;
            (s, points.to_vec(), Vec::new())
        }
        BakeShape::Splats(splats) => {
            let interior = physskin_geom::splat_interior(splats, resolution, source)?;
            let centres: Vec<Vec3> = (0..splats.len()).map(|i| splats.center(i)).collect();
            let splat_normals: Vec<Vec3> = (0..splats.len()).map(|i| splats.normal(i)).collect();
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
    })
}

/// The cubature rule over the interior samples (network frame): farthest points, their
/// weights fitted to the shape's moments when `cubature_moments` > 0.
fn cubature_rule(
    shape: BakeShape<'_>,
    samples: &ShapeSamples,
    settings: &BakeSettings,
) -> Cubature {
    let norm = samples.normalization;
    let mut rule = Cubature::farthest_point(&samples.interior, settings.cubature_points.max(1));
    if settings.cubature_moments > 0 {
        let basis = MomentBasis::new(&samples.interior.points, settings.cubature_moments);
        let targets = match shape {
            BakeShape::Mesh(mesh) if mesh.is_watertight() => {
                basis.of_closed_mesh(&mesh.map_vertices(|v| norm.to_unit(v)))
            }
            _ => basis.of_samples(&samples.interior),
        };
        rule.fit_moments(&basis, &targets);
    }
    rule
}

/// How the field's rows are laid out: the cubature points, then `norm_set` normalisation
/// points, then the output points.
struct EvaluationPoints<'a> {
    rule: &'a Cubature,
    norm_set: usize,
    output: &'a [Vec3],
}

/// The [`BakedObject`] from the field at the evaluation points: columns normalised as
/// training did, the rigid column last, cubature and surface in world units.
#[allow(clippy::too_many_arguments)]
fn assemble(
    model: &LoadedModel,
    field: &Field,
    map: &ColumnMap,
    at: &EvaluationPoints<'_>,
    norm: Normalization,
    faces: Vec<[u32; 3]>,
    with_jacobians: bool,
    settings: &BakeSettings,
) -> BakedObject {
    let conv = &model.header.weights;
    let m = field.columns;
    let (rule, output_points) = (at.rule, at.output);
    let np = rule.points.len();
    let nv = output_points.len();
    let k = m + 1;
    let row = |i: usize| &field.values[i * m..(i + 1) * m];
    let rigid = 1.0 / (conv.normalization_points as f64).sqrt();
    // W (K columns, the rigid one last) and ∇W in world units (1/m) at evaluation point i.
    let weights = |i: usize| -> Vec<f64> {
        let mut w = map.row(row(i));
        w.push(rigid);
        w
    };
    let gradients = |i: usize| -> Vec<[f64; 3]> {
        let mut g = map.gradient_row(&field.gradients[i * m..(i + 1) * m], norm.scale);
        g.push([0.0; 3]); // the rigid column is constant
        g
    };
    let volume_scale = norm.scale.powi(3);
    let cubature = (0..np)
        .map(|p| {
            let x = norm.from_unit(&rule.points[p]);
            CubaturePoint {
                rest: [x.x, x.y, x.z],
                volume: rule.volumes[p] * volume_scale,
                weights: weights(p),
                weight_gradients: gradients(p),
            }
        })
        .collect();
    let first_vertex = np + at.norm_set;
    let surface = SurfaceBinding {
        rest: output_points.iter().map(|v| [v.x, v.y, v.z]).collect(),
        faces,
        weights: (0..nv).flat_map(|v| weights(first_vertex + v)).collect(),
        weight_gradients: if with_jacobians {
            (0..nv).flat_map(|v| gradients(first_vertex + v)).collect()
        } else {
            Vec::new()
        },
    };
    let contact_vertices = if nv <= settings.max_contact_points {
        (0..nv as u32).collect()
    } else {
        farthest_point_indices(output_points, settings.max_contact_points)
            .into_iter()
            .map(|i| i as u32)
            .collect()
    };
    BakedObject { columns: k, cubature, surface, contact_vertices }
}

/// The export's column map (W = raw mapped) from the raw field at the
/// normalisation set (`WeightConvention::column_map`).
fn column_map(
    model: &LoadedModel,
    field: &Field,
    at: &EvaluationPoints<'_>,
) -> Result<ColumnMap, String> {
    let (m, first) = (field.columns, at.rule.points.len());
    let rows = &field.values[first * m..(first + at.norm_set) * m];
    model.header.weights.column_map(rows, m)
}

/// The learned columns at the evaluation points: raw values (points × m) and their
/// gradients in the network's frame (zero where not asked for).
struct Field {
    /// Learned columns per point.
    columns: usize,
    values: Vec<f64>,
    gradients: Vec<[f64; 3]>,
    /// Points sent through the network.
    queries: usize,
}

impl Field {
    /// The first `k` of this field's `m` columns at every point (a nested model's prefix).
    fn first_columns(self, m: usize, k: usize) -> Field {
        let keep = |v: &[f64]| v.chunks(m).flat_map(|row| row[..k].to_vec()).collect();
        let gradients = self.gradients.chunks(m).flat_map(|row| row[..k].to_vec()).collect();
        Field { columns: k, values: keep(&self.values), gradients, queries: self.queries }
    }
}

/// Refuses to keep `handles` learned columns of `model`: 0, more than its m, or fewer than
/// m of a model that was not trained nested (its prefixes are no subspaces of their own).
/// The message says why and what to do; the caller names the object and key.
pub fn check_handles(model: &LoadedModel, handles: usize) -> Result<(), String> {
    let m = model.header.model.handles();
    let nested = &model.header.nested_handles;
    if handles == 0 {
        return Err("must be at least 1 (leave it out for all the model's handles)".into());
    }
    if handles > m {
        return Err(format!("the model has {m} handles (its m_max); choose at most {m}"));
    }
    if handles < m && nested.is_empty() {
        return Err(format!(
            "the model was trained with {m} handles and not nested: its first {handles} columns were never trained as a subspace of their own, so they would move the shape badly; use a nested model (trained with train.nested_handles, e.g. configs/handles/nested32.toml) or leave handles out"
        ));
    }
    Ok(())
}

/// W from the network at each point and ∇W by central differences at step `delta`
/// (normalised units), as training computes F: 7 queries per point that needs ∇W.
fn finite_difference_field(
    model: &LoadedModel,
    samples: &ShapeSamples,
    points: &[(Vec3, bool)],
    delta: f64,
) -> Field {
    let m = model.header.model.handles();
    let mut queries: Vec<Vec3> = points.iter().map(|p| p.0).collect();
    let with_gradient: Vec<usize> = (0..points.len()).filter(|&i| points[i].1).collect();
    for axis in 0..3 {
        for sign in [1.0, -1.0] {
            queries.extend(with_gradient.iter().map(|&i| {
                let mut q = points[i].0;
                q[axis] += sign * delta;
                q
            }));
        }
    }
    let raw = infer(model, samples, &queries);
    let n = points.len();
    let g = with_gradient.len();
    let mut gradients = vec![[0.0; 3]; n * m];
    for (slot, &i) in with_gradient.iter().enumerate() {
        for j in 0..m {
            gradients[i * m + j] = std::array::from_fn(|axis| {
                let plus = raw[(n + (2 * axis) * g + slot) * m + j];
                let minus = raw[(n + (2 * axis + 1) * g + slot) * m + j];
                (plus - minus) / (2.0 * delta)
            });
        }
    }
    Field { columns: m, values: raw[..n * m].to_vec(), gradients, queries: queries.len() }
}

/// W and ∇W of the trilinear interpolant of the network's values at the nodes of a lattice
/// with `cells` cells along the longest side (`physskin_geom::Lattice`): only the nodes of
/// cells that hold a point are queried, and values and gradients come from one function.
fn lattice_field(
    model: &LoadedModel,
    samples: &ShapeSamples,
    points: &[(Vec3, bool)],
    cells: usize,
) -> Field {
    let m = model.header.model.handles();
    let at: Vec<Vec3> = points.iter().map(|p| p.0).collect();
    let lattice = Lattice::covering(&at, cells);
    let nodes = lattice.active_nodes(&at);
    let mut row_of = vec![u32::MAX; lattice.nodes()];
    for (r, &n) in nodes.iter().enumerate() {
        row_of[n] = r as u32;
    }
    let queries: Vec<Vec3> = nodes.iter().map(|&n| lattice.position(n)).collect();
    let raw = infer(model, samples, &queries);
    let mut values = vec![0.0; at.len() * m];
    let mut gradients = vec![[0.0; 3]; at.len() * m];
    for (i, (x, need_gradient)) in points.iter().enumerate() {
        let s = lattice.stencil(x);
        for c in 0..8 {
            let r = row_of[s.nodes[c]] as usize;
            let node = &raw[r * m..(r + 1) * m];
            for j in 0..m {
                values[i * m + j] += s.weights[c] * node[j];
                if *need_gradient {
                    for d in 0..3 {
                        gradients[i * m + j][d] += s.gradients[c][d] * node[j];
                    }
                }
            }
        }
    }
    Field { columns: m, values, gradients, queries: queries.len() }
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
