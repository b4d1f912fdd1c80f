use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use physskin_geom::{Cubature, SamplingConfig, ShapeSamples, fnv1a, read_mesh};
use physskin_sim::SpectralFields;
use rand::Rng;

use crate::{DataConfig, TrainError};

/// One training shape, sampled once in its normalised frame.
#[derive(Debug, Clone)]
pub struct TrainingShape {
    /// File stem, for logs.
    pub name: String,
    /// Source file.
    pub path: PathBuf,
    /// Surface and interior samples.
    pub samples: ShapeSamples,
    /// Key of the samples (file content, sampling settings, seed): names cached latents.
    pub sample_key: u64,
    /// L_modal's spectral fields, built on first use (a dense eigenproblem, about 0.2 s):
    /// the count they were built for and the fields.
    spectral: Arc<OnceLock<(usize, Arc<SpectralFields>)>>,
}

/// The graph nodes of a training shape's spectral fields: as many farthest interior
/// samples as `eval`'s modal measure has cubature points, so that L_modal's fields are
/// the ones the measure's bake builds.
pub const SPECTRAL_NODES: usize = 1000;

impl TrainingShape {
    /// Normalises and samples a mesh file; `seed` fixes the samples.
    pub fn load(path: &Path, data: &DataConfig, seed: u64) -> Result<TrainingShape, TrainError> {
        let bytes = std::fs::read(path).map_err(crate::error::io_err(path))?;
        let mesh = read_mesh(path)?;
        let cfg = SamplingConfig {
            surface_points: data.surface_points,
            interior_resolution: data.interior_resolution,
            ..SamplingConfig::default()
        };
        let samples = ShapeSamples::from_mesh(&mesh, &cfg, seed, path)?;
        let settings = format!(
            "{} {} {} {seed}",
            cfg.surface_points, cfg.interior_resolution, cfg.sharp_edge_points
        );
        Ok(TrainingShape {
            name: path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default(),
            path: path.to_path_buf(),
            samples,
            sample_key: fnv1a(&bytes) ^ fnv1a(settings.as_bytes()).rotate_left(17),
            spectral: Arc::default(),
        })
    }

    /// The shape's `count` Laplacian eigenfunctions (normalised frame), over the
    /// `SPECTRAL_NODES` farthest of its interior samples, as the bake builds them over its
    /// cubature points. Built once per shape; a second count is built afresh.
    pub fn spectral_fields(&self, count: usize) -> Arc<SpectralFields> {
        let build = || {
            let cubature = Cubature::farthest_point(&self.samples.interior, SPECTRAL_NODES);
            let nodes: Vec<[f64; 3]> = cubature.points.iter().map(|p| [p.x, p.y, p.z]).collect();
            Arc::new(SpectralFields::of_cubature(&nodes, count))
        };
        let (built_for, fields) = self.spectral.get_or_init(|| (count, build()));
        if *built_for == count { fields.clone() } else { build() }
    }

    /// `n` loss points (half surface, half interior, with replacement), normalised frame.
    pub fn draw_points(&self, n: usize, rng: &mut impl Rng) -> Vec<[f32; 3]> {
        self.samples
            .draw_mixed(n, rng)
            .iter()
            .map(|p| [p.x as f32, p.y as f32, p.z as f32])
            .collect()
    }

    /// `n` points spread through the volume (L_modal's quadrature, whose K and M are volume
    /// integrals): interior cells drawn with replacement, each point uniform in its cell, so
    /// that no field can hide energy between fixed cell centres. A shape without interior
    /// cells (thinner than one) falls back to [`Self::draw_points`].
    pub fn draw_volume_points(&self, n: usize, rng: &mut impl Rng) -> Vec<[f32; 3]> {
        let interior = &self.samples.interior;
        if interior.points.is_empty() {
            return self.draw_points(n, rng);
        }
        (0..n)
            .map(|_| {
                let i = rng.random_range(0..interior.points.len());
                let (p, cell) = (interior.points[i], interior.volumes[i].max(0.0).cbrt());
                let mut jitter = || (rng.random::<f64>() - 0.5) * cell;
                [(p.x + jitter()) as f32, (p.y + jitter()) as f32, (p.z + jitter()) as f32]
            })
            .collect()
    }
}

/// Mesh files by extension (what `physskin_geom::read_mesh` reads).
pub(crate) fn is_mesh_file(p: &Path) -> bool {
    p.extension().is_some_and(|x| ["obj", "ply", "stl"].iter().any(|e| x.eq_ignore_ascii_case(e)))
}

/// The `train` and `val` rows of `<dir>/manifest.tsv` (columns `file`, …, `split`, …), in
/// file-name order; `test` and other rows are left out.
pub(crate) fn manifest_split(dir: &Path) -> Result<(Vec<PathBuf>, Vec<PathBuf>), TrainError> {
    let path = dir.join("manifest.tsv");
    let bad = |message: String| TrainError::Data { path: path.clone(), message };
    let text = std::fs::read_to_string(&path).map_err(|e| {
        bad(format!(
            "data.manifest_split = true needs {} ({e}); `physskin data procedural` writes one",
            path.display()
        ))
    })?;
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header: Vec<&str> = lines.next().unwrap_or_default().split('\t').collect();
    let (Some(0), Some(col)) =
        (header.iter().position(|h| *h == "file"), header.iter().position(|h| *h == "split"))
    else {
        return Err(bad(format!(
            "the first line must name the columns `file` (first) and `split`; it is {header:?}"
        )));
    };
    let (mut train, mut val) = (Vec::new(), Vec::new());
    for (i, line) in lines.enumerate() {
        let fields: Vec<&str> = line.split('\t').collect();
        let (Some(file), Some(split)) = (fields.first(), fields.get(col)) else {
            return Err(bad(format!("row {} has no split column", i + 2)));
        };
        if !physskin_geom::io::paths::is_plain_file_name(file) {
            return Err(bad(format!("row {}: {file:?} is not a file name in this folder", i + 2)));
        }
        match *split {
            "train" => train.push(dir.join(file)),
            "val" => val.push(dir.join(file)),
            _ => {}
        }
    }
    train.sort();
    val.sort();
    Ok((train, val))
}

/// Loads the mesh files (`.obj`, `.ply`, `.stl`) of `data.dir` in file-name order and splits off the last
/// `validation_shapes` for validation; with `data.manifest_split`, the manifest's `train`
/// rows train and its first `validation_shapes` `val` rows validate (0 = all), and its
/// `test` rows stay unseen. Returns `(train, validation)`.
pub fn load_shapes(
    data: &DataConfig,
    seed: u64,
) -> Result<(Vec<TrainingShape>, Vec<TrainingShape>), TrainError> {
    let dir = &data.dir;
    if !data.shape.as_os_str().is_empty() {
        let shape = TrainingShape::load(&data.shape, data, seed)?;
        return Ok((vec![shape.clone()], vec![shape]));
    }
    if data.manifest_split {
        let (mut train, mut val) = manifest_split(dir)?;
        if data.max_shapes > 0 {
            train.truncate(data.max_shapes);
        }
        if data.validation_shapes > 0 {
            val.truncate(data.validation_shapes);
        }
        if train.is_empty() {
            return Err(TrainError::Data {
                path: dir.join("manifest.tsv"),
                message: "no row has split = train".into(),
            });
        }
        let load = |paths: &[PathBuf], offset: usize| {
            paths
                .iter()
                .enumerate()
                .map(|(i, p)| TrainingShape::load(p, data, seed.wrapping_add((offset + i) as u64)))
                .collect::<Result<Vec<_>, _>>()
        };
        return Ok((load(&train, 0)?, load(&val, train.len())?));
    }
    let entries = std::fs::read_dir(dir).map_err(|e| TrainError::Data {
        path: dir.clone(),
        message: format!("cannot read the data directory ({e}); make one with `physskin data procedural --out {} --count 12 --seed 1`", dir.display()),
    })?;
    let mut paths: Vec<PathBuf> =
        entries.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| is_mesh_file(p)).collect();
    paths.sort();
    if data.max_shapes > 0 {
        paths.truncate(data.max_shapes);
    }
    let need = data.validation_shapes + 1;
    if paths.len() < need {
        return Err(TrainError::Data {
            path: dir.clone(),
            message: format!(
                "found {} mesh files (.obj, .ply, .stl), need at least {need} (data.validation_shapes = {} plus one to train on)",
                paths.len(),
                data.validation_shapes
            ),
        });
    }
    let mut shapes = paths
        .iter()
        .enumerate()
        .map(|(i, p)| TrainingShape::load(p, data, seed.wrapping_add(i as u64)))
        .collect::<Result<Vec<_>, _>>()?;
    let validation = shapes.split_off(shapes.len() - data.validation_shapes);
    Ok((shapes, validation))
}
