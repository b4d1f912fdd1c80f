//! `physskin eval`: the paper's evaluation (PAPER.md §5) of an exported model on any folder
//! of meshes or a corpus manifest, none of which need have been seen in training.
//!
//! Protocol, per shape: the shape is normalised as the runtime does; `points` seeded
//! evaluation points, half from the area-weighted surface samples and half drawn without
//! replacement from the interior grid samples; W = the m learned columns (rigid column
//! excluded) at those points; Ω_orth, κ_log and H_spec of W with ℓ2-normalised columns.
//! Also the mean elastic energy (Neo-Hookean, the training constants) over 128 random
//! transforms of std 0.2, and the smoothness Σ_i ‖∇W_i‖², both at 1000 of those points,
//! normalised as in training. Shapes that cannot be processed are listed with the reason.
//! And, unless turned off, the modal measure (`modal.rs`): the subspace's lowest free-body
//! frequencies against full-space FEM's on the same shape.

mod modal;

pub use modal::{
    FemReference, MODAL_INTERIOR_RESOLUTION, ModalEval, ModalOptions, evaluate_against,
    rigid_modes, subspace_frequencies,
};

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use burn::prelude::*;
use burn::tensor::TensorData;
use physskin_geom::{SamplingConfig, ShapeSamples, Vec3};
use physskin_model::EncoderInput;
use physskin_runtime::LoadedModel;
use physskin_train::{
    LossConfig, LossPoints, OrthogonalityMetrics, orthogonality_metrics, prefix_elastic_loss,
    prefix_smoothness_loss,
};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;

/// What to evaluate and how.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// Exported model (`.psk`), or a run directory holding `model.psk`.
    pub checkpoint: PathBuf,
    /// One mesh, a folder of meshes, or a `manifest.tsv` (first column: file; a `split`
    /// column is honoured by `split`).
    pub data: PathBuf,
    /// Only the manifest rows of this split.
    pub split: Option<String>,
    /// Evaluation points per shape.
    pub points: usize,
    /// Seed of the points and transforms.
    pub seed: u64,
    /// Write the JSON report here.
    pub json: Option<PathBuf>,
    /// Write each shape's W and points as `.npy` here.
    pub dump_weights: Option<PathBuf>,
    /// At most this many shapes (0 = all), in file-name order.
    pub max_shapes: usize,
    /// The modal measure's settings (`enabled = false` skips it).
    pub modal: ModalOptions,
    /// Evaluate the subspace of the first this many learned columns (a nested model's
    /// prefix; every metric and the modal measure); `None`: all m.
    pub handles: Option<usize>,
}

/// The numbers of one shape, or their means.
#[derive(Debug, Clone, Serialize)]
pub struct Scores {
    /// Ω_orth × 100 (the paper's "×1e-2" columns).
    pub omega_orth_e2: f64,
    /// κ_log: log condition number of the columns' Gram matrix.
    pub kappa_log: f64,
    /// H_spec: spectral entropy of the Gram matrix (1 = perfectly conditioned).
    pub h_spec: f64,
    /// Mean elastic loss per random transform.
    pub elastic: f64,
    /// Mean smoothness loss (the weights' gradient norm).
    pub smoothness: f64,
}

impl Scores {
    fn row(&self) -> String {
        format!(
            "{:.4} | {:.4} | {:.4} | {:.4e} | {:.4e}",
            self.omega_orth_e2, self.kappa_log, self.h_spec, self.elastic, self.smoothness
        )
    }
}

/// One evaluated shape.
#[derive(Debug, Clone, Serialize)]
pub struct ShapeEval {
    /// Shape name (file stem).
    pub name: String,
    /// Its file.
    pub file: String,
    /// Evaluation points.
    pub points: usize,
    /// Its scores.
    #[serde(flatten)]
    pub scores: Scores,
    /// The subspace's and FEM's free-body frequencies (absent with `--no-modal`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub modal: Option<ModalEval>,
    /// Why the modal measure failed for this shape, if it did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub modal_error: Option<String>,
}

/// A shape that could not be evaluated.
#[derive(Debug, Clone, Serialize)]
pub struct Failed {
    /// Shape name.
    pub name: String,
    /// Its file.
    pub file: String,
    /// Why it failed.
    pub reason: String,
}

/// Means over the evaluated shapes.
#[derive(Debug, Clone, Serialize)]
pub struct Mean {
    /// Shapes evaluated.
    pub shapes: usize,
    /// Their mean scores.
    #[serde(flatten)]
    pub scores: Scores,
    /// Mean over the shapes with a modal measure of the first frequency ratio
    /// (subspace / FEM), and of the mean ratio over the compared modes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub modal_ratio_f1: Option<f64>,
    /// The mean ratio over the compared modes, averaged over those shapes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub modal_ratio: Option<f64>,
    /// Shapes those means are over.
    pub modal_shapes: usize,
}

/// The JSON report.
#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    /// The model file.
    pub model: String,
    /// The shapes' folder or manifest.
    pub data: String,
    /// Evaluation points per shape.
    pub points_per_shape: usize,
    /// Seed of the points and transforms.
    pub seed: u64,
    /// Every evaluated shape.
    pub shapes: Vec<ShapeEval>,
    /// The shapes that could not be evaluated.
    pub failed: Vec<Failed>,
    /// Means over the evaluated shapes.
    pub mean: Mean,
}

/// The paper's reported numbers (PAPER.md §5), Ω ×1e-2 / κ_log / H_spec.
pub const PAPER_ROWS: [(&str, f64, f64, f64); 3] = [
    ("paper, RigNet test set", 0.0033, 1.0453, 0.9999),
    ("paper, ShapeNet", 0.0098, 1.0460, 0.9997),
    ("paper, per-object Simplicits (ShapeNet)", 0.2621, 1.5205, 0.9941),
];

/// The mesh files of a folder or a manifest, in file-name order.
pub fn list_files(data: &Path, split: Option<&str>) -> Result<Vec<PathBuf>> {
    let is_mesh = |p: &Path| {
        p.extension()
            .is_some_and(|x| ["obj", "ply", "stl"].iter().any(|e| x.eq_ignore_ascii_case(e)))
    };
    if data.is_file() && is_mesh(data) {
        return Ok(vec![data.to_path_buf()]);
    }
    let mut files = if data.is_dir() {
        std::fs::read_dir(data)
            .with_context(|| format!("cannot read {}", data.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| is_mesh(p))
            .collect::<Vec<_>>()
    } else {
        let text = std::fs::read_to_string(data).with_context(|| {
            format!(
                "cannot read {} (give a folder of .obj/.ply/.stl or a manifest.tsv)",
                data.display()
            )
        })?;
        let mut lines = text.lines().filter(|l| !l.trim().is_empty());
        let header: Vec<&str> = lines.next().unwrap_or_default().split('\t').collect();
        anyhow::ensure!(
            header.first().is_some_and(|h| *h == "file"),
            "{}: a manifest's first line names its columns, starting with `file`",
            data.display()
        );
        let split_col = header.iter().position(|h| *h == "split");
        if split.is_some() && split_col.is_none() {
            anyhow::bail!(
                "{}: --split given, but the manifest has no split column",
                data.display()
            );
        }
        let base = data.parent().unwrap_or(Path::new("."));
        lines
            .filter(|l| match (split, split_col) {
                (Some(s), Some(c)) => l.split('\t').nth(c) == Some(s),
                _ => true,
            })
            .filter_map(|l| l.split('\t').next().map(|f| base.join(f)))
            .collect()
    };
    files.sort();
    Ok(files)
}

/// Evaluation points: half surface samples, half interior samples without replacement.
fn eval_points(samples: &ShapeSamples, n: usize, rng: &mut ChaCha8Rng) -> Vec<[f32; 3]> {
    let half = n / 2;
    let mut interior: Vec<Vec3> = samples.interior.points.clone();
    interior.shuffle(rng);
    interior.truncate(n - half);
    let surface = samples.surface.points.iter().take(half + (n - half - interior.len()));
    surface.chain(&interior).map(|p| [p.x as f32, p.y as f32, p.z as f32]).collect()
}

fn evaluate_shape(
    model: &LoadedModel,
    path: &Path,
    opts: &EvalOptions,
    index: usize,
) -> Result<(ShapeEval, Vec<[f32; 3]>, Vec<f32>)> {
    let mesh = physskin_geom::read_mesh(path)?;
    let header = &model.header;
    let seed = opts.seed.wrapping_add(index as u64);
    // A grid fine enough for points/2 interior samples on thin shapes too.
    let mut samples = None;
    for resolution in [32, 48, 64, 96] {
        let cfg = SamplingConfig {
            surface_points: (opts.points / 2).max(header.model.encoder.input_points),
            interior_resolution: resolution,
            ..SamplingConfig::default()
        };
        let s = ShapeSamples::from_mesh(&mesh, &cfg, seed, path)?;
        let enough = s.interior.points.len() >= opts.points - opts.points / 2;
        samples = Some(s);
        if enough {
            break;
        }
    }
    let samples = samples.expect("at least one resolution");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let pts = eval_points(&samples, opts.points, &mut rng);
    let device = &model.device;
    let input = EncoderInput::from_samples(&samples, &header.model.encoder, device);
    let latents = model.field.encode(input);
    let decoder = &model.field.decoder;
    let context = decoder.context(latents.clone());
    let m = header.model.handles();
    let k = opts.handles.unwrap_or(m);
    let raw_at = |points: &[[f32; 3]]| -> Result<Vec<f32>> {
        let mut raw = Vec::with_capacity(points.len() * m);
        for chunk in points.chunks(4096) {
            let flat: Vec<f32> = chunk.iter().flatten().copied().collect();
            let t = Tensor::<2>::from_data(TensorData::new(flat, [chunk.len(), 3]), device);
            let w = decoder.weights(&context, t).narrow(1, 0, k);
            raw.extend(
                w.into_data()
                    .convert::<f32>()
                    .try_into_vec::<f32>()
                    .map_err(|e| anyhow::anyhow!("{e:?}"))?,
            );
        }
        anyhow::ensure!(raw.iter().all(|v| v.is_finite()), "the network's weights are not finite");
        Ok(raw)
    };
    let mut raw = raw_at(&pts)?;
    if header.weights.orthonormalization_points > 0 {
        // The runtime's W: the map from a normalisation set drawn as a bake draws it, from
        // samples of their own (never the evaluation points, which would make Ω zero).
        let set = bake_normalization_set(model, &mesh, path, seed)?;
        let at_set: Vec<f64> = raw_at(&set)?.into_iter().map(f64::from).collect();
        let map = header.weights.column_map(&at_set, k).map_err(|e| anyhow::anyhow!(e))?;
        raw = raw
            .chunks(k)
            .flat_map(|r| map.row(&r.iter().map(|&v| f64::from(v)).collect::<Vec<_>>()))
            .map(|v| v as f32)
            .collect();
    }
    let w = nalgebra::DMatrix::from_row_iterator(pts.len(), k, raw.iter().map(|&v| v as f64));
    let metrics: OrthogonalityMetrics = orthogonality_metrics(&w);

    // Energy and smoothness at 1000 of the points, over 128 transforms.
    let loss = LossConfig {
        normalize_columns: header.weights.normalize_columns,
        orthonormalize_columns: header.weights.orthonormalization_points > 0,
        fd_step: header.weights.fd_step,
        ..LossConfig::default()
    };
    let sub: Vec<[f32; 3]> = {
        let mut idx: Vec<usize> = (0..pts.len()).collect();
        idx.shuffle(&mut rng);
        idx.into_iter().take(1000).map(|i| pts[i]).collect()
    };
    let lp = LossPoints::new(&sub, loss.fd_step, device);
    let (b, k4) = (128, 4 * (k + 1));
    let normal = Normal::new(0.0f32, 0.2).expect("valid std");
    let z: Vec<f32> = (0..3 * b * k4).map(|_| normal.sample(&mut rng)).collect();
    let z = Tensor::<2>::from_data(TensorData::new(z, [3 * b, k4]), device);
    // Per transform: elastic_loss sums over transforms.
    let prefix = opts.handles.filter(|&k| k < m);
    let elastic = prefix_elastic_loss(decoder, latents.clone(), &lp, z, &loss, 1.0, prefix)
        .into_scalar::<f32>() as f64
        / b as f64;
    let smoothness =
        prefix_smoothness_loss(decoder, latents, &lp, &loss, prefix).into_scalar::<f32>() as f64;
    let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let (modal, modal_error) = if opts.modal.enabled {
        match modal::evaluate(model, &mesh, path, &opts.modal) {
            Ok(m) => (Some(m), None),
            Err(e) => (None, Some(format!("{e:#}"))),
        }
    } else {
        (None, None)
    };
    Ok((
        ShapeEval {
            name,
            file: path.display().to_string(),
            points: metrics.points,
            scores: Scores {
                omega_orth_e2: 100.0 * metrics.omega,
                kappa_log: metrics.kappa_log,
                h_spec: metrics.h_spec,
                elastic,
                smoothness,
            },
            modal,
            modal_error,
        },
        pts,
        raw,
    ))
}

/// The normalisation set a bake of `mesh` draws (its sampling, `map_points` points half
/// surface, half interior), from samples seeded apart from the evaluation's.
fn bake_normalization_set(
    model: &LoadedModel,
    mesh: &physskin_geom::TriMesh,
    path: &Path,
    seed: u64,
) -> Result<Vec<[f32; 3]>> {
    let cfg = SamplingConfig {
        surface_points: model.header.model.encoder.input_points.max(2048),
        interior_resolution: physskin_runtime::BakeSettings::default().interior_resolution,
        ..SamplingConfig::default()
    };
    let samples = ShapeSamples::from_mesh(mesh, &cfg, seed ^ 0x6e6f_726d, path)?;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let set = samples.draw_mixed(model.header.weights.map_points(), &mut rng);
    Ok(set.iter().map(|p| [p.x as f32, p.y as f32, p.z as f32]).collect())
}

/// The modal table: per shape the subspace's and FEM's f1, the ratios and FEM's convergence.
fn print_modal(shapes: &[ShapeEval], mean: &Mean, opts: &ModalOptions) {
    println!(
        "\nfree-body frequencies, subspace (Rayleigh–Ritz, {} cubature points, polynomial degree {}) \
         against FEM (linear tets), ν = {}:",
        opts.bake.cubature_points, opts.bake.polynomial_degree, opts.material.poisson_ratio
    );
    println!(
        "| shape | K | f1 subspace Hz | f1 FEM Hz | ratio f1 | mean ratio (6) | FEM Δ coarse | ms |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for s in shapes {
        match (&s.modal, &s.modal_error) {
            (Some(m), _) => println!(
                "| {} | {} | {:.2} | {:.2} | {:.3} | {:.3} | {:.1} % | {:.0} |",
                s.name,
                m.basis_columns,
                m.subspace_hz[0],
                m.fem_hz[0],
                m.ratio_f1,
                m.ratio_mean,
                100.0 * m.fem_convergence,
                m.subspace_ms + m.fem_ms
            ),
            (None, Some(e)) => println!("| {} | failed: {e} | | | | | | |", s.name),
            (None, None) => {}
        }
    }
    if let (Some(f1), Some(all)) = (mean.modal_ratio_f1, mean.modal_ratio) {
        println!("| **mean of {}** | | | | {f1:.3} | {all:.3} | | |", mean.modal_shapes);
    }
}

/// Writes a little-endian f32 array as NumPy `.npy` (format 1.0).
pub fn write_npy(path: &Path, shape: [usize; 2], data: &[f32]) -> Result<()> {
    let mut header = format!(
        "{{'descr': '<f4', 'fortran_order': False, 'shape': ({}, {}), }}",
        shape[0], shape[1]
    );
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend((header.len() as u16).to_le_bytes());
    bytes.extend(header.as_bytes());
    data.iter().for_each(|v| bytes.extend(v.to_le_bytes()));
    std::fs::write(path, bytes).with_context(|| format!("cannot write {}", path.display()))
}

/// Runs the evaluation and prints the table; returns the report.
pub fn eval(opts: &EvalOptions, device: &Device) -> Result<EvalReport> {
    anyhow::ensure!(opts.points >= 16, "--points must be at least 16 (got {})", opts.points);
    let model_path = if opts.checkpoint.is_dir() {
        let p = opts.checkpoint.join("model.psk");
        anyhow::ensure!(
            p.is_file(),
            "{} is a directory without model.psk; export the run first: physskin export {} --out {}",
            opts.checkpoint.display(),
            opts.checkpoint.display(),
            p.display()
        );
        p
    } else {
        opts.checkpoint.clone()
    };
    let model = LoadedModel::load(&model_path, device)?;
    if let Some(k) = opts.handles {
        physskin_runtime::check_handles(&model, k)
            .map_err(|why| anyhow::anyhow!("--handles {k} with {}: {why}", model_path.display()))?;
    }
    let mut files = list_files(&opts.data, opts.split.as_deref())?;
    if opts.max_shapes > 0 {
        files.truncate(opts.max_shapes);
    }
    anyhow::ensure!(
        !files.is_empty(),
        "no mesh files (.obj, .ply, .stl) in {}",
        opts.data.display()
    );
    if let Some(dir) = &opts.dump_weights {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let (mut shapes, mut failed) = (Vec::new(), Vec::new());
    println!(
        "evaluating {} on {} shapes from {}, {} points per shape (seed {})",
        model_path.display(),
        files.len(),
        opts.data.display(),
        opts.points,
        opts.seed
    );
    println!("| shape | N | Ω_orth [×1e-2] | κ_log | H_spec | elastic / transform | smoothness |");
    println!("|---|---|---|---|---|---|---|");
    for (i, file) in files.iter().enumerate() {
        let name = file.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        match evaluate_shape(&model, file, opts, i) {
            Ok((s, pts, raw)) => {
                println!("| {} | {} | {} |", s.name, s.points, s.scores.row());
                if let Some(dir) = &opts.dump_weights {
                    let columns = raw.len() / pts.len().max(1);
                    let flat: Vec<f32> = pts.iter().flatten().copied().collect();
                    write_npy(&dir.join(format!("{name}_points.npy")), [pts.len(), 3], &flat)?;
                    write_npy(
                        &dir.join(format!("{name}_weights.npy")),
                        [pts.len(), columns],
                        &raw,
                    )?;
                }
                shapes.push(s);
            }
            Err(e) => {
                println!("| {name} | failed: {e:#} | | | | | |");
                failed.push(Failed {
                    name,
                    file: file.display().to_string(),
                    reason: format!("{e:#}"),
                });
            }
        }
    }
    let mean = Mean::of(&shapes);
    println!("| **mean of {}** | {} | {} |", mean.shapes, opts.points, mean.scores.row());
    for (label, o, k, h) in PAPER_ROWS {
        println!("| {label} | ? | {o:.4} | {k:.4} | {h:.4} | | |");
    }
    if opts.modal.enabled {
        print_modal(&shapes, &mean, &opts.modal);
    }
    print_failed(&failed);
    let report = EvalReport {
        model: model_path.display().to_string(),
        data: opts.data.display().to_string(),
        points_per_shape: opts.points,
        seed: opts.seed,
        shapes,
        failed,
        mean,
    };
    if let Some(path) = &opts.json {
        let text = serde_json::to_string_pretty(&report)?;
        let mut f = std::fs::File::create(path)
            .with_context(|| format!("cannot write {}", path.display()))?;
        f.write_all(text.as_bytes())?;
        println!("wrote {}", path.display());
    }
    Ok(report)
}

impl Mean {
    /// The means over `shapes` (NaN scores with none; the modal means over the shapes
    /// that have one).
    fn of(shapes: &[ShapeEval]) -> Mean {
        let avg = |f: fn(&Scores) -> f64| {
            if shapes.is_empty() {
                f64::NAN
            } else {
                shapes.iter().map(|s| f(&s.scores)).sum::<f64>() / shapes.len() as f64
            }
        };
        let modal: Vec<&ModalEval> = shapes.iter().filter_map(|s| s.modal.as_ref()).collect();
        let modal_mean = |f: fn(&ModalEval) -> f64| {
            (!modal.is_empty())
                .then(|| modal.iter().map(|m| f(m)).sum::<f64>() / modal.len() as f64)
        };
        Mean {
            shapes: shapes.len(),
            scores: Scores {
                omega_orth_e2: avg(|s| s.omega_orth_e2),
                kappa_log: avg(|s| s.kappa_log),
                h_spec: avg(|s| s.h_spec),
                elastic: avg(|s| s.elastic),
                smoothness: avg(|s| s.smoothness),
            },
            modal_ratio_f1: modal_mean(|m| m.ratio_f1),
            modal_ratio: modal_mean(|m| m.ratio_mean),
            modal_shapes: modal.len(),
        }
    }
}

/// Lists the shapes that could not be evaluated.
fn print_failed(failed: &[Failed]) {
    if !failed.is_empty() {
        println!("{} shapes could not be evaluated:", failed.len());
        for f in failed {
            // Reader errors already start with the file's path; don't say it twice.
            if f.reason.starts_with(&f.file) {
                println!("  {}", f.reason);
            } else {
                println!("  {}: {}", f.file, f.reason);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The .npy header is 64-byte aligned and the data follow it as little-endian f32.
    #[test]
    fn npy_files_hold_the_array_after_an_aligned_header() {
        let dir = physskin_testkit::temp_dir("lab-npy");
        let path = dir.join("a.npy");
        write_npy(&path, [2, 3], &[1.0, 2.0, 3.0, 4.0, 5.0, 6.5]).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00");
        let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + header_len) % 64, 0);
        let header = std::str::from_utf8(&bytes[10..10 + header_len]).unwrap();
        assert!(header.contains("'shape': (2, 3)"), "{header}");
        let last = &bytes[bytes.len() - 4..];
        assert_eq!(f32::from_le_bytes([last[0], last[1], last[2], last[3]]), 6.5);
        assert_eq!(bytes.len(), 10 + header_len + 6 * 4);
    }

    /// A manifest's split filter keeps only its rows; a folder lists its meshes sorted.
    #[test]
    fn shapes_come_from_a_folder_or_a_manifests_split() {
        let dir = physskin_testkit::temp_dir("lab-list");
        for f in ["b.obj", "a.ply", "notes.txt"] {
            std::fs::write(dir.join(f), "").unwrap();
        }
        let names = |v: Vec<PathBuf>| -> Vec<String> {
            v.iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect()
        };
        assert_eq!(names(list_files(&dir, None).unwrap()), ["a.ply", "b.obj"]);
        let manifest = dir.join("manifest.tsv");
        std::fs::write(&manifest, "file\tsplit\nb.obj\ttest\na.ply\ttrain\n").unwrap();
        assert_eq!(names(list_files(&manifest, Some("test")).unwrap()), ["b.obj"]);
        std::fs::write(&manifest, "file\nb.obj\n").unwrap();
        let e = list_files(&manifest, Some("test")).unwrap_err().to_string();
        assert!(e.contains("no split column"), "{e}");
    }

    /// Means of no shapes are NaN, not a division by zero dressed as a number; modal means
    /// are absent.
    #[test]
    fn the_mean_of_no_shapes_is_not_a_number() {
        let m = Mean::of(&[]);
        assert_eq!(m.shapes, 0);
        assert!(m.scores.kappa_log.is_nan());
        assert!(m.modal_ratio_f1.is_none());
    }
}
